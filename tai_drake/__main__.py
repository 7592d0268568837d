"""``python -m tai_drake run|evaluate|demos ...``: the ``tai-drake`` command."""

import sys

from tai_drake.cli import main

if __name__ == "__main__":
    sys.exit(main())
