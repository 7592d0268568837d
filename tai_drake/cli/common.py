"""What the run, evaluate and demos commands share: their parser (bad usage is one line on stderr and exit
code 2, like every other bad input), the option checks, the exit codes (``command_main``), and progress
through Python's ``logging`` (configured here, once per command) with the ``Reporter``.

Nothing here imports Drake: ``--help`` of every command stays fast.
"""

from __future__ import annotations

import argparse
import logging
import math
import re
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path

LOGGER = "tai_drake"  # the package's loggers are its module names, children of this one


class ArgumentParser(argparse.ArgumentParser):
    """argparse with its usage errors on one line ("error: --seed: invalid int value: 'x' (see --help)")."""

    def error(self, message: str):
        print(f"error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def plain(text: str) -> str:
    """Docstring markup as a terminal shows it: ````code```` -> code."""
    return re.sub(r"``([^`]+)``", r"\1", text)


def doc_parser(doc: str, prog: str) -> ArgumentParser:
    """A parser whose description is the module docstring's first line (without its leading ````command````:)
    and whose epilog is the rest, as plain text with its line breaks kept."""
    first, _, rest = doc.strip().partition("\n")
    first = re.sub(r"^``[^`]+``:\s*", "", first)
    return ArgumentParser(prog=prog, description=plain(first[:1].upper() + first[1:]),
                          epilog=plain(rest.strip()) or None, formatter_class=argparse.RawDescriptionHelpFormatter)


def fail(msg: str) -> int:
    """Report bad input on one line; the exit code for it."""
    print(f"error: {msg}", file=sys.stderr)
    return EXIT_BAD_INPUT


EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def command_main(parser: ArgumentParser, argv: list[str] | None, body: Callable[[argparse.Namespace], int],
                 errors: Callable[[], tuple[type[Exception], ...]], interrupted: str | None = "interrupted") -> int:
    """A command's exit code: bad usage and the ``errors`` (a function, as they live in Drake-bound modules
    imported only once the arguments parse) are one line on stderr and exit code 2; Ctrl-C prints
    ``interrupted`` and exits 130 (not caught when None). Logging follows --quiet / --verbose."""
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse printed its one-line message; bad usage is exit code 2
        return int(e.code or 0)
    configure_logging(getattr(args, "quiet", False), getattr(args, "verbose", False))
    caught = errors()
    try:
        return body(args)
    except caught as e:
        return fail(f"{e.filename or ''}: {e.strerror}" if isinstance(e, OSError) else str(e))
    except KeyboardInterrupt:
        if interrupted is None:
            raise
        print(interrupted, file=sys.stderr)
        return EXIT_INTERRUPTED


def check_positive_options(args: argparse.Namespace, names: Iterable[str]) -> None:
    """``check_positive`` of each option ``names`` (attribute names; the option is ``--`` + dashes)."""
    for name in names:
        check_positive(getattr(args, name), "--" + name.replace("_", "-"))


def check_output_paths(paths: Iterable[tuple[str, str | Path | None, bool]]) -> None:
    """Each (option, path, is a directory) writable, checked before the work rather than found unwritable
    after it; a ScenarioError naming the first option that is not."""
    from tai_drake.output_paths import output_path_problem
    from tai_drake.scenario import ScenarioError

    for option, path, directory in paths:
        problem = output_path_problem(path, directory=directory) if path else None
        if problem:
            raise ScenarioError("<command line>", option, f"{path}: {problem}")


def check_positive(value, option: str, source: str = "<command line>") -> None:
    """A numeric option, if given, is finite and > 0 (else a ScenarioError naming it)."""
    from tai_drake.scenario import ScenarioError

    if value is not None and (not math.isfinite(value) or value <= 0):
        raise ScenarioError(source, option, f"must be positive, got {value}")


def check_seed(value, option: str = "--seed", source: str = "<command line>") -> None:
    """numpy's generators take seeds >= 0 only."""
    from tai_drake.scenario import ScenarioError

    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
        raise ScenarioError(source, option, f"must be an integer of at least 0, got {value!r}")


def build_world(scenario):
    """The scenario's planning world, or a ScenarioError when Drake refuses its models and directives (a
    weld to a frame no model has, a malformed model file): the scenario is the input at fault."""
    from tai_drake.scenario import ScenarioError
    from tai_drake.world.planning_world import PlanningWorld

    try:
        return PlanningWorld(scenario)
    except RuntimeError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ScenarioError(scenario.source, "directives", f"Drake cannot build the world: {first}") from None


# ------------------------------------------------------------------------------------------------ logging


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is at the time (pytest's capture, a notebook's stream)."""

    def __init__(self):
        super().__init__()

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):  # StreamHandler.__init__ assigns it; the current sys.stderr is always used
        pass


class ProgressFormatter(logging.Formatter):
    """``[  12.3 s] message`` (seconds since the command started) for progress, the same stamp and the
    logger's name for other libraries' lines (Drake's C++ log arrives as the "drake" logger), an indented
    line for details and ``warning: ...`` for the package's warnings."""

    def __init__(self, t0: float):
        super().__init__()
        self.t0 = t0

    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.exc_info:
            msg += "\n" + self.formatException(record.exc_info)
        ours = record.name == LOGGER or record.name.startswith(LOGGER + ".")
        stamp = f"[{record.created - self.t0:6.1f} s]"
        if not ours:
            level = "" if record.levelno < logging.WARNING else f" {record.levelname.lower()}"
            return f"{stamp} {record.name}{level}: {msg}"
        if record.levelno >= logging.WARNING:
            return f"{record.levelname.lower()}: {msg}"
        if record.levelno < logging.INFO:  # a detail, under the message of the stage line above it
            return "\n".join(" " * (len(stamp) + 1) + line for line in msg.splitlines())
        return f"{stamp} {msg}"


def configure_logging(quiet: bool = False, verbose: bool = False) -> logging.Handler:
    """The command lines' logging, in one place: progress (INFO) on stderr by default, only errors with
    ``quiet``, details (DEBUG) and Drake's informational lines too with ``verbose``. Drake's warnings show
    by default. Calling it again replaces the previous configuration; returns the handler installed."""
    root = logging.getLogger()
    for h in [h for h in root.handlers if isinstance(h, _StderrHandler)]:
        root.removeHandler(h)
    handler = _StderrHandler()
    handler.setFormatter(ProgressFormatter(time.time()))
    root.addHandler(handler)  # on the root: no library's first log call installs a second handler
    root.setLevel(logging.ERROR if quiet else logging.WARNING)
    logging.getLogger(LOGGER).setLevel(logging.ERROR if quiet else logging.DEBUG if verbose else logging.INFO)
    # pydrake hands spdlog's lines to this logger and sets spdlog's threshold from its level
    logging.getLogger("drake").setLevel(logging.ERROR if quiet else logging.INFO if verbose else logging.WARNING)
    return handler


class Reporter:
    """Progress of a long command as log records: ``stage`` lines (INFO) and ``detail`` lines (DEBUG, shown
    with --verbose); ``tai_drake.progress.Heartbeat`` paces the frequent ones. Where they go is
    ``configure_logging``'s business."""

    def __init__(self, name: str = LOGGER):
        self.log = logging.getLogger(name)

    def stage(self, msg: str) -> None:
        self.log.info(msg)

    def detail(self, msg: str) -> None:
        self.log.debug(msg)
