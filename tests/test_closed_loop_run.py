"""``run --closed-loop`` end to end on Task 1, and the same disturbed episode again through the Python API
in this process: a disturbance at a fixed time on a fixed plan gives the same re-plan for the same seed.

Two whole episodes in simulation (minutes): an ``episode`` test, which CI runs in a step of its own
(``python -m pytest -q -m episode``), beside the open-loop disturbed run of ``test_disturbances``."""

from __future__ import annotations

import base64
import json
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, scenario_path

TASK = "task1_box_lid"


def _replans(replans: list[dict]) -> list[dict]:
    """A closed loop's re-plan records without their wall-clock seconds."""
    return [{k: v for k, v in r.items() if k != "planning_s"} for r in replans]


@pytest.mark.episode
def test_run_closed_loop_recovers_a_trial_the_open_loop_loses_and_replans_the_same_again(
        tmp_path, scenarios, worlds, learned_models):
    """``run --disturb 1 --seed 3``: the small box is moved 13 cm at 42 s, before its grasp (open loop that
    trial ends with the small box 62 cm off). Closed loop the step is undone, its own step repaired puts the
    small box into the box, and every success relation holds; result.json, the summary and the replay say
    so. The same episode through ``improvise`` here gives the same re-plan record and final object errors
    to 1e-9 m."""
    from tai_drake.improvise import improvise

    out = subprocess.run([sys.executable, "-m", "tai_drake.run", str(scenario_path(TASK)), "--disturb", "1",
                          "--seed", "3", "--closed-loop", "--out", str(tmp_path / "run")], capture_output=True,
                         text=True, cwd=ROOT, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    doc = json.loads((tmp_path / "run" / "result.json").read_text())
    loop = doc["closed_loop"]
    assert loop["replanned"] == 1
    (r,) = loop["replans"]
    assert (r["deviation"]["kind"], r["deviation"]["object"], r["recovery"]["kind"], r["outcome"]) == (
        "moved", "small_box", "undo", "new plan")
    assert [s.split("/")[0] for s in r["steps"]] == ["small_box"] and r["planning_s"] > 0
    assert r["method"] == "repair" and [d["action"] for d in r["redo"]] == ["small_box"]
    assert all(doc["success_relations"].values()), doc["success_relations"]
    assert not doc["execution"]["diverged"] and not doc["execution"]["knocked_over"], doc["execution"]["reason"]
    assert "closed loop: re-planned 1 time (small_box moved" in out.stdout
    assert "disturbed (closed loop): small_box moved" in out.stdout
    html = (tmp_path / "run" / "replay.html").read_text()
    blobs = b"".join(base64.b64decode(b) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)", html))
    assert b"/loop/replan1" in blobs and b"/loop/disturbance1_small_box" in blobs

    s = scenarios[TASK]
    again = improvise(s, worlds[TASK], learned_models(TASK), s.initial(), seed=3, simulate=True, disturb=1,
                      closed_loop=True)
    assert _replans(again.closed_loop.record()["replans"]) == _replans(loop["replans"])
    errors = again.closed_loop.execution.object_errors
    assert set(errors) == set(doc["execution"]["object_errors"])
    for name, e in doc["execution"]["object_errors"].items():  # each object's final pose against the plan's
        np.testing.assert_allclose(errors[name].position, e["position_m"], atol=1e-9)
        np.testing.assert_allclose(errors[name].angle_deg, e["angle_deg"], atol=1e-7)
