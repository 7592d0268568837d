"""Realising one plan step on the PR2 when the learned motion does not fit the scene as it is.

Real Drake world of Task 1; the learned model is the shipped one (or relearned once per session).
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RotationMatrix

from tai_drake.improvise import make_problem
from tai_drake.planning.plan import PlanStep
from tai_drake.state import BasePose
from tai_drake.world.failures import FailureKind

TASK = "task1_box_lid"


def _lid_off(state):
    """The start state with the lid put down on the table beside the box (as the first step leaves it)."""
    lid = state.pose("lid")
    return state.with_object("lid", RigidTransform(lid.rotation(), [0.70, 0.42, 0.72]))


@pytest.mark.slow
def test_direct_reach_grasps_a_turned_small_box_without_touching_its_neighbours(scenarios, worlds, learned_models):
    """The textbook reach (joint-space move to a pre-grasp, straight approach) as the only strategy: the
    small box turned by -35 deg (the partial plans of the Task 1 evaluation had it near there) is
    grasped from the robot's side of the table, every waypoint collision checked, the hand at the grasp
    within 5 mm / 3 deg when the fingers close."""
    s, w = scenarios[TASK], worlds[TASK]
    learned = learned_models(TASK)
    before = _lid_off(s.initial())
    X_box = before.pose("small_box")
    turned = RigidTransform(RotationMatrix.MakeZRotation(np.radians(-35.0)), X_box.translation())
    before = before.with_object("small_box", turned)
    box = before.pose("box")
    goal = RigidTransform(box.rotation(), box.translation() + [0.0, 0.0, 0.01])  # as the teacher left it
    after = before.with_object("small_box", goal)
    problem = make_problem(s, learned, w, before)
    problem.config = dataclasses.replace(problem.config, strategies=("direct",))
    w.set_state(before, robot_base=False)
    assert not w.object_contacts(["small_box"])
    real = problem.realize_step(None, PlanStep("small_box", "box", goal, before, after))
    assert real.feasible, real.reason
    m = real.payload
    i_grasp = int(np.searchsorted(m.times, m.t_grasp))
    X_grasp = turned @ RigidTransform(learned.skills["small_box"].grasp)
    X_hand = w.tool_pose(m.side, m.q[i_grasp])
    assert np.linalg.norm(X_hand.translation() - X_grasp.translation()) < 0.005
    R_err = X_hand.rotation().inverse() @ X_grasp.rotation()
    assert np.degrees(R_err.ToAngleAxis().angle()) < 3.0
    reach = slice(*m.segments["reach"])
    assert np.all(m.q[reach, w.base_indices[0]] < 0.45)  # the base stays on the robot's side of the table


@pytest.mark.slow
def test_lid_carried_clear_of_everything_in_transit(scenarios, worlds, learned_models):
    """Lid off the box onto the table (the goal Task 1's plan picked from the initial state). The realised
    carry keeps ``TRANSIT_CLEARANCE`` (8 mm) from everything between lifting off and setting down (the
    middle 80 %), by an independent distance query on the planned joints. And the rule bites: with the
    small box moved to 3 mm under the lid at mid-carry the same joints are cut by then ("grazes"), with
    it where it stood they pass. (Planned to pass the box's rim at 0.04 mm, a lid was dragged across it in the simulator.)"""
    from tai_drake.planning.drake_problem.tracking import TRANSIT_CLEARANCE
    from tai_drake.world.kinematics import Carried, TrackResult
    from tai_drake.world.shapes import geometry_bounds_in_body

    s, w = scenarios[TASK], worlds[TASK]
    learned = learned_models(TASK)
    before = s.initial()
    goal = RigidTransform(RotationMatrix.MakeZRotation(-0.0466), [0.7055, 0.3730, 0.7196])
    after = before.with_object("lid", goal)
    problem = make_problem(s, learned, w, before)
    real = problem.realize_step(None, PlanStep("lid", "table", goal, before, after))
    assert real.feasible, real.reason
    m = real.payload
    a, b = m.segments["manipulate"]
    n = b - a
    X_GO = RigidTransform(m.X_GO)
    margin = TRANSIT_CLEARANCE

    def lid_at(i, state):
        w.set_state(state, robot_base=False)
        w.set_robot_positions(m.q[i])
        X = w.tool_pose(m.side, m.q[i]) @ X_GO
        w.set_object_pose("lid", X)
        return X

    closest = np.inf
    for i in range(a + int(0.1 * n), a + int(0.9 * n)):
        lid_at(i, before)
        closest = min(closest, w.object_clearance("lid", 0.05)[0])
    assert closest >= margin - 1e-4, closest

    mid = a + n // 2
    X_lid = lid_at(mid, before)
    lid_bottom = X_lid.translation()[2] + geometry_bounds_in_body(w, "lid")[0][2]
    box = RigidTransform(X_lid.translation()[:2].tolist() + [lid_bottom - 0.003 - 0.10])  # 0.10 m tall
    for state, cut in ((before.with_object("small_box", box), True), (before, False)):
        w.set_state(state, robot_base=False)
        res = TrackResult(m.q[a:b].copy(), np.ones(n, bool), [None] * n)
        out = problem.tracker.clear_in_transit(res, Carried("lid", X_GO))
        assert (not out.all_feasible) == cut, out.reasons[out.first_failure] if not out.all_feasible else ""
        if cut:  # typed: the two bodies and the distance (3 mm gap, under the transit clearance), then "not reached"
            f = out.failures[out.first_failure]
            assert f.kind is FailureKind.GRAZES and f.bodies == ("lid", "small_box") and 0.0 <= f.depth < margin
            assert str(f) == f"carried lid grazes small_box ({1e3 * f.depth:.1f} mm)" == out.reasons[out.first_failure]
            assert f.label == "carried lid grazes small_box"
            assert all(x.kind is FailureKind.NOT_REACHED for x in out.failures[out.first_failure + 1:])
            assert out.first_failure <= mid - a


def test_learned_base_path_is_kept_off_the_table_edge(scenarios, worlds, learned_models):
    """A re-anchored base path that runs the base 6 cm into a table leg is backed off along its heading
    until the base touches nothing, smoothly (neighbouring waypoints move < 2 cm apart), and the part
    of the path that was clear is left where it was."""
    s, w = scenarios[TASK], worlds[TASK]
    problem = make_problem(s, learned_models(TASK), w, s.initial())
    w.set_state(s.initial(), robot_base=False)
    q = problem.q_start.copy()
    # the base's front edge is 0.334 m ahead of its centre and passes under the table top; the near left
    # leg's face is at x = 0.475 m, y = 0.65 m
    xs = np.linspace(-0.3, 0.20, 51)
    bases = [BasePose(float(x), 0.65, 0.0) for x in xs]
    cleared = problem.stands.clear_bases(bases, q)
    moved = np.array([b.x - c.x for b, c in zip(bases, cleared, strict=True)])
    assert moved.max() > 0.04
    assert np.all(moved >= -1e-12) and np.all(moved <= 0.1 + 1e-9)
    assert np.all(moved[xs < -0.1] == 0.0)
    assert np.max(np.abs(np.diff([c.x for c in cleared]))) < 0.02
    for c in cleared:
        w.set_robot_positions(w.robot_q(c, float(q[w.torso_index]), template=q))
        assert not [hit for hit in w.robot_contacts() if "pr2/base_link" in (hit.a, hit.b)], c


def test_placing_path_comes_straight_down_onto_the_place():
    """Up, across, then down: over the last 30 % of the path the hand only descends (no sideways drag over
    a bowl's rim at the final height), and it ends exactly at the place."""
    from tai_drake.planning.drake_problem.paths import placing_path

    X_from = RigidTransform(RotationMatrix.MakeZRotation(0.4), [0.3, -0.2, 0.95])
    X_to = RigidTransform(RotationMatrix.MakeZRotation(-0.3), [0.8, 0.4, 0.80])
    path = placing_path(X_from, X_to, dt=0.05, arc=0.08)
    p = np.array([X.translation() for X in path])
    np.testing.assert_allclose(p[-1], X_to.translation(), atol=1e-9)
    np.testing.assert_allclose(path[-1].rotation().matrix(), X_to.rotation().matrix(), atol=1e-9)
    tail = p[int(0.7 * len(p)):]
    assert np.max(np.linalg.norm(tail[:, :2] - X_to.translation()[:2], axis=1)) < 1e-3
    assert np.all(np.diff(tail[:, 2]) <= 1e-12)
    assert tail[0, 2] > X_to.translation()[2] + 0.075  # it arrives above the place by the arc's height


@pytest.mark.slow
def test_room_door_pulled_open_ends_with_the_arm_clear_of_it_and_folded(scenarios, worlds, learned_models):
    """Task 3's room door opens toward the robot and turns its handle away: after letting go the arm must get
    off the slab and fold without touching it. Every waypoint from the release on touches nothing (the door
    at its goal), and the step ends in the carry configuration. Where folding straight back would swing the
    arm through the slab, the step slides the hand off past the free edge first (segment ``clear``: the base
    stays, the hand moves at least 15 cm), and the step ends folded; else the next step's retract (straight,
    backed off or sampled) folds the arm from where it ends, touching nothing. (The models learned at 586fe77
    ended wrapped round the edge at 73 deg; later ones let go elsewhere.)"""
    task = "task3_door_cabinet"
    s, w = scenarios[task], worlds[task]
    learned = learned_models(task)
    start = s.initial()
    problem = make_problem(s, learned, w, start)
    art = learned.skills["room_door"].motion.articulation
    goal = RigidTransform(art.pose_at(start.pose("room_door").GetAsMatrix4(), np.deg2rad(73.0)))
    after = start.with_object("room_door", goal)
    real = problem.realize_step(None, PlanStep("room_door", "room_door", goal, start, after))
    assert real.feasible, real.reason
    m = real.payload
    w.set_state(after, robot_base=False)
    i_release = int(np.searchsorted(m.times, m.t_release))
    for q in m.q[i_release + 1:]:
        assert problem.kin.collision_reason(q) == ""
    arm = w.arm_indices[m.side]
    if "clear" in m.segments:
        np.testing.assert_allclose(m.q[-1][arm], w.q_nominal[arm], atol=1e-9)
        a, b = m.segments["clear"]
        assert b - a >= 5
        p0 = w.tool_pose(m.side, m.q[a - 1]).translation()
        assert max(np.linalg.norm(w.tool_pose(m.side, q).translation() - p0) for q in m.q[a:b]) > 0.15
    else:  # the next step's retract (straight, backed off, or sampled) gets the arm folded, touching nothing
        q_fold = m.q[-1].copy()
        q_fold[arm] = w.q_nominal[arm]
        retract, why = problem.posture.retract(m.q[-1], q_fold)
        assert why is None, why
        np.testing.assert_allclose(retract[-1][arm], w.q_nominal[arm], atol=1e-9)
        for qi in retract:
            assert problem.kin.collision_reason(qi) == ""


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-0.3, 0.3), min_size=6, max_size=40), st.floats(0.5, 4.0))
def test_accel_limited_times_only_stretch_and_bound_the_speed_change(steps, a):
    """``accel_limited_times``: times never shrink (speed limits met before still hold), and between
    consecutive pieces each joint's speed changes by at most a x the piece's duration (1e-6 slack)."""
    from tai_drake.planning.drake_problem.paths import accel_limited_times

    dq = np.array(steps)
    q = np.column_stack([np.concatenate([[0.0], np.cumsum(dq)]), np.concatenate([[0.0], np.cumsum(-0.5 * dq)])])
    times = np.arange(len(q)) * 0.05
    out = accel_limited_times(q, times, np.array([a, 2 * a]), passes=6)
    assert out[0] == times[0]
    assert np.all(np.diff(out) >= np.diff(times) - 1e-12)
    v = np.diff(q, axis=0) / np.diff(out)[:, None]
    dt = np.diff(out)
    for i in range(1, len(dt)):
        assert np.all(np.abs(v[i] - v[i - 1]) <= np.array([a, 2 * a]) * max(dt[i], dt[i - 1]) + 1e-6)


