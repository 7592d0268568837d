"""Physics execution: a Task 1 pick-and-place planned with the world's IK, run in the SAP simulation.

The pick-and-place is built here (not by the planner) from ``Kinematics``: the right gripper grasps
``small_box`` from above (tool x down, tool y along the box's 8 cm y, tool 5 cm below the box top), lifts it
10 cm, the base drives 15 cm in +x with the arm still, the box is lowered, released and the gripper retreats.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from tai_drake.execution import ExecutionPlan, GraspEvent, JointTrajectory
from tai_drake.execution.simulate import execute
from tai_drake.poses import rotation_distance
from tai_drake.state import BasePose, State
from tai_drake.world.kinematics import Carried, Kinematics
from tai_drake.world.planning_world import PlanningWorld
from tai_drake.world.simulation_world import build_simulation

BASE_GRASP = BasePose(-0.05, -0.2, 0.0)
TORSO = 0.2  # m: the torso rises to this during the approach (within its 0.013 m/s limit from 0.15)
APPROACH_TIME = 4.0
MOVE = np.array([0.15, 0.0, 0.0])  # the box moves with the base
LIFT = 0.10
PLACE_CLEARANCE = 0.001  # the box is let go 1 mm above the table
TRACKING_BOUND = 0.02  # rad (arm joints) / m: the bound the test asserts


def _line(X_a: RigidTransform, X_b: RigidTransform, n: int) -> list[RigidTransform]:
    return [RigidTransform(X_a.rotation(), X_a.translation() + s * (X_b.translation() - X_a.translation()))
            for s in np.linspace(0.0, 1.0, n)]


def _segment(q: np.ndarray, duration: float) -> JointTrajectory:
    return JointTrajectory(np.linspace(0.0, duration, len(q)), q)


def _dwell(q: np.ndarray, duration: float) -> JointTrajectory:
    return JointTrajectory([0.0, duration], np.vstack([q, q]))


def _clear_start(world: PlanningWorld, kin: Kinematics) -> State:
    """The scenario's start with the base backed off until the ready arm clears the table."""
    state = world.scenario.initial()
    for dx in (0.0, -0.05, -0.1, -0.15, -0.2):
        base = BasePose(state.base.x + dx, state.base.y, state.base.yaw)
        if not kin.collision_reason(world.robot_q(base, state.torso)):
            return state.with_base(base)
    raise AssertionError("no collision-free start for the ready arm")


def pick_and_place_plan(world: PlanningWorld, lift: float = LIFT) -> ExecutionPlan:
    """Task 1: small_box picked from above, moved 15 cm in +x, put down. Every waypoint is IK- and
    collision-checked in the planning world. The idle left arm is tucked here (the planner parks it beside
    its shoulder instead, which meets the table when the base drives under the table top as this plan does)."""
    from tai_drake.world import pr2

    parked = world.q_nominal.copy()
    world.q_nominal[world.arm_indices["l"]] = pr2.TUCKED_ARM["l"]
    try:
        return _pick_and_place_plan(world, lift)
    finally:
        world.q_nominal[:] = parked


