"""The simulated teacher: varied, successful demonstrations; doors on their hinge circle; shipped files; CLI."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

from tai_drake.demos.format import load_demonstration  # noqa: E402
from tai_drake.demos.teacher import generate_demonstration, generate_set  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.success import check_success  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"


@pytest.fixture(scope="module")
def task1():
    s = load_scenario(SCEN / "task1_box_lid.yaml")
    return s, PlanningWorld(s)


def test_task1_demos_vary_and_succeed(task1):
    scenario, world = task1
    gens = [generate_demonstration(scenario, np.random.default_rng([1, 0, i]), world=world) for i in range(5)]
    starts = np.array([g.start_state.pose("box").translation() for g in gens])
    assert np.ptp(starts[:, 0]) > 0.02 and np.ptp(starts[:, 1]) > 0.02  # start states differ
    modes = {g.truth[0].mode for g in gens}
    assert modes == {0, 1}  # the lid ends left of the box in some demos and right in others
    lid_side = [np.sign((g.final_state.pose("box").inverse() @ g.final_state.pose("lid")).translation()[1])
                for g in gens]
    assert set(lid_side) == {-1.0, 1.0}
    for g in gens:
        assert [a.object for a in g.truth] == ["lid", "small_box"]
        res = check_success(scenario, g.final_state, g.start_state, world=world)
        assert all(res.values()), res
        d = g.demonstration
        assert d.meta["frame_rate"] == 30.0 and 10.0 < d.duration < 45.0
        hand_v = np.linalg.norm(np.diff(g.clean_hand[:, :3, 3], axis=0), axis=1) * 30.0
        assert 0.5 < hand_v.max() < 1.6  # human reach speeds (reach plus walking)


def _hinge_radius_errors(scenario_file: str, door: str, seed: int):
    scenario = load_scenario(SCEN / scenario_file)
    world = PlanningWorld(scenario)
    g = generate_demonstration(scenario, np.random.default_rng(seed), world=world, kind="action", action=door)
    a = g.truth[0]
    t = g.demonstration.times
    sel = (t >= a.grasp) & (t <= a.release)
    axis = g.start_state.pose(door).translation()[:2]  # the door frame is on the hinge axis
    r_clean = np.linalg.norm(g.clean_hand[sel, :2, 3] - axis, axis=1)
    r_noisy = np.linalg.norm(g.demonstration.hand[sel, :2, 3] - axis, axis=1)
    yaw = [np.arctan2(T[1, 0], T[0, 0]) for T in g.demonstration.objects[door][sel]]
    return r_clean, r_noisy, np.degrees(np.ptp(yaw))


@pytest.mark.parametrize("scenario_file, door", [("task2_cabinet_cereal.yaml", "cabinet_door"),
                                                 ("task3_door_cabinet.yaml", "room_door")])
def test_door_hand_path_on_hinge_circle(scenario_file, door):
    r_clean, r_noisy, swing = _hinge_radius_errors(scenario_file, door, 5)
    assert swing > 60.0
    r0 = r_clean[0]
    assert np.abs(r_clean - r0).max() < 1e-3
    assert np.abs(r_noisy - r0).max() < 0.02


def test_shipped_files_load_and_regenerate_bit_for_bit(tmp_path):
    demos = SCEN / "demos"
    files = sorted(demos.glob("task*/*.json"))
    assert len(files) == 5 + 15 + 10
    for f in files[::6]:
        demo, _ = load_demonstration(f)
        assert demo.num_frames > 100
    scenario = load_scenario(SCEN / "task2_cabinet_cereal.yaml")
    target = "action_cabinet_door_001"
    generate_set(scenario, tmp_path, count=5, seed=2, only=[target])  # seed as in scenarios/demos/README.md
    assert (tmp_path / f"{target}.json").read_bytes() == (demos / "task2" / f"{target}.json").read_bytes()
    assert (tmp_path / "truth" / f"{target}.truth.json").read_bytes() == (
        demos / "task2" / "truth" / f"{target}.truth.json").read_bytes()
    for pattern in ("demos/task2/task_*.json", "demos/task2/action_*.json"):
        assert not any("truth" in str(p) for p in SCEN.glob(pattern))


def test_cli_bad_scenario_path(tmp_path):
    r = subprocess.run([sys.executable, "-m", "tai_drake.demos", "generate", str(tmp_path / "missing.yaml"),
                        "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert r.returncode == 2
    assert "missing.yaml" in r.stderr and "not found" in r.stderr
    assert "Traceback" not in r.stderr


def test_cli_actions_kind_needs_separate_actions(tmp_path):
    r = subprocess.run([sys.executable, "-m", "tai_drake.demos", "generate", str(SCEN / "task1_box_lid.yaml"),
                        "--kind", "actions", "--out", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 2 and "separate_actions" in r.stderr and "Traceback" not in r.stderr


def test_goal_beside_a_round_reference_ignores_its_yaw():
    """The bowl is symmetric about z (its yaw an arbitrary label): "cereal beside the bowl" lands at the same
    place, turned the same way, whatever the bowl's yaw, with the box standing as on the shelf (yaw 90 +- 10
    deg, the teacher's jitter), so a demonstration never turns the box round while carrying it."""
    from pydrake.math import RigidTransform, RotationMatrix

    from tai_drake.demos.teacher_scene import sample_goal
    from tai_drake.poses import yaw_of

    scenario = load_scenario(SCEN / "task2_cabinet_cereal.yaml")
    world = PlanningWorld(scenario)
    spec = next(a for a in scenario.teacher.actions if a.object == "cereal")
    base = scenario.initial()
    p_bowl = base.pose("bowl").translation()
    goals = []
    for yaw in (0.0, 1.3, -2.4):
        state = base.with_object("bowl", RigidTransform(RotationMatrix.MakeZRotation(yaw), p_bowl))
        X, _ = sample_goal(scenario, world, state, spec, np.random.default_rng(7))
        goals.append(X)
    for X in goals[1:]:
        assert np.allclose(X.GetAsMatrix4(), goals[0].GetAsMatrix4(), atol=1e-9)
    yaws = []
    for i in range(12):
        X, _ = sample_goal(scenario, world, base, spec, np.random.default_rng([3, i]))
        yaws.append(np.degrees(yaw_of(X)))
        assert 0.15 < np.linalg.norm(X.translation()[:2] - p_bowl[:2]) < 0.30
    assert np.all(np.abs(np.array(yaws) - 90.0) <= 10.0 + 1e-6), yaws
