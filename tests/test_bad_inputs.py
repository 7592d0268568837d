"""Every bad input one clear message: exit code 2, one line naming the file (or option) and the field, no
traceback. Each case here was a traceback, a vague message or silently accepted nonsense once.

The CLIs run in-process (``main(argv)`` returns the exit code), with ``run --check``, which reads and
validates everything a run reads (scenario, start state or plan, demonstrations, output paths) and stops
before learning."""

import json
import math
import shutil

import pytest
import yaml
from conftest import TASK1_DEMO, one_step_plan, scenario_path, task1_with_one_demo

from tai_drake.cli import evaluate, run
from tai_drake.cli.demos import main as demos_main
from tai_drake.scenario import load_scenario

DEMO = TASK1_DEMO


@pytest.fixture(scope="module")
def task1_dir(tmp_path_factory):
    """Task 1's scenario with one demonstration, in a directory whose name holds glob characters."""
    d = tmp_path_factory.mktemp("bad") / "g[1]"
    task1_with_one_demo(d)
    return d


def _scenario_text(task1_dir) -> str:
    return (task1_dir / "task1.yaml").read_text()


def _write(path, text: str | bytes):
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def _one_error(capsys, code: int) -> str:
    """The exit code is 2 and stderr is one ``error:`` line without a traceback; returns that line."""
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    lines = [x for x in err.splitlines() if x.strip() and "Meshcat listening" not in x]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


def _plan_file(tmp_path, scenario, *, mutate=None):
    doc = one_step_plan(scenario).to_dict()
    if mutate:
        mutate(doc)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(doc, allow_nan=True))
    return path


def test_the_copied_scenario_is_valid_in_a_directory_named_like_a_glob(task1_dir, capsys, tmp_path):
    """``g[1]/`` is the scenario's directory, not a pattern: its demonstrations are found."""
    code = run.main([str(task1_dir / "task1.yaml"), "--check", "--out", str(tmp_path / "out")])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "valid (4 objects, 1 demonstrations" in out.out


@pytest.mark.parametrize("argv,names", [
    (["--seed", "-1"], ["--seed", "at least 0"]),
    (["--iterations", "0"], ["--iterations"]),
    (["--time-budget", "nan"], ["--time-budget"]),
    (["--seed", "x"], ["--seed"]),
])
def test_run_refuses_bad_options(task1_dir, capsys, argv, names):
    code = run.main([str(task1_dir / "task1.yaml"), "--check", *argv])
    line = _one_error(capsys, code)
    assert all(n in line for n in names), line


def test_evaluate_refuses_a_negative_seed(task1_dir, capsys, tmp_path):
    code = evaluate.main([str(task1_dir / "task1.yaml"), "--seed", "-1", "--out", str(tmp_path / "e")])
    line = _one_error(capsys, code)
    assert all(n in line for n in ("--seed", "at least 0")), line
    assert not (tmp_path / "e").exists()


SCENARIO_EDITS = {
    "negative planner.seed": (("seed: 0", "seed: -1"), ["planner.seed"]),
    "max_depth 0": (("max_depth: 4", "max_depth: 0"), ["planner.max_depth"]),
    "yaw of 1e9 degrees": (("base: [0.0, 0.0, 0.0]", "base: [0.0, 0.0, 1e9]"), ["initial_state.robot.base", "degrees"]),
    "rpy in radians x 57": (("rpy: [0, 0, 10]", "rpy: [0, 0, 573]"), ["initial_state.objects.small_box.rpy"]),
    "position 1 km away": (("xyz: [0.72, 0.08, 0.72]", "xyz: [720, 0.08, 0.72]"), ["initial_state.objects.box.xyz"]),
    "duplicate key": (("iterations: 150", "iterations: 150\n  iterations: 20"), ["duplicate key 'iterations'", "line"]),
    "1e300 is a number": (("action_cost: 0.02", "action_cost: 1e300"), ["planner.action_cost", "1e+300"]),
    "negative time step": (("planner:", "simulation:\n  plant_config: {time_step: -0.001}\nplanner:"),
                           ["simulation.plant_config.time_step"]),
    "unknown contact model": (("planner:", "simulation:\n  plant_config: {discrete_contact_approximation: fast}\n"
                               "planner:"), ["discrete_contact_approximation"]),
    "negative time budget": (("planner:\n", "planner:\n  time_budget_s: -5\n"), ["planner.time_budget_s"]),
    "monitor period below the step": (("planner:", "simulation:\n  monitor_period_s: 0.001\nplanner:"),
                                      ["simulation.monitor_period_s", "time step"]),
    "retrieve_attempts_max below retrieve_attempts": (("retrieve_attempts_max: 40", "retrieve_attempts_max: 3"),
                                                      ["planner.retrieve_attempts_max"]),
}


