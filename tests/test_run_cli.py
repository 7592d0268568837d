"""``python -m tai_drake.run``: the main job end to end, through its command line."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, TASKS, scenario_path

REQUIRED = ("scenario", "seed", "feasible", "complete", "partial", "steps", "psi_start", "psi_final_planned",
            "psi_final_simulated", "success_relations", "timings", "html")


def _run(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "tai_drake.run", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """``run TASK --no-simulate --iterations 40 --demos`` once per task (the start-state test reuses Task 1's)."""
    runs = {}

    def get(task):
        if task not in runs:
            out_dir = tmp_path_factory.mktemp(task)
            runs[task] = (_run(scenario_path(task), "--no-simulate", "--iterations", "40", "--out", out_dir,
                               "--demos", "--quiet"), out_dir)
        return runs[task]

    return get


@pytest.mark.slow
@pytest.mark.parametrize("task", TASKS)
def test_cli_plans_each_task_and_writes_results(planned, task):
    out, tmp_path = planned(task)
    assert out.returncode == 0, out.stderr[-2000:]
    doc = json.loads((tmp_path / "result.json").read_text())
    for key in REQUIRED:
        assert key in doc, key
    assert doc["feasible"] is True and len(doc["steps"]) >= 1
    html = (tmp_path / "replay.html")
    assert html.stat().st_size > 100_000
    from tai_drake.visualization.replay import html_has_animation

    assert html_has_animation(html.read_text())
    assert (tmp_path / "plan.json").is_file()
    from tai_drake.learning.pipeline import learning_inputs
    from tai_drake.scenario import load_scenario

    assert doc["html_demonstrations"] == len(learning_inputs(load_scenario(scenario_path(task))).task_files) >= 3


@pytest.mark.slow
def test_saved_task1_plan_executed_in_simulation_meets_the_success_relations(planned, tmp_path):
    """``run --plan``: the plan the Task 1 CLI run saved, executed in Drake's simulator without a new search,
    meets every success relation; the result names the same steps and planned Psi."""
    a, a_dir = planned("task1_box_lid")
    assert a.returncode == 0, a.stderr[-2000:]
    da = json.loads((a_dir / "result.json").read_text())
    assert da["complete"], da["steps"]
    out = _run(scenario_path("task1_box_lid"), "--plan", a_dir / "plan.json", "--out", tmp_path, "--quiet")
    assert out.returncode == 0, out.stderr[-2000:]
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["replayed_plan"] == str(a_dir / "plan.json")
    assert doc["steps"] == da["steps"] and doc["psi_final_planned"] == pytest.approx(da["psi_final_planned"], abs=1e-9)
    assert doc["queries"]["check_goal"] == 0 and doc["timings"]["plan_s"] == 0.0  # nothing was searched
    assert doc["execution"] is not None and not doc["execution"]["diverged"], doc["execution"]
    assert doc["success_relations"] and all(doc["success_relations"].values()), doc["success_relations"]
    assert doc["psi_final_simulated"] > doc["psi_start"]


@pytest.mark.slow
def test_bad_inputs_exit_2_with_a_message(tmp_path):
    out = _run(tmp_path / "missing.yaml")
    assert out.returncode == 2 and "not found" in out.stderr and "Traceback" not in out.stderr
    bad = tmp_path / "start.yaml"
    bad.write_text("objects:\n  lid: {xyz: [0.7, 0.1]}\n")
    out = _run(scenario_path("task1_box_lid"), "--initial-state", bad, "--out", tmp_path)
    assert out.returncode == 2 and "initial_state.objects.lid.xyz" in out.stderr and "Traceback" not in out.stderr
    out = _run(scenario_path("task1_box_lid"), "--frobnicate")
    assert out.returncode == 2 and "unrecognized arguments" in out.stderr
    out = _run(scenario_path("task1_box_lid"), "--iterations", "-3")
    assert out.returncode == 2 and "--iterations" in out.stderr
    colliding = tmp_path / "colliding.yaml"
    colliding.write_text("objects:\n  small_box: {xyz: [0.72, 0.08, 0.72]}\n")  # inside the box's walls
    out = _run(scenario_path("task1_box_lid"), "--initial-state", colliding, "--out", tmp_path)
    assert out.returncode == 2 and "start state is not valid" in out.stderr
    out = _run(scenario_path("task1_box_lid"), "--plan", tmp_path / "missing.json")
    assert out.returncode == 2 and "missing.json: --plan: plan file not found" in out.stderr
    junk = tmp_path / "junk.json"
    junk.write_text("{not json")
    out = _run(scenario_path("task1_box_lid"), "--plan", junk)
    assert out.returncode == 2 and "not a readable plan file (not JSON: " in out.stderr and ", line 1)" in out.stderr
    from pydrake.math import RigidTransform

    from tai_drake.planning.plan import Plan, PlanStep
    from tai_drake.state import State

    lone = State({"lid": RigidTransform([0.7, 0.1, 0.72])})
    other = tmp_path / "other.json"
    Plan((PlanStep("lid", "table", RigidTransform(), lone, lone),), 0.0, 0.1, 0.02, True, False).save(other)
    out = _run(scenario_path("task1_box_lid"), "--plan", other)
    assert out.returncode == 2 and "steps[0].state_before.objects" in out.stderr and "Traceback" not in out.stderr
    out = _run(scenario_path("task1_box_lid"), "--plan", other, "--initial-state", bad)
    assert out.returncode == 2 and "drop --initial-state" in out.stderr


def test_output_paths_are_checked_before_any_work(tmp_path, capsys):
    """An --out that is a file, a --json that is a directory, an --html under a file: exit 2 in well under the
    time a search takes (5 s), one line naming the option, nothing written."""
    import time

    from tai_drake.cli.run import main

    a_file = tmp_path / "a_file"
    a_file.write_text("keep")
    cases = [(["--out", str(a_file)], "--out", "is a file"),
             (["--out", str(tmp_path / "o"), "--json", str(tmp_path)], "--json", "is a directory"),
             (["--out", str(tmp_path / "o"), "--html", str(a_file / "replay.html")], "--html", "not writable")]
    for args, option, message in cases:
        t = time.perf_counter()
        assert main([str(scenario_path("task1_box_lid")), *args, "--quiet"]) == 2, args
        assert time.perf_counter() - t < 5.0, args
        err = capsys.readouterr().err
        assert option in err and message in err and len(err.strip().splitlines()) == 1, (args, err)
    assert a_file.read_text() == "keep" and not (tmp_path / "o").exists()


@pytest.mark.slow
def test_initial_state_changes_the_plan(planned, tmp_path):
    a, a_dir = planned("task1_box_lid")
    start = tmp_path / "start.yaml"
    start.write_text("objects:\n  box: {xyz: [0.75, 0.12, 0.72], rpy: [0, 0, 8]}\n"
                     "  lid: {xyz: [0.75, 0.12, 0.87], rpy: [0, 0, 8]}\n")
    b = _run(scenario_path("task1_box_lid"), "--no-simulate", "--iterations", "40", "--out", tmp_path / "b",
             "--initial-state", start, "--quiet")
    assert a.returncode == 0 and b.returncode == 0, (a.stderr[-1000:], b.stderr[-1000:])
    da = json.loads((a_dir / "result.json").read_text())
    db = json.loads((tmp_path / "b" / "result.json").read_text())
    assert [s["goal_pose"]["xyz"] for s in da["steps"]] != [s["goal_pose"]["xyz"] for s in db["steps"]]
    # the small box still goes into the box, wherever the box now stands (moved by (+0.03, +0.04) m)
    small_a = [s for s in da["steps"] if s["object"] == "small_box"]
    small_b = [s for s in db["steps"] if s["object"] == "small_box"]
    assert small_a and small_b
    shift = np.subtract(small_b[-1]["goal_pose"]["xyz"], small_a[-1]["goal_pose"]["xyz"])
    assert np.allclose(shift[:2], [0.03, 0.04], atol=0.03)


@pytest.mark.slow
def test_the_plan_is_printed_before_the_simulation_which_shows_progress(tmp_path):
    """The first command's stages as a user sees them on stderr: the plan and its steps as soon as the search
    has it, then the simulation and the writing of the replay with a line at least every ~2 s of wall time
    (about 50 s). Its replay is the Task 1 replay users open: at most 3 MB, with the legend."""
    import re

    from tai_drake.visualization.replay_page import LEGEND_ID

    out = _run(scenario_path("task1_box_lid"), "--out", tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = [x for x in out.stderr.splitlines() if x.startswith("[")]
    text = [x.split("]", 1)[1].strip() for x in lines]
    stamps = [float(re.match(r"\[\s*([\d.]+) s\]", x).group(1)) for x in lines]
    plan = next(i for i, x in enumerate(text) if x.startswith("plan: "))
    assert text[plan + 1].startswith("1. move ")
    sim = text.index("executing the plan in Drake's simulator")
    progress = [i for i, x in enumerate(text) if x.startswith("simulated ")]
    writing = text.index("writing the replay")
    replay = next(i for i, x in enumerate(text) if x.startswith("replay written"))
    assert plan < sim < progress[0] and progress[-1] < writing < replay, text
    gaps = np.diff([stamps[i] for i in range(sim, replay + 1)])
    assert len(progress) >= 3 and gaps.max() < 3.0, (gaps, text)  # 2 s throttle, +1 s for one check interval
    html = tmp_path / "replay.html"
    assert html.stat().st_size <= 3_000_000, html.stat().st_size
    assert f'id="{LEGEND_ID}"' in html.read_text()
