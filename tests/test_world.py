"""The Drake planning world of each shipped scenario: start states, FK, IK, collisions, tracking."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from tai_drake.poses import planar, rotation_distance
from tai_drake.state import BasePose
from tai_drake.world.kinematics import Carried, Kinematics

TASKS = ("task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet")

TOP_DOWN = RotationMatrix(RollPitchYaw(0.0, np.pi / 2, 0.0))  # tool x (approach) pointing down


@pytest.mark.parametrize("task", TASKS)
def test_initial_state_collision_free_and_supported(worlds, task):
    w = worlds[task]
    w.set_robot_positions(w.q_nominal)
    w.set_state(w.scenario.initial())
    assert w.contacts() == []
    assert w.robot_min_distance(0.05) > 0.0
    for name in w.movable:
        assert w.is_supported(name), name


def test_state_round_trip_through_the_plant(worlds):
    w = worlds["task1_box_lid"]
    s0 = w.scenario.initial()
    moved = s0.with_object("small_box", planar(0.6, -0.3, 0.4, 0.72)).with_base(BasePose(0.1, -0.2, 0.3), 0.25)
    w.set_state(moved)
    back = w.current_state()
    for n in moved.names:
        assert np.allclose(back.pose(n).GetAsMatrix4(), moved.pose(n).GetAsMatrix4(), atol=1e-9)
    assert np.allclose(back.base.as_array(), [0.1, -0.2, 0.3], atol=1e-12)
    assert back.torso == pytest.approx(0.25)
    w.set_state(s0)


def test_tool_frame_fk_at_zero_matches_reference(worlds):
    w = worlds["task1_box_lid"]
    q = np.zeros_like(w.q_nominal)
    X = w.tool_pose("r", q)
    assert np.allclose(X.translation(), [0.951, -0.188, 0.790675], atol=1e-6)
    q[w.base_indices] = [0.5, -0.25, np.pi / 2]
    X = w.tool_pose("r", q)  # base moved and turned: tool follows rigidly
    assert np.allclose(X.translation(), [0.5 + 0.188, -0.25 + 0.951, 0.790675], atol=1e-6)
    w.set_robot_positions(w.q_nominal)


TABLE_TARGETS = [(0.55, -0.30, 0.80), (0.60, -0.22, 0.82), (0.62, -0.45, 0.90), (0.50, 0.05, 0.85)]


@pytest.mark.parametrize("xyz", TABLE_TARGETS)
def test_ik_base_fixed_reaches_table_poses(worlds, xyz):
    w = worlds["task1_box_lid"]
    w.set_state(w.scenario.initial())
    k = Kinematics(w)
    X = RigidTransform(TOP_DOWN, xyz)
    res = k.solve(X, base=BasePose(0.0, 0.0, 0.0), torso=0.2, q_seed=w.q_nominal, rng=np.random.default_rng(1))
    assert res.success, res.reason
    dp, da = k.pose_error(res.q, X)
    assert dp < 1e-3 and np.degrees(da) < 1.0
    assert np.allclose(res.q[w.base_indices], 0.0, atol=1e-9)
    assert k.collision_reason(res.q) == ""
    assert k.in_limits(res.q)


@pytest.mark.parametrize("xyz", [(0.85, -0.3, 0.80), (0.70, 0.45, 0.85), (0.80, 0.0, 0.95)])
def test_ik_base_free_reaches_far_side_of_table(worlds, xyz):
    w = worlds["task1_box_lid"]
    w.set_state(w.scenario.initial())
    k = Kinematics(w)
    X = RigidTransform(TOP_DOWN, xyz)
    res = k.reachable(X, rng=np.random.default_rng(2))
    assert res.success, res.reason
    dp, da = k.pose_error(res.q, X)
    assert dp < 1e-3 and np.degrees(da) < 1.0
    assert k.collision_reason(res.q) == ""  # the base does not drive into the table


@pytest.mark.parametrize("turn_deg", [0.0, 90.0, 150.0, 180.0, -120.0])
def test_top_grasp_is_reached_from_the_robots_side_of_the_table(worlds, turn_deg):
    """A top grasp fixes the hand's heading only up to the wrist roll: the base faces the target from
    where the robot is, whatever way the fingers point (a grasp turned 180 deg once put the base on the
    far side of the table, a drive round it that the base planner gave up on)."""
    w = worlds["task1_box_lid"]
    w.set_state(w.scenario.initial())
    k = Kinematics(w)
    R = RotationMatrix.MakeZRotation(np.radians(turn_deg)) @ TOP_DOWN
    X = RigidTransform(R, [0.75, -0.22, 0.85])
    robot_xy = np.array([0.0, 0.0])
    seed = k.base_seed(X, facing_from=robot_xy)
    to_target = np.arctan2(-0.22, 0.75)
    assert abs(np.angle(np.exp(1j * (seed.yaw - to_target)))) < 1e-9
    res = k.reachable(X, rng=np.random.default_rng(0), facing_from=robot_xy)
    assert res.success, res.reason
    base = res.base(w)
    assert base.x < 0.45  # the table's near edge is at x = 0.45 m
    dp, da = k.pose_error(res.q, X)
    assert dp < 1e-3 and np.degrees(da) < 1.0
    # without a robot position the heading comes from the hand's z axis (deterministic, not noise)
    assert abs(np.angle(np.exp(1j * (k.base_seed(X).yaw - np.arctan2(R.matrix()[1, 2], R.matrix()[0, 2]))))) < 1e-9


def test_out_of_reach_pose_is_reported_unreachable(worlds):
    w = worlds["task1_box_lid"]
    k = Kinematics(w)
    X = RigidTransform(TOP_DOWN, [2.5, 0.0, 0.85])
    res = k.solve(X, base=BasePose(0.0, 0.0, 0.0), q_seed=w.q_nominal, rng=np.random.default_rng(0))
    assert not res.success
    assert res.reason
    X_high = RigidTransform(TOP_DOWN, [0.6, -0.2, 2.4])  # above anything the torso can lift to
    assert not k.reachable(X_high, rng=np.random.default_rng(0)).success


def test_object_inside_table_collides_but_not_one_cm_above(worlds):
    w = worlds["task1_box_lid"]
    s0 = w.scenario.initial()
    inside = s0.with_object("small_box", planar(0.9, -0.3, 0.0, 0.66))  # 6 cm into the 4 cm top
    w.set_state(inside)
    hits = w.object_contacts(["small_box"])
    assert any("table" in (c.a, c.b) for c in hits)
    above = s0.with_object("small_box", planar(0.9, -0.3, 0.0, 0.73))
    w.set_state(above)
    assert w.object_contacts(["small_box"]) == []
    assert w.is_supported("small_box")
    floating = s0.with_object("small_box", planar(0.9, -0.3, 0.0, 0.80))
    w.set_state(floating)
    assert not w.is_supported("small_box")
    w.set_state(s0)


def test_robot_driving_into_table_is_a_collision(worlds):
    w = worlds["task1_box_lid"]
    q = w.q_nominal.copy()
    q[w.base_indices] = [0.4, 0.0, 0.0]  # base front edge at 0.73 m, table edge at 0.45 m
    w.set_robot_positions(q)
    contacts = w.robot_contacts()
    assert any("table" in (c.a, c.b) for c in contacts)
    w.set_robot_positions(w.q_nominal)


def test_tracking_a_dense_line_is_fast_and_accurate(worlds):
    w = worlds["task1_box_lid"]
    w.set_state(w.scenario.initial())
    k = Kinematics(w)
    start = RigidTransform(TOP_DOWN, [0.55, -0.35, 0.95])
    res0 = k.solve(start, base=BasePose(), torso=0.2, q_seed=w.q_nominal, rng=np.random.default_rng(3))
    assert res0.success
    targets = [RigidTransform(TOP_DOWN, [0.55 + 0.1 * s, -0.35 + 0.2 * s, 0.95 - 0.1 * s]) for s in np.linspace(0, 1, 40)]
    tr = k.track(targets, [BasePose()] * len(targets), 0.2, res0.q)
    assert tr.all_feasible, tr.reasons
    for q, X in zip(tr.q, targets, strict=True):
        dp, da = k.pose_error(q, X)
        assert dp < 1e-3 and da < np.deg2rad(1.0)
    # consecutive joint configurations stay close: the warm start follows the branch
    assert np.max(np.abs(np.diff(tr.q, axis=0))) < 0.2


def test_carried_object_follows_the_gripper_and_is_checked(worlds):
    w = worlds["task1_box_lid"]
    s0 = w.scenario.initial()
    w.set_state(s0)
    k = Kinematics(w)
    X_GO = RigidTransform(RotationMatrix(RollPitchYaw(0, -np.pi / 2, 0)), [0.05, 0.0, 0.0])  # object 5 cm ahead
    carried = Carried("small_box", X_GO)
    X_free = RigidTransform(TOP_DOWN, [0.6, -0.3, 0.95])
    res = k.solve(X_free, base=BasePose(), torso=0.2, q_seed=w.q_nominal, carried=carried, rng=np.random.default_rng(4))
    assert res.success, res.reason
    X_WO = w.object_pose("small_box")
    X_expect = w.tool_pose("r", res.q) @ X_GO
    assert np.allclose(X_WO.GetAsMatrix4(), X_expect.GetAsMatrix4(), atol=1e-9)
    # lowering the tool pushes the carried box into the table: reported as the object's collision
    X_low = RigidTransform(TOP_DOWN, [0.6, -0.3, 0.75])
    low = k.solve(X_low, base=BasePose(), torso=0.2, q_seed=res.q, carried=carried, collision_free=False)
    assert low.success
    assert "small_box" in k.collision_reason(low.q, carried) and "table" in k.collision_reason(low.q, carried)
    w.set_state(s0)


def test_rotation_distance_helper_agrees_with_drake():
    R1 = RotationMatrix(RollPitchYaw(0.1, 0.2, 0.3))
    R2 = RotationMatrix(RollPitchYaw(-0.2, 0.4, 1.0))
    expect = R1.InvertAndCompose(R2).ToAngleAxis().angle()
    assert rotation_distance(R1.matrix(), R2.matrix()) == pytest.approx(expect, abs=1e-12)


def test_a_box_on_a_bowls_rim_is_not_supported_but_on_the_table_it_is(worlds):
    """The Task 2 goal that tipped over in simulation: the cereal box set down 12 cm from the bowl's centre
    rested on the bowl's rim (7 cm above the table), its centre of mass over the table, not the bowl."""
    w = worlds["task2_cabinet_cereal"]
    s = w.scenario.initial()
    bowl = s.pose("bowl").translation()
    yaw36 = RotationMatrix.MakeZRotation(np.radians(36.0))
    on_rim = RigidTransform(yaw36, [bowl[0] + 0.06, bowl[1] - 0.11, 0.7918])
    w.set_state(s.with_object("cereal", on_rim), robot_base=False)
    assert not w.object_contacts(["cereal"], tolerance=3e-3)
    assert not w.is_supported("cereal")
    on_table = RigidTransform(yaw36, [bowl[0] + 0.06, bowl[1] - 0.25, 0.7201])
    w.set_state(s.with_object("cereal", on_table), robot_base=False)
    assert w.is_supported("cereal")
    # a lid spanning the box's rim rests on four walls, none of them under its centre
    w1 = worlds["task1_box_lid"]
    w1.set_state(w1.scenario.initial(), robot_base=False)
    assert w1.is_supported("lid") and w1.is_supported("small_box")