@pytest.mark.parametrize("case", sorted(SCENARIO_EDITS))
def test_scenario_nonsense_is_refused_when_it_loads(task1_dir, capsys, tmp_path, case):
    (old, new), names = SCENARIO_EDITS[case]
    text = _scenario_text(task1_dir)
    assert old in text
    bad = _write(task1_dir / f"bad_{abs(hash(case))}.yaml", text.replace(old, new, 1))
    code = run.main([str(bad), "--check", "--out", str(tmp_path / "out")])
    line = _one_error(capsys, code)
    assert all(n in line for n in (bad.name, *names)), line


def test_a_number_in_yaml_1_2_notation_is_read_as_a_number(task1_dir):
    text = _scenario_text(task1_dir).replace("planner:\n", "planner:\n  time_budget_s: 1e2\n", 1)
    s = load_scenario(_write(task1_dir / "exp.yaml", text))
    assert s.planner.time_budget_s == pytest.approx(100.0, abs=0)


def test_non_utf8_files_are_named(task1_dir, capsys, tmp_path):
    text = _scenario_text(task1_dir).replace("Lid off", "L\u00e9d off")
    latin = _write(task1_dir / "latin1.yaml", text.encode("latin-1"))
    code = run.main([str(latin), "--check"])
    line = _one_error(capsys, code)
    assert all(n in line for n in ("latin1.yaml", "not UTF-8", "0xe9")), line

    state = _write(tmp_path / "start.yaml", "robot: {base: [0.0, 0.0, 0.0], torso: 0.3}  # \u00e9\n".encode("latin-1"))
    code = run.main([str(task1_dir / "task1.yaml"), "--check", "--initial-state", str(state)])
    line = _one_error(capsys, code)
    assert all(n in line for n in ("start.yaml", "not UTF-8")), line

    d = tmp_path / "utf16"
    (d / "demos" / "task1").mkdir(parents=True)
    shutil.copy(task1_dir / "task1.yaml", d / "task1.yaml")
    _write(d / "demos" / "task1" / "task_000.json", DEMO.read_text().encode("utf-16"))
    code = run.main([str(d / "task1.yaml"), "--check", "--out", str(tmp_path / "out")])
    line = _one_error(capsys, code)
    assert all(n in line for n in ("task_000.json", "not UTF-8")), line


@pytest.mark.parametrize("field,value,names", [
    ("meta", [1, 2], ["meta", "mapping"]),
    ("frame_rate", -30, ["frame_rate"]),
    ("models", {"box": 3}, ["models"]),
    ("task", ["x"], ["task"]),
])
def test_demonstration_fields_of_the_wrong_kind(task1_dir, capsys, tmp_path, field, value, names):
    d = tmp_path / "demo"
    (d / "demos" / "task1").mkdir(parents=True)
    shutil.copy(task1_dir / "task1.yaml", d / "task1.yaml")
    doc = json.loads(DEMO.read_text())
    doc[field] = value
    _write(d / "demos" / "task1" / "task_000.json", json.dumps(doc))
    code = run.main([str(d / "task1.yaml"), "--check", "--out", str(tmp_path / "out")])
    line = _one_error(capsys, code)
    assert all(n in line for n in ("task_000.json", *names)), line
    assert line.count("task_000.json") == 1  # the file is named once, not once per layer


def _set_nan_torso(doc):
    doc["steps"][0]["state_before"]["torso"] = math.nan


def _set_goal_norm_5(doc):
    doc["steps"][0]["goal_pose"]["wxyz"] = [5.0, 0.0, 0.0, 0.0]


def _set_nan_joint(doc):
    doc["steps"][0]["payload"]["q"][1][3] = math.nan


def _set_times_backwards(doc):
    doc["steps"][0]["payload"]["times"] = [1.0, 0.0]


@pytest.mark.parametrize("mutate,names", [
    (_set_nan_torso, ["steps[0].state_before.torso", "nan is not a finite number"]),
    (_set_goal_norm_5, ["steps[0].goal_pose.wxyz", "norm 5"]),
    (_set_nan_joint, ["steps[0].payload", "not finite"]),
    (_set_times_backwards, ["steps[0].payload", "increase"]),
])
def test_a_plan_that_cannot_be_executed_is_refused(task1_dir, capsys, tmp_path, mutate, names):
    scenario = load_scenario(task1_dir / "task1.yaml")
    plan = _plan_file(tmp_path, scenario, mutate=mutate)
    code = run.main([str(task1_dir / "task1.yaml"), "--check", "--plan", str(plan)])
    line = _one_error(capsys, code)
    assert all(n in line for n in ("plan.json", *names)), line


