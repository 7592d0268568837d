"""The IK seam on a real Drake world: the closed form answers what Drake's program answers, and only with
configurations the plant confirms."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RollPitchYaw

from tai_drake.state import BasePose
from tai_drake.world.kinematics import ANGLE_TOL, POSITION_TOL, Carried, Kinematics

TASK = "task1_box_lid"


def test_an_unknown_solver_is_refused(worlds):
    with pytest.raises(ValueError, match="unknown IK solver 'ikfast'"):
        Kinematics(worlds[TASK], solver="ikfast")


def test_a_fixed_base_solve_from_a_solution_returns_that_solution(worlds):
    """With the base and torso fixed the closed form returns the solution nearest the seed: the seed itself
    when it is one (to the pan grid's resolution, which contains the seed's pan)."""
    w = worlds[TASK]
    w.set_state(w.scenario.initial())
    kin = Kinematics(w)
    q = w.q_nominal.copy()
    q[w.arm_indices["r"]] = [-0.3, 0.4, -0.5, -1.3, 2.5, -0.9, 2.8]
    X = w.tool_pose("r", q)
    res = kin.solve(X, base=BasePose(), torso=float(q[w.torso_index]), q_seed=q, collision_free=False)
    assert res.success
    assert np.abs(res.q - q).max() < 1e-9
    assert res.position_error < 1e-9 and res.angle_error < 1e-9


def _queries(s):
    """Task 1 grasp and place queries: the small box and the lid where they start and set down on a grid of
    places round the box, turned four ways (the lazy check's questions)."""
    start = s.initial()
    out = []
    for x in (0.5, 0.6, 0.7):
        for y in (0.28, 0.38, 0.48):
            for yaw in (0.0, 0.8, 1.6, 3.0):
                out.append(start.with_object("lid", RigidTransform(RollPitchYaw(0, 0, yaw), [x, y, 0.72])))
    return out


@pytest.mark.slow
def test_the_closed_form_reaches_whatever_drakes_program_reaches(worlds, learned_models):
    """36 lid places beside the box in Task 1: wherever Drake's multi-seed program finds a collision-
    free base and arm configuration, so does the closed form; every configuration it accepts puts the plant's
    tool on the pose (1 mm, 1 deg), is within the joint limits and touches nothing (checked again here, the
    carried lid placed)."""
    w = worlds[TASK]
    s = w.scenario
    learned = learned_models(TASK)
    closed, drake = Kinematics(w, solver="closed_form"), Kinematics(w, solver="drake")
    q_start = w.robot_q(s.initial().base, s.initial().torso)
    X_OG = RigidTransform(learned.skills["lid"].grasp)
    carried = Carried("lid", X_OG.inverse())
    agree = {"both": 0, "neither": 0, "closed_form only": 0}
    for state in _queries(s):
        w.set_robot_positions(q_start)
        w.set_state(state, robot_base=False)
        X = state.pose("lid") @ X_OG
        a = closed.reachable(X, carried=carried, torso=s.initial().torso, facing_from=np.zeros(2))
        w.set_state(state, robot_base=False)
        b = drake.reachable(X, carried=carried, torso=s.initial().torso, facing_from=np.zeros(2),
                            rng=np.random.default_rng(0))
        assert a.success or not b.success, f"Drake reaches {X.translation()}, the closed form does not: {a.reason}"
        agree["both" if a.success and b.success else "closed_form only" if a.success else "neither"] += 1
        if a.success:
            w.set_state(state, robot_base=False)
            dp, da = closed.pose_error(a.q, X)
            assert dp <= POSITION_TOL and da <= ANGLE_TOL and closed.in_limits(a.q)
            assert closed.collision_reason(a.q, carried) == ""
    assert agree["both"] >= 10 and agree["neither"] >= 1, agree  # both kinds occur among these places


def test_a_path_solved_whole_is_exact_smooth_and_moves_least(worlds):
    """``tracking="closed_form"``: a 40-waypoint line of a top-down tool, base fixed, is solved as a whole:
    every waypoint on the plant's pose to 1e-9 m and 1e-7 rad (the angle of a near-identity rotation from its
    trace carries ~2e-8 rad of rounding), no joint stepping more than 0.2 rad, and the summed squared
    joint steps within 0.5% of waypoint-to-waypoint Gauss-Newton's from the same start (which may leave 1e-4
    of pose error, so save a little motion; the closed-form path is exact and least motion among exact paths)."""
    from pydrake.math import RotationMatrix

    w = worlds[TASK]
    w.set_state(w.scenario.initial())
    top_down = RotationMatrix(RollPitchYaw(0.0, np.pi / 2, 0.0))
    whole = Kinematics(w, tracking="closed_form")
    newton = Kinematics(w, tracking="newton")
    start = whole.solve(RigidTransform(top_down, [0.55, -0.35, 0.95]), base=BasePose(), torso=0.2,
                        q_seed=w.q_nominal)
    assert start.success
    line = [RigidTransform(top_down, [0.55 + 0.1 * s, -0.35 + 0.2 * s, 0.95 - 0.1 * s]) for s in np.linspace(0, 1, 40)]
    a = whole.track(line, [BasePose()] * len(line), 0.2, start.q)
    b = newton.track(line, [BasePose()] * len(line), 0.2, start.q)
    assert a.all_feasible and b.all_feasible, (a.reasons, b.reasons)
    for q, X in zip(a.q, line, strict=True):
        dp, da = whole.pose_error(q, X)
        assert dp < 1e-9 and da < 1e-7
    arm = w.arm_indices["r"]
    steps_a = np.diff(np.vstack([start.q[None], a.q])[:, arm], axis=0)
    steps_b = np.diff(np.vstack([start.q[None], b.q])[:, arm], axis=0)
    assert np.abs(steps_a).max() < 0.2
    assert np.sum(steps_a ** 2) <= np.sum(steps_b ** 2) * 1.005


def test_whole_path_tracking_needs_the_closed_form():
    with pytest.raises(ValueError, match="unknown tracking"):
        Kinematics(None, "r", solver="drake", tracking="closed_form")  # refused before the world is read


@settings(max_examples=400, deadline=None)
@given(st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: np.linalg.norm(v) > 1e-3),
       st.one_of(st.floats(0.0, np.pi),
                 st.sampled_from([0.0, 1e-10, 1e-9, 5e-9, 1e-8, 1e-7, 1e-6, np.pi - 1e-4, np.pi])))