def _pick_and_place_plan(world: PlanningWorld, lift_height: float) -> ExecutionPlan:
    kin = Kinematics(world, "r")
    state = _clear_start(world, kin)
    X_WO = state.pose("small_box")
    y = X_WO.rotation().matrix()[:, 1]
    x = np.array([0.0, 0.0, -1.0])
    X_WG = RigidTransform(RotationMatrix(np.column_stack([x, y, np.cross(x, y)])),
                          X_WO.translation() + [0.0, 0.0, 0.05])
    X_GO = X_WG.inverse() @ X_WO
    up = np.array([0.0, 0.0, LIFT])
    torso = TORSO
    base_place = BasePose(BASE_GRASP.x + MOVE[0], BASE_GRASP.y + MOVE[1], BASE_GRASP.yaw)

    q_start = world.robot_q(state.base, state.torso)
    X_pre = RigidTransform(X_WG.rotation(), X_WG.translation() + up)
    pre = kin.solve(X_pre, base=BASE_GRASP, torso=torso, q_seed=world.robot_q(BASE_GRASP, torso))
    assert pre.success, pre.reason
    # approach: base, torso and arm together, straight in joint space
    approach = np.array([q_start + s * (pre.q - q_start) for s in np.linspace(0, 1, 31)])
    for q in approach:
        assert not kin.collision_reason(q), kin.collision_reason(q)
    descend = kin.track(_line(X_pre, X_WG, 21), [BASE_GRASP] * 21, torso, pre.q)
    q_grasp = descend.q[-1]
    carried = Carried("small_box", X_GO)
    world.set_state(state)
    X_lift = RigidTransform(X_WG.rotation(), X_WG.translation() + [0.0, 0.0, lift_height])
    lift = kin.track(_line(X_WG, X_lift, 21), [BASE_GRASP] * 21, torso, q_grasp, carried=carried,
                     ignore_collisions_with=["table"])
    q_up = lift.q[-1]
    drive = np.array([q_up.copy() for _ in range(31)])
    for i, s in enumerate(np.linspace(0, 1, 31)):
        drive[i, world.base_indices] = (1 - s) * BASE_GRASP.as_array() + s * base_place.as_array()
    X_above = RigidTransform(X_WG.rotation(), X_lift.translation() + MOVE)
    X_place = RigidTransform(X_WG.rotation(), X_WG.translation() + MOVE
                             + [0.0, 0.0, PLACE_CLEARANCE if lift_height > 0 else 0.0])
    lower = kin.track(_line(X_above, X_place, 21), [base_place] * 21, torso, drive[-1], carried=carried,
                      ignore_collisions_with=["table"])
    retreat = kin.track(_line(X_place, RigidTransform(X_WG.rotation(), X_place.translation() + up), 21),
                        [base_place] * 21, torso, lower.q[-1])
    for name, tr in (("descend", descend), ("lift", lift), ("lower", lower), ("retreat", retreat)):
        assert tr.all_feasible, (name, tr.first_failure, tr.reasons[tr.first_failure])

    parts = [_segment(approach, APPROACH_TIME), _segment(descend.q, 1.5), _dwell(q_grasp, 0.5),
             _segment(lift.q, 1.0), _segment(drive, 2.0), _segment(lower.q, 1.0), _dwell(lower.q[-1], 0.6),
             _segment(retreat.q, 1.0)]
    traj = JointTrajectory.concatenate(parts)
    t_grasp = APPROACH_TIME + 1.5
    t_release = t_grasp + 0.5 + 1.0 + 2.0 + 1.0 + 0.2
    grasp = GraspEvent("small_box", "r", t_grasp, t_release, X_GO)
    expected = state.with_object("small_box", RigidTransform(X_WO.rotation(), X_WO.translation() + MOVE))
    expected = expected.with_base(base_place, TORSO)
    return ExecutionPlan(traj, (grasp,), state, expected)


# ------------------------------------------------------------------------------------------------ tests


def test_trajectory_interpolates_holds_and_round_trips():
    traj = JointTrajectory([0.0, 1.0, 2.0], [[0.0, 1.0], [1.0, 1.0], [1.0, 3.0]])
    np.testing.assert_allclose(traj.value(1.0), [1.0, 1.0])
    np.testing.assert_allclose(traj.value(5.0), [1.0, 3.0])
    np.testing.assert_allclose(traj.derivative(5.0), [0.0, 0.0])
    np.testing.assert_allclose(traj.derivative(0.0), [0.0, 0.0], atol=1e-12)  # zero end velocities
    assert 0.0 <= traj.value(0.5)[0] <= 1.0  # shape preserving: no overshoot
    again = JointTrajectory.from_dict(traj.to_dict())
    np.testing.assert_array_equal(again.q, traj.q)
    linear = JointTrajectory([0.0, 2.0], [[0.0], [2.0]], "linear")
    np.testing.assert_allclose(linear.derivative(1.0), [1.0])
    with pytest.raises(ValueError):
        JointTrajectory([0.0, 0.0], [[0.0], [1.0]])
    g = GraspEvent("small_box", "r", 1.0, math.inf, RigidTransform([0.0, 0.0, 0.05]))
    assert GraspEvent.from_dict(g.to_dict()).t_release == math.inf