def test_tracking_turns_the_wrist_over_at_its_straight_stop(worlds):
    """The PR2's wrist flex stops at 0 (straight), where the forearm and wrist rolls align. A hand path
    that the current wrist branch could only follow by bending past that stop is tracked on the other
    branch (forearm roll + pi, flex mirrored, wrist roll - pi): every waypoint within 1 mm / 1 deg, the
    flex inside its limits, the jump made once."""
    w = worlds["task1_box_lid"]
    w.set_state(w.scenario.initial())
    k = Kinematics(w)
    arm = w.arm_indices["r"]
    q0 = w.q_nominal.copy()
    q0[arm] = [-0.4, 0.3, -0.6, -1.2, 1.0, -0.3, 0.5]
    # the hand poses of a joint path whose wrist flex runs from -0.3 through 0 to +0.3 (past the stop)
    targets = []
    for f in np.linspace(-0.3, 0.3, 25):
        qi = q0.copy()
        qi[arm[5]] = f
        qi[arm[0]] += 0.2 * (f + 0.3)  # and the shoulder pans a little, so the path is not a pure wrist turn
        targets.append(w.tool_pose("r", qi))
    tr = k.track(targets, [BasePose()] * len(targets), float(q0[w.torso_index]), q0, check_collisions=False)
    assert tr.all_feasible, tr.reasons
    for q, X in zip(tr.q, targets, strict=True):
        dp, da = k.pose_error(q, X)
        assert dp < 1e-3 and da < np.deg2rad(1.0)
        assert -2.0944 - 1e-6 <= q[arm[5]] <= 1e-6  # the flex never passes its stop
    flips = np.abs(np.diff(tr.q[:, arm[4]])) > 1.0
    assert flips.sum() == 1  # one turn-over, the forearm roll by ~pi
    i = int(np.argmax(flips))
    assert abs(abs(tr.q[i + 1, arm[4]] - tr.q[i, arm[4]]) - np.pi) < 0.3
