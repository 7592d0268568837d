"""``python -m tai_drake.demos``: the demos command, whose home is ``tai_drake.cli.demos`` (nothing to import here)."""

if __name__ == "__main__":
    import sys

    from tai_drake.cli.demos import main

    sys.exit(main())