@pytest.mark.slow
def test_cereal_is_carried_to_a_table_end_it_can_be_set_down_from(scenarios, worlds, learned_models):
    """Task 2, evaluation trial 2 of seed 2 (the door already open): the cereal, 4 cm nearer the table than
    in the initial state, is to stand beside the bowl turned 20 deg, its side grasp then pointing at -70 deg.
    IK reaches that place first from beyond the table's far end, which no drive with the box gets to (the
    0.8 m gap between table and cabinet); the direct reach's step drives to the table's near end instead and
    sets the box down from there: every carry waypoint touches nothing, the hand ends at the place."""
    from tai_drake.planning.motion_plan import RobotContext
    from tai_drake.world.kinematics import Carried

    task = "task2_cabinet_cereal"
    s, w = scenarios[task], worlds[task]
    learned = learned_models(task)

    def pose(xyz, yaw_deg):
        return RigidTransform(RotationMatrix.MakeZRotation(np.radians(yaw_deg)), xyz)

    start = s.initial()
    start = start.with_object("cereal", pose([1.029544, -0.717739, 0.75], 87.1))
    start = start.with_object("bowl", pose([0.848027, 1.042702, 0.72], 29.9))
    before = start.with_object("cabinet_door", pose([0.848515, -1.102193, 0.02], 79.8))
    goal = pose([0.905430, 0.850736, 0.719606], 20.3)
    after = before.with_object("cereal", goal)
    problem = make_problem(s, learned, w, start)
    problem.config = dataclasses.replace(problem.config, strategies=("direct",))
    q = w.robot_q(BasePose(-0.348320, -0.709841, 0.209704), 0.2)  # where the door step left the robot
    real = problem.realize_step(RobotContext(q), PlanStep("cereal", "table", goal, before, after))
    assert real.feasible, real.reason
    m = real.payload
    carried = Carried("cereal", RigidTransform(m.X_GO))
    w.set_state(after, robot_base=False)
    a, b = m.segments["manipulate"]
    for qi in m.q[a:b]:
        assert problem.kin.collision_reason(qi, carried) == ""
    X_place = goal @ RigidTransform(learned.skills["cereal"].grasp)
    assert np.linalg.norm(w.tool_pose(m.side, m.q[b - 1]).translation() - X_place.translation()) < 0.005
    assert m.q[b - 1][w.base_indices[0]] < 0.45  # set down from the table's near end (its edge at x = 0.45)


