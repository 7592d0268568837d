"""Disturbances on a real Drake simulation: drawn reproducibly from a seed, each of a kind possible at its
time, applied to the simulated plant (an object slid over its support with what rests on it), and a grasp
that closes on an object moved away catches nothing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform

from tai_drake.execution import ExecutionPlan, GraspEvent, JointTrajectory
from tai_drake.execution.disturbances import (
    DISPLACEMENT_RANGE,
    MARGIN_S,
    MAX_TURN,
    Disturbance,
    held_at,
    sample_disturbances,
)
from tai_drake.execution.simulate import execute
from tai_drake.state import BasePose
from tai_drake.world.kinematics import Kinematics

TASK = "task1_box_lid"


def _still_plan(world, duration: float, grasps=()) -> ExecutionPlan:
    """The robot standing still, backed off until the ready arm clears the table, for ``duration`` s."""
    kin = Kinematics(world, "r")
    state = world.scenario.initial()
    for dx in (0.0, -0.05, -0.1, -0.15, -0.2):
        base = BasePose(state.base.x + dx, state.base.y, state.base.yaw)
        if not kin.collision_reason(world.robot_q(base, state.torso)):
            state = state.with_base(base)
            break
    q = world.robot_q(state.base, state.torso)
    return ExecutionPlan(JointTrajectory([0.0, duration], np.vstack([q, q])), tuple(grasps), state, state)


def test_disturbances_are_drawn_from_the_seed_and_possible_when_they_strike(scenarios, worlds):
    s, w = scenarios[TASK], worlds[TASK]
    grasps = (GraspEvent("lid", "r", 3.0, 6.0, RigidTransform()), GraspEvent("small_box", "r", 9.0, 12.0,
                                                                                  RigidTransform()))
    plan = _still_plan(w, 15.0, grasps)
    a = sample_disturbances(s, plan, 40, np.random.default_rng([4, 7]))
    b = sample_disturbances(s, plan, 40, np.random.default_rng([4, 7]))
    assert a == b and len(a) == 40 and a != sample_disturbances(s, plan, 40, np.random.default_rng([5, 7]))
    assert [d.time_s for d in a] == sorted(d.time_s for d in a)
    for d in a:
        assert MARGIN_S <= d.time_s <= 15.0 - MARGIN_S
        if d.kind == "displace":  # a free object nobody holds within 1 s of the disturbance
            assert d.object not in held_at(plan, d.time_s, 1.0)
            assert DISPLACEMENT_RANGE[0] <= d.distance <= DISPLACEMENT_RANGE[1] and abs(d.turn) <= MAX_TURN
        else:  # Task 1 has no door: the other kind is taking the held object, away from its grasp events
            assert d.kind == "drop_held" and d.object in held_at(plan, d.time_s)
    assert {d.kind for d in a} == {"displace", "drop_held"}
    back = Disturbance.from_dict(a[0].to_dict())  # what result.json keeps, to 0.1 mm / 1e-4 rad
    assert (back.kind, back.object) == (a[0].kind, a[0].object) and abs(back.time_s - a[0].time_s) <= 5e-5


def test_a_displaced_box_slides_with_its_lid_and_the_run_records_it(scenarios, worlds):
    """The box slid 12 cm along -y and turned 20 deg at t = 0.5 s with the robot standing still: in the
    simulation the box ends 12 cm away (within 5 mm, after settling) and turned, its lid still on it."""
    s, w = scenarios[TASK], worlds[TASK]
    plan = _still_plan(w, 2.0)
    d = Disturbance("displace", 0.5, "box", distance=0.12, direction=-math.pi / 2, turn=math.radians(20.0))
    res = execute(s, plan, record=False, disturbances=[d], planning_world=w)
    (applied,) = res.disturbances
    assert applied.applied and abs(applied.moved - 0.12) < 1e-6 and abs(applied.turned_deg - 20.0) < 1e-3
    start = plan.start_state
    box_moved = res.final_state.pose("box").translation() - start.pose("box").translation()
    lid_moved = res.final_state.pose("lid").translation() - start.pose("lid").translation()
    np.testing.assert_allclose(box_moved[:2], [0.0, -0.12], atol=0.005)
    np.testing.assert_allclose(lid_moved[:2], box_moved[:2], atol=0.005)  # the lid rode along
    assert abs(lid_moved[2]) < 0.005  # still on the box, not dropped
    assert applied.summary() == "box moved 12 cm at t=0 s"
    assert applied.to_dict()["moved_m"] == 0.12


def test_under_disturbances_a_grasp_closes_only_on_an_object_that_is_there(scenarios, worlds):
    """A planned grasp of the small box at t = 0.5 s, the hand nowhere near it: with disturbances in play the
    weld does not snap the box into the hand; the miss is recorded and the box stays where it stood."""
    s, w = scenarios[TASK], worlds[TASK]
    plan = _still_plan(w, 1.5, (GraspEvent("small_box", "r", 0.5, 1.0, RigidTransform()),))
    far = Disturbance("displace", 1.2, "lid", distance=0.0)  # a no-op move: the run is under disturbances
    res = execute(s, plan, record=False, disturbances=[far], planning_world=w)
    assert res.missed_grasps == ("small_box",)
    moved = res.final_state.pose("small_box").translation() - plan.start_state.pose("small_box").translation()
    assert np.linalg.norm(moved) < 0.005


def test_disturb_counts_are_checked_before_any_work(tmp_path):
    import subprocess
    import sys

    from conftest import ROOT, scenario_path

    bad = subprocess.run([sys.executable, "-m", "tai_drake.run", str(scenario_path(TASK)), "--disturb", "-1",
                          "--out", str(tmp_path / "a")], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert bad.returncode == 2 and "--disturb: must be an integer of at least 0" in bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "a").exists()
    planned = subprocess.run([sys.executable, "-m", "tai_drake.evaluate", str(scenario_path(TASK)), "--trials", "1",
                              "--disturb", "1", "--out", str(tmp_path / "b")], capture_output=True, text=True,
                             cwd=ROOT, timeout=120)
    assert planned.returncode == 2 and "--disturb: only with --simulate" in planned.stderr


@pytest.mark.episode
def test_a_disturbed_run_records_and_reports_what_struck_it(tmp_path):
    """``run --disturb 1`` on Task 1 (seed 0): the disturbance drawn from the seed strikes the simulation
    and is in result.json with the pose before and after, and in the summary (a minute or two: an ``episode``
    test)."""
    import json
    import subprocess
    import sys

    from conftest import ROOT, scenario_path

    out = subprocess.run([sys.executable, "-m", "tai_drake.run", str(scenario_path(TASK)), "--disturb", "1",
                          "--out", str(tmp_path / "run")], capture_output=True, text=True, cwd=ROOT, timeout=900)
    assert out.returncode in (0, 1), out.stderr[-2000:]  # 1: the open-loop plan failed, as it may
    doc = json.loads((tmp_path / "run" / "result.json").read_text())
    (d,) = doc["execution"]["disturbances"]
    assert d["applied"] and d["kind"] in ("displace", "drop_held") and 0.5 <= d["time_s"]
    if d["kind"] == "displace":
        assert 0.05 - 1e-4 <= d["moved_m"] <= 0.20 + 1e-4
    assert f"disturbed (open loop): {d['summary']}" in out.stdout


def test_a_door_swings_part_of_the_way_back_to_where_it_started(scenarios):
    """Task 2's cabinet door opened 1.2 rad since the start: ``reopen_door`` with share 0.4 turns it 0.48 rad
    back (to 0.72 rad, within 1e-9) on the real hinge; a door still where it started is left alone."""
    from tai_drake.execution.disturbances import Disturber
    from tai_drake.world.simulation_world import build_simulation

    s = scenarios["task2_cabinet_cereal"]
    world = build_simulation(s, s.initial(), ())
    q = world.plant.GetPositions(world.plant.CreateDefaultContext(), world.robot)
    plan = ExecutionPlan(JointTrajectory([0.0, 10.0], np.vstack([q, q])), (), s.initial(), s.initial())
    context = world.new_context(q, s.initial())
    hinge, pc = world.models.hinges["cabinet_door"], world.plant_context(context)
    still = Disturber(world, plan, [Disturbance("reopen_door", 1.0, "cabinet_door", share=0.4)])
    still.apply_due(context, 1.0)
    assert not still.applied[0].applied and hinge.get_angle(pc) == 0.0
    world.turn_hinge(context, "cabinet_door", 1.2)
    swung = Disturber(world, plan, [Disturbance("reopen_door", 2.0, "cabinet_door", share=0.4)])
    swung.apply_due(context, 2.0)
    (applied,) = swung.applied
    assert applied.applied and abs(hinge.get_angle(pc) - 0.72) < 1e-9
    assert abs(applied.turned_deg - np.degrees(0.48)) < 1e-6
    assert applied.summary() == "cabinet_door swung back 28 deg at t=2 s"


def test_a_held_object_taken_goes_back_where_it_was_picked_up(scenarios):
    """Task 1's small box grasped (weld on) where it stands, then carried 30 cm up: ``drop_held`` switches the
    weld off and puts the box back at the pose it was picked from (to 1e-9 m)."""
    from tai_drake.execution.disturbances import Disturber
    from tai_drake.world.simulation_world import build_simulation

    s = scenarios[TASK]
    start = s.initial()
    probe = build_simulation(s, start, ())
    q = probe.plant.GetPositions(probe.plant.CreateDefaultContext(), probe.robot)
    c0 = probe.new_context(q, start)
    tool = probe.plant.GetFrameByName("r_gripper_tool_frame", probe.robot)
    X_GO = tool.CalcPoseInWorld(probe.plant_context(c0)).inverse() @ probe.object_pose(c0, "small_box")
    grasp = GraspEvent("small_box", "r", 1.0, 5.0, X_GO)
    world = build_simulation(s, start, (grasp,))
    plan = ExecutionPlan(JointTrajectory([0.0, 6.0], np.vstack([q, q])), (grasp,), start, start)
    context = world.new_context(q, start)
    d = Disturber(world, plan, [Disturbance("drop_held", 3.0, "small_box")])
    assert d.grasp_closes(context, 0)
    world.set_weld(context, 0, True)
    X_picked = world.object_pose(context, "small_box")
    world.set_object_pose(context, "small_box", RigidTransform(X_picked.rotation(), X_picked.translation() + [0, 0, 0.3]))
    d.apply_due(context, 3.0)
    (applied,) = d.applied
    pc = world.plant_context(context)
    assert applied.applied and not world.plant.GetConstraintActiveStatus(pc, world.welds[0].constraint)
    np.testing.assert_allclose(world.object_pose(context, "small_box").translation(), X_picked.translation(), atol=1e-9)
    assert abs(applied.moved - 0.3) < 1e-9 and applied.summary() == "small_box taken from the gripper at t=3 s"