@pytest.fixture(scope="module")
def task1_plan(worlds):
    return pick_and_place_plan(worlds["task1_box_lid"])


@pytest.fixture(scope="module")
def task1_result(scenarios, task1_plan):
    return execute(scenarios["task1_box_lid"], task1_plan)


@pytest.mark.slow
def test_task1_pick_and_place_moves_the_small_box_in_simulation(task1_plan, task1_result):
    r = task1_result
    print(r.summary())
    assert not r.diverged, r.reason
    err = r.object_errors["small_box"]
    assert err.position < 0.015 and err.angle_deg < 5.0, err
    start = task1_plan.start_state
    for name in ("box", "lid"):
        moved = np.linalg.norm(r.final_state.pose(name).translation() - start.pose(name).translation())
        assert moved < 0.005, (name, moved)
    assert r.contacts == (), r.contacts
    assert r.knocked_over == ()
    assert r.arm_tracking_error("r") < TRACKING_BOUND, r.tracking_error_max
    base_err = max(r.tracking_error_max[j] for j in ("x", "y", "theta"))
    assert base_err < TRACKING_BOUND, r.tracking_error_max
    assert r.succeeded
    # the box rests on the table where the simulation put it, upright
    X = r.final_state.pose("small_box")
    assert abs(X.translation()[2] - 0.72) < 0.003
    assert rotation_distance(X.rotation().matrix(), start.pose("small_box").rotation().matrix()) < np.radians(5)


def test_cabinet_door_hangs_on_its_hinge_at_the_scenario_pose(scenarios):
    scenario = scenarios["task2_cabinet_cereal"]
    world = build_simulation(scenario, scenario.initial(), [])
    assert "cabinet_door" in world.models.hinges
    joint = world.plant.GetJointByName("cabinet_door_hinge")
    assert joint is world.models.hinges["cabinet_door"] or joint.index() == world.models.hinges["cabinet_door"].index()
    q0 = world.plant.GetPositions(world.plant.CreateDefaultContext(), world.robot)
    context = world.new_context(q0)
    pc = world.plant_context(context)
    joint.set_angle(pc, 0.0)
    X_sim = world.object_pose(context, "cabinet_door")
    X_scn = scenario.initial().pose("cabinet_door")
    assert np.linalg.norm(X_sim.translation() - X_scn.translation()) < 1e-3
    assert rotation_distance(X_sim.rotation().matrix(), X_scn.rotation().matrix()) < 1e-6
    # a door pose 30 deg open in the start state becomes a hinge angle of 30 deg
    X_open = X_scn @ RigidTransform(RotationMatrix.MakeZRotation(np.radians(30)), [0.0, 0.0, 0.0])
    opened = world.new_context(q0, scenario.initial().with_object("cabinet_door", X_open))
    assert abs(joint.get_angle(world.plant_context(opened)) - np.radians(30)) < 1e-9


def _push_into_table_plan(world: PlanningWorld) -> ExecutionPlan:
    """The right hand pushed 3 cm into the table top in 0.8 s: an unplanned contact by construction."""
    kin = Kinematics(world, "r")
    state = _clear_start(world, kin)
    x = np.array([0.0, 0.0, -1.0])
    y = np.array([0.0, 1.0, 0.0])
    X_in = RigidTransform(RotationMatrix(np.column_stack([x, y, np.cross(x, y)])), [0.62, -0.2, 0.69])
    q_start = world.robot_q(state.base, state.torso)
    res = kin.solve(X_in, base=state.base, torso=state.torso, q_seed=q_start, collision_free=False)
    assert res.success, res.reason
    traj = JointTrajectory([0.0, 0.8, 1.0], np.vstack([q_start, res.q, res.q]))
    return ExecutionPlan(traj, (), state, state)