@pytest.mark.slow
def test_task3_robot_tucks_its_idle_arm_through_the_doorway_and_steps_back_from_the_cabinet_door(
        scenarios, worlds, learned_models):
    """Task 3 after the room door is pulled to 85 deg (its demonstrations' mean): the doorway left is 0.81 m,
    the parked idle arm makes the robot 0.86 m wide, so the drive to the cabinet tucks that arm (over the
    base) and parks it again on arrival; and the room's wall, 0.6 m behind the cabinet door's grasp base,
    pushed the learned base so close that the door, swinging open, would hit it: the base steps back from
    the hinge while the hand pulls. Every drive waypoint is checked here again with the room door where the
    first step left it, every manipulate waypoint with the cabinet door where the hand holds it (base 1 mm
    clear of it, at least)."""
    from tai_drake.planning.base_checker import BASE_LINK
    from tai_drake.world import pr2
    from tai_drake.world.kinematics import Carried

    task = "task3_door_cabinet"
    s, w = scenarios[task], worlds[task]
    learned = learned_models(task)
    start = s.initial()
    problem = make_problem(s, learned, w, start)
    state, context, motions = start, None, []
    for obj, ref, deg in (("room_door", "room_door", 85.0), ("cabinet_door", "cabinet", 80.0)):
        art = learned.skills[obj].motion.articulation
        goal = RigidTransform(art.pose_at(state.pose(obj).GetAsMatrix4(), np.deg2rad(deg)))
        after = state.with_object(obj, goal)
        real = problem.realize_step(context, PlanStep(obj, ref, goal, state, after))
        assert real.feasible, f"{obj}: {real.reason}"
        motions.append((real.payload, state, after))
        context, state = real.end_context, after
    m, before, after = motions[1]
    idle = w.arm_indices["l" if m.side == "r" else "r"]
    parked = w.q_nominal[idle]
    assert {"tuck", "drive", "park"} <= set(m.segments)
    a, b = m.segments["drive"]
    np.testing.assert_allclose(m.q[a:b][:, idle], np.tile(pr2.TUCKED_ARM["l"], (b - a, 1)), atol=1e-9)
    assert np.ptp(m.q[a:b, w.base_indices[0]]) > 1.0  # it did drive through (from x -1.75 to the cabinet)
    w.set_state(before, robot_base=False)
    for qi in m.q[a:b]:
        assert problem.kin.collision_reason(qi) == ""
    _, p = m.segments["park"]
    np.testing.assert_allclose(m.q[p - 1][idle], parked, atol=1e-9)
    c, d = m.segments["manipulate"]
    carried = Carried("cabinet_door", RigidTransform(m.X_GO))
    for qi in m.q[c:d]:
        w.set_robot_positions(qi)
        X_door = w.tool_pose(m.side, qi) @ carried.X_GO
        w.set_state(before.with_object("cabinet_door", X_door), robot_base=False)
        clearance, what = w.body_clearance(BASE_LINK, 0.05)
        assert clearance > 0.001 or what != "cabinet_door", (clearance, what)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-3, 3)), min_size=2, max_size=30),
       st.floats(0.0, 0.3))
