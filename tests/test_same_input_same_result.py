"""Same scenario and seed, same plan: the budgets that decide it count iterations and retrieval attempts,
so the machine's load changes how long planning takes, never what it returns. A wall-clock cap is
explicit (``--time-budget``), holds, and says when it cut."""

import json
import subprocess
import sys

import pytest
from conftest import ROOT, scenario_path


def _run(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "tai_drake.run", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


@pytest.mark.slow
def test_same_seed_gives_the_same_plan_file_beside_a_cpu_burner(tmp_path):
    """Two runs of Task 1 with its own budgets, the second beside a process that keeps a core busy: the
    plan files are identical byte for byte (about 20 s)."""
    task = scenario_path("task1_box_lid")
    alone = _run(task, "--no-simulate", "--quiet", "--out", tmp_path / "alone")
    assert alone.returncode == 0, alone.stderr[-2000:]
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        loaded = _run(task, "--no-simulate", "--quiet", "--out", tmp_path / "loaded")
    finally:
        burner.kill()
        burner.wait()
    assert loaded.returncode == 0, loaded.stderr[-2000:]
    a, b = (tmp_path / "alone" / "plan.json").read_bytes(), (tmp_path / "loaded" / "plan.json").read_bytes()
    assert len(a) > 10_000 and a == b  # a real plan, with its joint trajectories
    docs = [json.loads((tmp_path / d / "result.json").read_text()) for d in ("alone", "loaded")]
    assert docs[0]["steps"] and docs[0]["steps"] == docs[1]["steps"] and docs[0]["search"] == docs[1]["search"]
    assert docs[0]["time_cap"] is None and "time_s" not in json.loads(a)["stats"]
    # the lazy checks' counters in the plan count queries; their seconds (which a loaded machine turned from
    # int 0 into 1 or 2 in one plan file of an evaluation's backends) stay out of it
    counts = json.loads(a)["stats"]["check_counts"]
    assert counts["collision"] > 0 and not [k for k in counts if k.endswith("_s")]


@pytest.mark.slow
def test_a_time_budget_caps_the_whole_planning_and_says_where_it_cut(tmp_path):
    """``--time-budget 2`` on Task 1 (which plans for about 4-5 s here): planning ends well before it would
    uncapped (within 1.5x the cap, a bound loose enough for a loaded machine; how close the cap holds is
    ``benchmarks/bench_time_cap.py``'s figure), even when the cap runs out inside a step's realisation, and
    result.json and the summary say so."""
    cap = 2.0
    out = _run(scenario_path("task1_box_lid"), "--no-simulate", "--iterations", "60", "--time-budget", cap,
               "--out", tmp_path)
    assert out.returncode in (0, 1), out.stderr[-2000:]
    doc = json.loads((tmp_path / "result.json").read_text())
    plan_s = doc["timings"]["plan_s"]
    assert plan_s <= 1.5 * cap, plan_s
    assert doc["time_cap"]["seconds"] == cap
    cut = doc["time_cap"]["cut"]
    assert cut or plan_s < cap  # a plan found in time is not cut
    if cut:
        assert set(cut) <= {"search", "retrieval", "realisation", "regrow"}
        assert f"the {cap:g} s time cap cut the" in out.stdout
        assert doc["search"]["time_cap_cut"] == cut
