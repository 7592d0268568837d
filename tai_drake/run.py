"""``python -m tai_drake.run``: the run command, whose home is ``tai_drake.cli.run`` (nothing to import here)."""

if __name__ == "__main__":
    import sys

    from tai_drake.cli.run import main

    sys.exit(main())