def test_bases_stepping_back_from_a_hinge_move_radially_and_start_in_place(poses, distance):
    from tai_drake.planning.drake_problem.paths import away_from

    pivot = np.array([3.0, 3.0])  # outside the sampled square: every base has a direction away from it
    bases = [BasePose(x, y, yaw) for x, y, yaw in poses]
    moved = away_from(bases, pivot, distance)
    assert len(moved) == len(bases)
    shifts = []
    for b, m in zip(bases, moved, strict=True):
        assert m.yaw == b.yaw
        r0, r1 = np.hypot(b.x - 3.0, b.y - 3.0), np.hypot(m.x - 3.0, m.y - 3.0)
        shift = np.hypot(m.x - b.x, m.y - b.y)
        assert abs((r1 - r0) - shift) < 1e-9  # straight away from the pivot
        shifts.append(shift)
    assert shifts[0] <= distance * (1.0 / max(1.0, 0.5 * len(bases))) ** 2 * 3 + 1e-12  # eased in
    assert np.all(np.diff(shifts) >= -1e-12) and abs(shifts[-1] - distance) < 1e-9


@settings(max_examples=60, deadline=None)
@given(st.integers(8, 60), st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(0.02, 0.15),
       st.lists(st.floats(-0.02, 0.02), min_size=3, max_size=3))
