"""The command lines: ``tai-drake run|evaluate|demos ...`` dispatches to one module per command
(``tai_drake.cli.run``, ``.evaluate``, ``.demos``), which share ``tai_drake.cli.common``. Each is also
``python -m tai_drake.run`` / ``tai_drake.evaluate`` / ``tai_drake.demos``.

Nothing here imports Drake: ``--help`` of every command stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from tai_drake.cli.common import ArgumentParser

# ------------------------------------------------------------------------------------------ tai-drake CMD

COMMANDS = {  # command -> (module with main(argv, prog=...), one-line summary)
    "run": ("tai_drake.cli.run", "learn from the demonstrations, improvise a plan, execute it"),
    "evaluate": ("tai_drake.cli.evaluate", "the paper's evaluation protocol: many trials from sampled start states"),
    "demos": ("tai_drake.cli.demos", "generate, segment and plot demonstrations"),
}


def main(argv: list[str] | None = None) -> int:
    """``tai-drake run|evaluate|demos ...``: the module CLIs under one command; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    p = ArgumentParser(prog="tai-drake", description="Teach and improvise mobile manipulation on a PR2 "
                       "(Drake). Each command takes --help.", formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="commands:\n" + "\n".join(f"  {k:10s}{v[1]}" for k, v in COMMANDS.items())
                       + "\n\nThe same as python -m tai_drake.run / tai_drake.evaluate / tai_drake.demos.")
    from tai_drake import __version__

    p.add_argument("--version", action="version", version=f"tai-drake {__version__}")
    p.add_argument("command", choices=tuple(COMMANDS), help="what to do")
    p.add_argument("args", nargs=argparse.REMAINDER, help="the command's own arguments")
    try:
        if not argv:
            p.error(f"a command is required: {', '.join(COMMANDS)}")
        args = p.parse_args(argv[:1])
    except SystemExit as e:
        return int(e.code or 0)
    module = importlib.import_module(COMMANDS[args.command][0])
    return module.main(argv[1:], prog=f"tai-drake {args.command}")
