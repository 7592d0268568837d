"""Typed failures of the IK seam: a real collision names its two bodies and depth, an unreachable waypoint its
offset, and the text of each is the human reason reports and saved adaptations have always carried."""

from dataclasses import replace

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from tai_drake.state import BasePose
from tai_drake.world.failures import Failure, FailureKind
from tai_drake.world.kinematics import Carried, Kinematics, TrackResult

TOP_DOWN = RotationMatrix(RollPitchYaw(0, np.pi / 2, 0))


def test_the_text_of_each_failure_is_the_reason_format():
    hit = Failure.collision("pr2/r_forearm_link", "table", 0.01234)
    assert str(hit) == "collision pr2/r_forearm_link - table (12.3 mm)"
    assert hit.label == "collision pr2/r_forearm_link - table"
    assert hit.robot_links == ("r_forearm_link",) and hit.involves_robot()
    off = Failure(FailureKind.UNREACHABLE, offset=(0.0123, np.deg2rad(4.2)))
    assert str(off) == "unreachable (12 mm, 4 deg off)" and off.label == "unreachable"
    assert str(Failure(FailureKind.UNREACHABLE, detail="the plant disagrees with the closed form")) == \
        "unreachable (the plant disagrees with the closed form)"
    assert str(Failure(FailureKind.UNREACHABLE)) == "unreachable"
    assert str(Failure(FailureKind.OFF_TARGET, offset=(0.00234, np.deg2rad(1.25)))) == \
        "IK off target by 2.3 mm / 1.2 deg"
    assert [str(Failure(k)) for k in (FailureKind.JOINT_LIMITS, FailureKind.NOT_REACHED,
                                      FailureKind.NOT_CONVERGED, FailureKind.NO_SOLUTION)] == \
        ["joint limits", "not reached", "IK did not converge", "no solution"]
    assert not Failure.collision("small_box", "table", 0.002).involves_robot()


def test_a_carried_box_pushed_into_the_table_is_a_typed_collision(worlds):
    w = worlds["task1_box_lid"]
    s0 = w.scenario.initial()
    w.set_state(s0)
    k = Kinematics(w)
    carried = Carried("small_box", RigidTransform(RotationMatrix(RollPitchYaw(0, -np.pi / 2, 0)), [0.05, 0.0, 0.0]))
    X_low = RigidTransform(TOP_DOWN, [0.6, -0.3, 0.75])
    seed = k.solve(RigidTransform(TOP_DOWN, [0.6, -0.3, 0.95]), base=BasePose(), torso=0.2, q_seed=w.q_nominal,
                   carried=carried, rng=np.random.default_rng(4))
    low = k.solve(X_low, base=BasePose(), torso=0.2, q_seed=seed.q, carried=carried, collision_free=False)
    assert low.success and low.failure is None and low.reason == ""
    f = k.collision_failure(low.q, carried)
    contact = k.deepest_collision(low.q, carried)
    assert f.kind is FailureKind.COLLISION
    assert set(f.bodies) == {"small_box", "table"} and f.robot_links == ()
    assert f.depth > 0.0 and f.depth == contact.depth  # the query's value (m), not the text's 0.1 mm
    assert str(f) == f"collision {contact.a} - {contact.b} ({contact.depth * 1000:.1f} mm)"
    assert k.collision_reason(low.q, carried) == str(f)
    assert not k.body_collision(f)
    # tracked: the same failure per waypoint, and its text in ``reasons``
    tr = k.track([X_low], [BasePose()], 0.2, low.q, carried=carried)
    assert not tr.all_feasible and tr.failures[0] == f and tr.reasons == [str(f)]
    w.set_state(s0)


def test_an_unreachable_waypoint_carries_its_offset_and_the_rest_are_not_reached(worlds):
    w = worlds["task1_box_lid"]
    w.set_state(w.scenario.initial())
    k = Kinematics(w)
    far = [RigidTransform(TOP_DOWN, [3.0, -0.3, 0.9]), RigidTransform(TOP_DOWN, [3.1, -0.3, 0.9])]
    tr = k.track(far, [BasePose(), BasePose()], 0.2, w.q_nominal)
    first, rest = tr.failures
    assert first.kind is FailureKind.UNREACHABLE and first.offset[0] > 1.0
    dp, da = first.offset
    assert tr.reasons[0] == f"unreachable ({dp * 1000:.0f} mm, {np.degrees(da):.0f} deg off)"
    assert rest.kind is FailureKind.NOT_REACHED and tr.reasons[1] == "not reached"


def test_a_tracked_paths_reasons_follow_its_typed_failures():
    """``TrackResult.reasons`` is the text of its ``failures``: a verdict rewritten (a forgiven touch) cannot
    leave a stale reason behind; a failure's context prefixes both its text and its label."""
    hit = Failure.collision("pr2/r_gripper_palm_link", "box", 0.0042)
    tr = TrackResult(np.zeros((3, 2)), np.array([True, False, False]), [None, hit, Failure(FailureKind.NOT_REACHED)])
    assert tr.reasons == ["", "collision pr2/r_gripper_palm_link - box (4.2 mm)", "not reached"]
    tr.feasible[1], tr.failures[1] = True, None
    assert tr.reasons[1] == "" and tr.first_failure == 2
    pre = replace(hit, context="pre-grasp")
    assert str(pre) == "pre-grasp: collision pr2/r_gripper_palm_link - box (4.2 mm)"
    assert pre.label == "pre-grasp: collision pr2/r_gripper_palm_link - box"
    graze = Failure.grazing("lid", "box", 0.0031)
    assert (str(graze), graze.label) == ("carried lid grazes box (3.1 mm)", "carried lid grazes box")


def test_a_steps_failure_reads_in_full_and_counts_without_numbers():
    """A realisation failure keeps the waypoint and the depth in its text and drops both from its label, so
    two failures at different waypoints and depths count as one cause."""
    from tai_drake.planning.drake_problem.step_failure import RealisationFailure, StepFailure

    a = StepFailure("reach", Failure.collision("pr2/r_forearm_link", "table", 0.0123), where="waypoint 12/40")
    b = StepFailure("reach", Failure.collision("pr2/r_forearm_link", "table", 0.0051), where="waypoint 31/40")
    drive = StepFailure("drive", detail="gave up after 3000 expansions", label_detail="no base path",
                        also=" (idle arm tucked too)")
    assert str(a) == "reach waypoint 12/40: collision pr2/r_forearm_link - table (12.3 mm)"
    assert a.label == b.label == "reach: collision pr2/r_forearm_link - table"
    assert (str(drive), drive.label) == ("drive: gave up after 3000 expansions (idle arm tucked too)", "drive: no base path")
    both = RealisationFailure((("learned", a), ("stand", drive)))
    assert str(both) == f"learned: {a}; stand: {drive}"
    assert both.label == "learned: reach: collision pr2/r_forearm_link - table; stand: drive: no base path"