def test_unplanned_contact_is_reported_and_replay_html_holds_the_recording(scenarios, worlds, tmp_path):
    from pydrake.geometry import Meshcat

    from tai_drake.visualization import draw_spheres, html_has_animation, record_execution

    scenario = scenarios["task1_box_lid"]
    plan = _push_into_table_plan(worlds["task1_box_lid"])
    meshcat = Meshcat()
    draw_spheres(meshcat, "plan/gmm", np.array([[0.7, -0.2, 0.9], [0.7, 0.0, 0.9]]), 0.02)
    assert not html_has_animation(meshcat.StaticHtml())
    html = tmp_path / "replay.html"
    result = record_execution(scenario, plan, meshcat, html)
    print(result.summary())
    assert not result.succeeded
    touched = {(c.robot_body, c.other) for c in result.contacts}
    assert any(other == "table" and body.startswith("pr2/r_") for body, other in touched), touched
    assert result.arm_tracking_error("r") > 0.01  # the table holds the hand back
    text = html.read_text()
    assert html.stat().st_size > 100_000
    assert "animation" in text
    assert html_has_animation(text)  # the recorded set_animation command itself, not just three.js code


@pytest.mark.slow
def test_a_held_box_dragged_along_the_table_is_an_unplanned_contact(scenarios, worlds):
    """The pick-and-place with no lift: the held box slides 15 cm over the table top. Resting on the table
    at the grasp and at the release is planned; touching it mid-carry is reported as the held box's
    contact with the table, and the execution does not succeed (whereas the lifted plan touches nothing)."""
    plan = pick_and_place_plan(worlds["task1_box_lid"], lift=0.0)
    result = execute(scenarios["task1_box_lid"], plan, record=False)
    print(result.summary())
    held = [c for c in result.contacts if c.robot_body == "small_box (held)"]
    assert held and held[0].other == "table", result.contacts
    g = plan.grasps[0]
    assert g.t_grasp + 1.0 < held[0].t_first and held[0].t_last < g.t_release - 1.0
    assert not result.succeeded and "small_box (held)" in result.failure


def test_demonstrations_drawn_into_the_replay(scenarios):
    """``run --demos``: each task demonstration's hand, torso and moved objects become Meshcat paths; objects
    that only jitter with the tracker's noise (the table, the box: ~2 cm) are left out."""
    from pydrake.geometry import Meshcat

    from tai_drake.demos.format import load_demonstration
    from tai_drake.learning.pipeline import learning_inputs
    from tai_drake.visualization.plan_drawing import draw_demonstrations

    files = learning_inputs(scenarios["task1_box_lid"]).task_files[:2]
    demos = {f.stem: load_demonstration(f)[0] for f in files}
    meshcat = Meshcat()
    assert draw_demonstrations(meshcat, demos) == 2
    for name, demo in demos.items():
        for part in ("hand", "torso", "lid", "small_box"):
            assert meshcat.HasPath(f"/demos/{name}/{part}"), part
        assert not meshcat.HasPath(f"/demos/{name}/table") and not meshcat.HasPath(f"/demos/{name}/box")
        assert np.ptp(demo.objects["lid"][:, :3, 3], axis=0).max() > 0.1  # the lid is taken off in each


@pytest.mark.slow
def test_the_monitor_period_changes_what_is_watched_not_the_physics(scenarios, task1_plan, task1_result):
    """Checking every 20 ms instead of the scenario's 10 ms: the plant still steps at its time step and the
    grasps switch at their own times, so the run ends in the same state to the last digit; only the checks
    are fewer."""
    import dataclasses

    scenario = scenarios["task1_box_lid"]
    assert (scenario.simulation.plant_config.time_step, scenario.simulation.monitor_period_s) == (0.002, 0.01)
    coarse = dataclasses.replace(scenario, simulation=dataclasses.replace(scenario.simulation, monitor_period_s=0.02))
    r = execute(coarse, task1_plan)
    assert r.succeeded and task1_result.succeeded, (r.failure, task1_result.failure)
    for name in task1_plan.start_state.names:
        np.testing.assert_allclose(r.final_state.pose(name).GetAsMatrix4(),
                                   task1_result.final_state.pose(name).GetAsMatrix4(), rtol=0, atol=1e-12)
    assert r.sim_time == pytest.approx(task1_result.sim_time, abs=1e-9)