def test_the_synthetic_plan_itself_is_valid(task1_dir, capsys, tmp_path):
    """The plans above fail for their one mutation, not for anything else."""
    scenario = load_scenario(task1_dir / "task1.yaml")
    plan = _plan_file(tmp_path, scenario)
    code = run.main([str(task1_dir / "task1.yaml"), "--check", "--plan", str(plan), "--out", str(tmp_path / "o")])
    assert code == 0, capsys.readouterr().err


def test_demos_plot_writes_where_it_says(capsys, tmp_path):
    code = demos_main(["plot", str(DEMO), "--out", str(tmp_path)])  # a directory: DIR/<demo>.png
    out = capsys.readouterr().out
    assert code == 0 and (tmp_path / "task_000.png").is_file()
    assert out.strip() == f"wrote {tmp_path / 'task_000.png'}"
    code = demos_main(["plot", str(DEMO), "--out", str(tmp_path / "figure")])  # no suffix: .png added
    assert code == 0 and capsys.readouterr().out.strip() == f"wrote {tmp_path / 'figure.png'}"
    assert (tmp_path / "figure.png").is_file()
    code = demos_main(["plot", str(DEMO), "--out", str(tmp_path / "figure.txt")])
    line = _one_error(capsys, code)
    assert all(n in line for n in ("--out", "figure.txt")), line


def test_demos_cli_bad_usage_and_seed(capsys, tmp_path):
    line = _one_error(capsys, demos_main(["plot", str(DEMO)]))
    assert "--out" in line, line
    code = demos_main(["generate", str(scenario_path("task1_box_lid")), "--seed", "-3", "--out", str(tmp_path)])
    line = _one_error(capsys, code)
    assert "--seed" in line, line


def test_yaml_loader_keeps_valid_scenarios_unchanged():
    """The stricter loader reads the shipped scenarios as before (no duplicate keys, numbers as numbers)."""
    for task in ("task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet"):
        raw = yaml.safe_load(scenario_path(task).read_text())
        s = load_scenario(scenario_path(task))
        assert s.planner.iterations == raw["planner"]["iterations"]
        assert s.planner.time_budget_s is None


def test_a_weld_to_a_frame_no_model_has_names_the_directives(task1_dir, capsys, tmp_path):
    text = _scenario_text(task1_dir).replace("child: floor::floor", "child: floor::nowhere")
    bad = _write(task1_dir / "weld.yaml", text)
    code = run.main([str(bad), "--check", "--out", str(tmp_path / "out")])
    line = _one_error(capsys, code)
    assert all(n in line for n in ("weld.yaml", "directives", "nowhere")), line


def test_an_empty_directive_is_refused_before_drake_sees_it(task1_dir, capsys, tmp_path):
    """(Drake's parser crashed the process on it.)"""
    text = _scenario_text(task1_dir).replace("- add_model:\n    name: floor", "- {}\n- add_model:\n    name: floor")
    bad = _write(task1_dir / "empty_directive.yaml", text)
    code = run.main([str(bad), "--check", "--out", str(tmp_path / "out")])
    line = _one_error(capsys, code)
    assert all(n in line for n in ("empty_directive.yaml", "directives[2]", "exactly one of")), line


def test_evaluate_refuses_sampling_ranges_that_give_no_start(task1_dir, capsys, tmp_path):
    """The robot's base drawn inside the table every time: one message before any learning or trial,
    not fifty error rows."""
    text = _scenario_text(task1_dir).replace("robot: {x: [-0.12, 0.05], y: [-0.15, 0.15]",
                                             "robot: {x: [0.8, 0.85], y: [-0.05, 0.05]")
    assert text != _scenario_text(task1_dir)
    bad = _write(task1_dir / "sampling.yaml", text)
    code = evaluate.main([str(bad), "--trials", "2", "--out", str(tmp_path / "e"), "--quiet"])
    line = _one_error(capsys, code)
    assert all(n in line for n in ("sampling.yaml", "sampling.robot")), line
    assert not (tmp_path / "e").exists()


def test_a_directive_field_of_the_wrong_type_is_named(task1_dir, capsys, tmp_path):
    text = _scenario_text(task1_dir).replace("parent: world\n    child: floor::floor", "parent: [world]\n    child: floor::floor")
    assert text != _scenario_text(task1_dir)
    bad = _write(task1_dir / "directive_type.yaml", text)
    code = run.main([str(bad), "--check", "--out", str(tmp_path / "out")])
    line = _one_error(capsys, code)
    assert all(n in line for n in ("directive_type.yaml", "directives[3].add_weld.parent", "expected a string")), \
        line
