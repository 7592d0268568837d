"""``python -m tai_drake.evaluate``: the evaluate command, whose home is ``tai_drake.cli.evaluate`` (nothing to import here)."""

if __name__ == "__main__":
    import sys

    from tai_drake.cli.evaluate import main

    sys.exit(main())
