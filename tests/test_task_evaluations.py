"""A real 3-trial evaluation of each task through ``python -m tai_drake.evaluate``, on both backends.

These run the actual search from sampled start states (about 2-5 min for all three tasks on 2 cores), so the
default test command leaves them out (``-m "not evaluation"`` in pyproject) to keep the suite under 10 min;
``.ci/run`` runs them in their own step: ``python -m pytest -q -n 0 -m evaluation``. The searches are
bounded by iterations and retrieval attempts (no wall-clock cap), so the outcome table is a function of
the seed alone: the process pool and Ray, and one worker or two, must write the same one.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, TASKS, scenario_path

from tai_drake.evaluation import OUTCOMES
from tai_drake.evaluation.trials import TrialResult

# a few iterations keep each trial to seconds; Task 3 needs its door steps realised, so a little more
ITERATIONS = {"task1_box_lid": "12", "task2_cabinet_cereal": "12", "task3_door_cabinet": "15"}


def _evaluate(task: str, out, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tai_drake.evaluate", str(scenario_path(task)), "--trials", "3", "--seed", "2",
         "--iterations", ITERATIONS[task], "--workers", "2", "--out", str(out),
         "--quiet", *extra],
        capture_output=True, text=True, timeout=1800, cwd=ROOT)


def _table(out) -> list[dict]:
    rows = [TrialResult.from_dict(json.loads(x)) for x in (out / "trials.jsonl").read_text().splitlines()]
    return [r.table_row() for r in sorted(rows, key=lambda r: r.index)]


def _plan_files(out) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "plans").glob("trial_*.json"))}


@pytest.mark.evaluation
@pytest.mark.parametrize("task", TASKS)
def test_three_trial_evaluation_same_table_on_both_backends(task, tmp_path):
    pytest.importorskip("ray", reason="Ray is not installed (pip install -e '.[ray]')")
    a = _evaluate(task, tmp_path / "process")
    assert a.returncode == 0, a.stderr[-2000:]
    doc = json.loads((tmp_path / "process" / "results.json").read_text())
    s = doc["summary"]
    assert s["trials"] == 3 and sum(s[o] for o in OUTCOMES) == 3
    assert s["error"] == 0, [t["error"] for t in doc["trials"]]
    assert s["median_plan_time_s"] > 0 and s["p90_plan_time_s"] >= s["median_plan_time_s"]
    for t in doc["trials"]:  # every trial searched for real, from its own sampled start
        assert t["queries"]["check_goal"] > 0 and t["queries"]["ik"] > 0
        assert (t["plan_file"] is not None) == bool(t["plan"])
    assert len({json.dumps(t["start_state"], sort_keys=True) for t in doc["trials"]}) == 3
    assert (tmp_path / "process" / "results.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (tmp_path / "process" / "results.md").read_text()
    assert all(f"| {i} |" in md for i in range(3))
    b = _evaluate(task, tmp_path / "ray", "--backend", "ray")
    assert b.returncode == 0, b.stderr[-2000:]
    assert _table(tmp_path / "ray") == _table(tmp_path / "process")
    plans = _plan_files(tmp_path / "process")
    assert plans and _plan_files(tmp_path / "ray") == plans  # the plans themselves, byte for byte
    if task == "task1_box_lid":  # one worker runs the three trials in turn, in one world: the same rows
        c = _evaluate(task, tmp_path / "one", "--workers", "1")
        assert c.returncode == 0, c.stderr[-2000:]
        assert _table(tmp_path / "one") == _table(tmp_path / "process")
        assert _plan_files(tmp_path / "one") == plans


def _children(pid: int) -> set[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return {int(x) for x in out.split()}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split()[2] != "Z"


@pytest.mark.evaluation
def test_sigterm_stops_the_workers_and_keeps_the_finished_trials(tmp_path):
    """SIGTERM to a running evaluation: exit 130 as for Ctrl-C within 30 s, its two worker processes gone
    (not left finishing their trials), every line of trials.jsonl a whole trial, at least the first one."""
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tai_drake.evaluate", str(scenario_path("task1_box_lid")), "--trials", "8",
         "--seed", "2", "--iterations", "12", "--workers", "2", "--out", str(out),
         "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        log = out / "trials.jsonl"
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and not (log.is_file() and log.read_text().count("\n") >= 1):
            assert proc.poll() is None, proc.communicate()[1][-2000:]
            time.sleep(0.5)
        workers = _children(proc.pid)
        assert len(workers) >= 2, workers  # the two spawned workers (and the resource tracker)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted" in err
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.2)
    assert not any(_alive(p) for p in workers), [p for p in workers if _alive(p)]
    lines = log.read_text().splitlines()
    rows = [TrialResult.from_dict(json.loads(x)) for x in lines]
    assert len(rows) >= 1 and all(r.outcome in OUTCOMES for r in rows)
    assert len(rows) < 8  # it really was stopped early