def test_newtons_rotation_vector_is_the_logarithm_of_the_rotation(axis, angle):
    """Newton's rotation error (plain floats, for speed): its exponential is the rotation, and its norm the
    geodesic angle, to 1e-9 from 1e-6 rad to a half turn. Nearer the identity the angle comes from the acos
    of the trace, which loses angles below sqrt(2 eps) ~ 1.5e-8 rad: there to 3e-8 (Newton stops at 2 mrad)."""
    from scipy.spatial.transform import Rotation

    from tai_drake.world.drake_ik import rotvec

    R = Rotation.from_rotvec(np.asarray(axis) / np.linalg.norm(axis) * angle).as_matrix()
    v = rotvec(R)
    tol = 1e-9 if angle >= 1e-6 else 3e-8
    assert np.abs(Rotation.from_rotvec(v).as_matrix() - R).max() < tol
    assert abs(np.linalg.norm(v) - Rotation.from_matrix(R).magnitude()) < tol


def test_a_newton_step_from_near_a_pose_converges_onto_it(worlds):
    """Damped least squares from 0.05 rad (per joint) off a configuration whose tool pose is the target: within
    Newton's own tolerances (0.2 mm, 2 mrad) in at most 12 steps, 40 random targets of Task 1's world."""
    from tai_drake.world.drake_ik import newton

    w = worlds[TASK]
    kin = Kinematics(w)
    rng = np.random.default_rng(5)
    for _ in range(40):
        q = w.q_nominal.copy()
        q[kin.arm_indices] = np.clip(q[kin.arm_indices] + rng.normal(size=7) * 0.3, kin.newton_lower + 0.1,
                                     kin.newton_upper - 0.1)
        X = w.tool_pose(kin.side, q)
        seed = q.copy()
        seed[kin.arm_indices] += rng.uniform(-0.05, 0.05, 7)
        q_out, converged = newton(kin, seed, X)
        dp, da = kin.pose_error(q_out, X)
        assert converged and dp < 2e-4 + 1e-9 and da < 2e-3 + 1e-9
