"""The ``tai-drake`` command family, the help texts, and the CLIs' messages through ``logging``."""

import importlib
import logging
import re
import subprocess
import sys
import time

import pytest
from conftest import ROOT, scenario_path

import tai_drake

HELPS = [["-m", "tai_drake", "--help"], ["-m", "tai_drake", "demos", "--help"],
         ["-m", "tai_drake.demos", "--help"], ["-m", "tai_drake.demos", "generate", "--help"],
         ["-m", "tai_drake.demos", "segment", "--help"], ["-m", "tai_drake.demos", "plot", "--help"],
         ["-m", "tai_drake.run", "--help"], ["-m", "tai_drake", "run", "--help"],
         ["-m", "tai_drake.evaluate", "--help"], ["-m", "tai_drake", "evaluate", "--help"]]


def _python(*args, timeout=120):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=ROOT, timeout=timeout)


@pytest.mark.parametrize("args", HELPS, ids=" ".join)
def test_help_is_plain_text_and_imports_no_drake(args):
    out = _python("-X", "importtime", *args)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.startswith("usage: ") and "``" not in out.stdout
    imported = [line.split("|")[-1].strip() for line in out.stderr.splitlines() if line.startswith("import time:")]
    assert imported and not [m for m in imported if m.startswith("pydrake")]


@pytest.mark.parametrize("command", [["tai_drake.demos"], ["tai_drake", "demos"]], ids=" ".join)
def test_demos_help_takes_under_a_second(command):
    times = []
    for _ in range(3):  # the best of three: the machine may be busy with other work
        t = time.perf_counter()
        out = _python("-m", *command, "--help")
        times.append(time.perf_counter() - t)
        assert out.returncode == 0 and "generate" in out.stdout
    assert min(times) < 1.0, times


def test_help_names_the_command_it_was_called_as(capsys):
    from tai_drake.cli import main

    for command in ("run", "evaluate", "demos"):
        assert main([command, "--help"]) == 0
        assert capsys.readouterr().out.startswith(f"usage: tai-drake {command} ")
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"tai-drake {tai_drake.__version__}\n"
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: tai-drake ") and all(f"  {c} " in text for c in ("run", "evaluate", "demos"))


def test_entry_points_in_pyproject_resolve_to_the_cli_functions():
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {"tai-drake": "tai_drake.cli:main", "tai-drake-run": "tai_drake.cli.run:main"}
    for target in scripts.values():
        module, _, name = target.partition(":")
        assert callable(getattr(importlib.import_module(module), name))
    from tai_drake.cli import COMMANDS

    for module, _ in COMMANDS.values():
        assert callable(importlib.import_module(module).main)


def test_bad_usage_and_bad_input_are_one_line_exit_2(capsys, tmp_path):
    from tai_drake.cli import main

    cases = [(["frobnicate"], "error: argument command: invalid choice: 'frobnicate'"),
             ([], "error: a command is required: run, evaluate, demos (see tai-drake --help)"),
             (["run", str(tmp_path / "missing.yaml")], f"error: {tmp_path / 'missing.yaml'}: "),
             (["run", str(scenario_path("task1_box_lid")), "--seed", "-1"],
              "error: <command line>: --seed: must be an integer of at least 0, got -1"),
             (["demos", "segment", str(tmp_path / "none.json")], f"error: {tmp_path / 'none.json'}"),
             (["evaluate", str(scenario_path("task1_box_lid")), "--trials", "0"],
              "error: <command line>: --trials: must be positive, got 0")]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith(message) and len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, err)


@pytest.fixture
def restore_logging():
    """configure_logging changes the process's logging; put it back for the tests after."""
    root, names = logging.getLogger(), ("tai_drake", "drake")
    saved = (list(root.handlers), root.level, {n: logging.getLogger(n).level for n in names})
    yield
    root.handlers[:] = saved[0]
    root.setLevel(saved[1])
    for n, level in saved[2].items():
        logging.getLogger(n).setLevel(level)


def test_log_lines_look_like_the_progress_lines(restore_logging, capsys):
    from tai_drake.cli.common import Reporter, configure_logging

    configure_logging()
    rep = Reporter("tai_drake.run")
    rep.stage("building the world")
    rep.detail("hidden without --verbose")
    logging.getLogger("drake").warning("a warning from Drake")
    logging.getLogger("drake").info("hidden: Drake's info without --verbose")
    logging.getLogger("tai_drake.demos").warning("plotting without phases")
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 3, lines
    assert re.fullmatch(r"\[ {3}\d\.\d s\] building the world", lines[0])
    assert re.fullmatch(r"\[ {3}\d\.\d s\] drake warning: a warning from Drake", lines[1])
    assert lines[2] == "warning: plotting without phases"
    configure_logging(verbose=True)  # again: replaces the handler, one line per message
    rep.detail("a detail\nover two lines")
    logging.getLogger("drake").info("Drake's info")
    assert capsys.readouterr().err.splitlines() == [" " * 11 + "a detail", " " * 11 + "over two lines",
                                                    lines[0][:10] + " drake: Drake's info"]
    configure_logging(quiet=True)
    rep.stage("hidden")
    logging.getLogger("drake").warning("hidden")
    logging.getLogger("tai_drake").error("shown")
    assert capsys.readouterr().err == "error: shown\n"


def _planning_run(tmp_path, *flags):
    from tai_drake.cli.run import main

    return main([str(scenario_path("task1_box_lid")), "--no-simulate", "--iterations", "5", "--out",
                 str(tmp_path), *flags])


@pytest.mark.parametrize("level", ["quiet", "default", "verbose"])
def test_quiet_and_verbose_set_what_run_prints_on_stderr(level, restore_logging, capsys, tmp_path):
    """A short planning run of Task 1: --quiet prints nothing on stderr (nor the summary on stdout),
    the default prints the stage lines only, --verbose the details and Drake's own informational lines (its
    C++ log, "Meshcat listening ..." of the live view's server: without --meshcat the replay's quiet local
    Meshcat says nothing) in the same format."""
    flags = {"quiet": ["--quiet"], "default": [],
             "verbose": ["--verbose", "--demos", "--meshcat", "--meshcat-wait", "0"]}[level]
    assert _planning_run(tmp_path, *flags) in (0, 1)
    out, err = capsys.readouterr()
    lines = err.splitlines()
    if level == "quiet":
        assert err == "" and out == ""
        return
    if level == "verbose":  # the live view's URL comes first, on stdout
        assert out.startswith("Meshcat: http://"), out
        out = out.split("\n", 1)[1]
    assert out.startswith("task1_box_lid (seed 0): ") and "result: " in out
    stamped = [x for x in lines if re.match(r"\[ *\d+\.\d s\] ", x)]
    details = [x for x in lines if x.startswith(" " * 11) and x.strip()]
    assert len(stamped) + len(details) == len(lines), lines
    text = [x.split("] ", 1)[1] for x in stamped]
    ours = [t for t in text if not t.startswith("drake: ") and not t.startswith("Meshcat draws")]
    assert ours[0] == "building the Drake world of task1_box_lid" and any(t.startswith("plan: ") for t in text)
    assert any(t.startswith("replay written to ") for t in text)
    drake = [t for t in text if t.startswith("drake: ")]
    if level == "default":
        assert not details and not drake, lines
    else:
        assert any(d.strip().startswith("drew ") and d.strip().endswith(" demonstrations into the replay")
                   for d in details), lines
        assert any("Meshcat listening for connections" in t for t in drake), lines