def test_release_backs_straight_out_then_keeps_the_learned_retreats_own_motion(n, yaw, pitch, back, step):
    from tai_drake.planning.drake_problem.paths import straight_initial_retreat

    R = RotationMatrix.MakeZRotation(yaw) @ RotationMatrix.MakeYRotation(pitch)
    X0 = RigidTransform(R, [0.5, -0.1, 0.8])
    # a learned retreat sliding sideways from the release pose while turning about z
    X = [RigidTransform(RotationMatrix.MakeZRotation(0.01 * (i + 1)) @ R,
                        X0.translation() + (i + 1) * np.asarray(step)) for i in range(n)]
    out = straight_initial_retreat(X, X0, back)
    assert len(out) == n
    i_out = int(0.25 * n)
    x = R.matrix()[:, 0]
    for j in range(i_out):  # straight back along the approach axis, the release orientation held
        d = out[j].translation() - X0.translation()
        assert np.linalg.norm(np.cross(d, x)) < 1e-9 and d @ x <= 1e-12
        np.testing.assert_allclose(out[j].rotation().matrix(), R.matrix(), atol=1e-9)
    np.testing.assert_allclose(out[i_out - 1].translation(), X0.translation() - back * x, atol=1e-12)
    for i in range(i_out, n):  # then the learned motion's own steps
        np.testing.assert_allclose(out[i].translation() - out[i - 1].translation(),
                                   X[i].translation() - X[i - 1].translation(), atol=1e-12)
    np.testing.assert_allclose(out[-1].rotation().matrix(), X[-1].rotation().matrix(), atol=1e-9)  # learned by the end
