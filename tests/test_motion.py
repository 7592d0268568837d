"""Motion models: GMR against closed forms / the ``gmr`` package, re-anchored reach, TP-GMM manipulate,
a door arc without a hinge model, and storage round trips."""

from __future__ import annotations

import json
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from tai_drake.learning.mixtures import Mixture, gmr
from tai_drake.learning.motion import (
    ActionMotionModel,
    PhaseMotionModel,
    express_in_frame,
    express_in_world,
    frame_affine,
)
from tai_drake.learning.trajectory import PHASES, PhaseTrajectory
from tai_drake.poses import invert, rotation_distance, so3_log, wrap_angle

BASE_OFFSET = 0.65  # base stands this far behind the tool point, facing along the tool x axis
GRASP = np.eye(4)
GRASP[:3, 3] = [-0.05, 0.0, 0.0]  # tool 5 cm in front of the object origin, tool x = object x
JERK_BOUND = 30.0  # m/s^3, finite differences of the 20 Hz output (measured ~5-15 here)


# ------------------------------------------------------------------------------- synthetic data


def pose(xyz, yaw=0.0, pitch=0.0, roll=0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    T[:3, 3] = xyz
    return T


def min_jerk(tau: np.ndarray) -> np.ndarray:
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10 - 15 * tau + 6 * tau**2)


def base_behind(gripper: np.ndarray) -> np.ndarray:
    """(F, 3) base poses standing BASE_OFFSET behind the tool point, facing along the tool x axis."""
    u = gripper[:, :2, 0] / np.linalg.norm(gripper[:, :2, 0], axis=1, keepdims=True)
    xy = gripper[:, :2, 3] - BASE_OFFSET * u
    return np.column_stack([xy, np.unwrap(np.arctan2(u[:, 1], u[:, 0]))])


def interpolate(T_a: np.ndarray, T_b: np.ndarray, q: np.ndarray) -> np.ndarray:
    d = so3_log(T_a[:3, :3].T @ T_b[:3, :3])
    out = np.tile(np.eye(4), (len(q), 1, 1))
    out[:, :3, :3] = T_a[:3, :3] @ Rotation.from_rotvec(q[:, None] * d).as_matrix()
    out[:, :3, 3] = T_a[:3, 3] + q[:, None] * (T_b[:3, 3] - T_a[:3, 3])
    return out


def traj(times: np.ndarray, gripper: np.ndarray) -> PhaseTrajectory:
    return PhaseTrajectory(times, gripper, base_behind(gripper))


REL_START = pose([-0.45, 0.0, 0.12], yaw=0.0, pitch=0.15)  # mean reach start in the object frame


def reach_demo(X_WO: np.ndarray, rng: np.random.Generator) -> PhaseTrajectory:
    start_rel = REL_START @ pose(rng.uniform(-0.05, 0.05, 3), yaw=rng.uniform(-0.2, 0.2), pitch=rng.uniform(-0.1, 0.1))
    T = rng.uniform(2.6, 3.4)
    t = np.linspace(0.0, T, 40)
    return traj(t, X_WO @ interpolate(start_rel, GRASP, min_jerk(t / T)))


def demo_objects(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.stack([pose([1.0 + rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 0.8], yaw=rng.uniform(-0.3, 0.3))
                     for _ in range(n)])


def carry(O_s: np.ndarray, O_g: np.ndarray, T: float, lift: float = 0.1, n: int = 50):
    """Object carried start -> goal with a min-jerk profile and a lift bump; returns (times, object poses)."""
    t = np.linspace(0.0, T, n)
    q = min_jerk(t / T)
    X_WO = interpolate(O_s, O_g, q)
    X_WO[:, 2, 3] += lift * np.sin(np.pi * q)
    return t, X_WO


def hinge_rotation(X_WO: np.ndarray, angle: float) -> np.ndarray:
    """Door pose after rotating by ``angle`` about the vertical axis through the hinge at (0, 0.5, 0) in X_WO."""
    H = X_WO @ pose([0.0, 0.5, 0.0])
    return H @ pose([0, 0, 0], yaw=angle) @ invert(H) @ X_WO


@pytest.fixture(scope="module")
def reach_model():
    rng = np.random.default_rng(0)
    objs = demo_objects(rng, 5)
    demos = [reach_demo(X_WO, rng) for X_WO in objs]
    model = PhaseMotionModel().fit(demos, objs, rng=np.random.default_rng(1))
    return model, objs, demos


# ------------------------------------------------------------------------------------------- GMR


def test_gmr_single_gaussian_closed_form():
    mu = np.array([0.4, -1.0])
    S = np.array([[0.09, 0.05], [0.05, 0.2]])
    mix = Mixture(np.array([1.0]), mu[None], S[None])
    s = np.linspace(-0.5, 1.5, 7)
    reg = gmr(mix, s[:, None], [0], [1])
    expected_mean = mu[1] + S[1, 0] / S[0, 0] * (s - mu[0])
    expected_var = S[1, 1] - S[1, 0] ** 2 / S[0, 0]
    np.testing.assert_allclose(reg.mean[:, 0], expected_mean, atol=1e-12)
    np.testing.assert_allclose(reg.covariance[:, 0, 0], expected_var, atol=1e-12)
    np.testing.assert_allclose(reg.responsibilities, 1.0)


def _two_component_3d():
    w = np.array([0.3, 0.7])
    means = np.array([[0.2, 1.0, -0.5], [0.8, -0.4, 0.3]])
    A = np.array([[[0.04, 0.02, -0.01], [0.0, 0.1, 0.03], [0.0, 0.0, 0.05]],
                  [[0.05, -0.03, 0.0], [0.0, 0.08, 0.02], [0.0, 0.0, 0.07]]])
    covs = np.einsum("kij,klj->kil", A, A) + 0.01 * np.eye(3)
    return Mixture(w, means, covs)


def _reference_gmr(mix: Mixture, x: float):
    """Direct per-sample formula, written independently of the vectorised implementation."""
    h, mus, covs = [], [], []
    for w, m, S in zip(mix.weights, mix.means, mix.covariances, strict=True):
        h.append(w * np.exp(-0.5 * (x - m[0]) ** 2 / S[0, 0]) / np.sqrt(2 * np.pi * S[0, 0]))
        mus.append(m[1:] + S[1:, 0] * (x - m[0]) / S[0, 0])
        covs.append(S[1:, 1:] - np.outer(S[1:, 0], S[0, 1:]) / S[0, 0])
    h = np.array(h) / np.sum(h)
    mean = sum(hk * mk for hk, mk in zip(h, mus, strict=True))
    cov = sum(hk * (Ck + np.outer(mk, mk)) for hk, mk, Ck in zip(h, mus, covs, strict=True)) - np.outer(mean, mean)
    return mean, cov, h


def test_gmr_two_components_3d_against_reference():
    mix = _two_component_3d()
    xs = np.linspace(-0.2, 1.2, 9)
    reg = gmr(mix, xs[:, None], [0], [1, 2])
    for i, x in enumerate(xs):
        mean, cov, h = _reference_gmr(mix, x)
        np.testing.assert_allclose(reg.mean[i], mean, atol=1e-8)
        np.testing.assert_allclose(reg.covariance[i], cov, atol=1e-8)
        np.testing.assert_allclose(reg.responsibilities[i], h, atol=1e-8)


def test_gmr_two_components_3d_against_gmr_package():
    gmr_pkg = pytest.importorskip("gmr")
    mix = _two_component_3d()
    ref = gmr_pkg.GMM(n_components=2, priors=mix.weights, means=mix.means, covariances=mix.covariances)
    xs = np.linspace(-0.2, 1.2, 9)
    reg = gmr(mix, xs[:, None], [0], [1, 2])
    np.testing.assert_allclose(reg.mean, ref.predict(np.array([0]), xs[:, None]), atol=1e-8)
    for i, x in enumerate(xs):
        np.testing.assert_allclose(reg.covariance[i], ref.condition([0], [x]).to_mvn().covariance, atol=1e-8)
    # two inputs -> one output as well
    reg2 = gmr(mix, np.column_stack([xs, xs[::-1]]), [0, 1], [2])
    np.testing.assert_allclose(reg2.mean, ref.predict(np.array([0, 1]), np.column_stack([xs, xs[::-1]])), atol=1e-8)


# ----------------------------------------------------------------------------------- re-anchoring


def test_express_in_frame_round_trip_and_affine_map():
    rng = np.random.default_rng(3)
    T_WF = pose([0.3, -1.2, 0.7], yaw=2.5, pitch=0.2, roll=-0.1)
    g = np.stack([pose(rng.normal(size=3), *rng.uniform(-3, 3, 3)) for _ in range(4)])
    b = np.column_stack([rng.normal(size=(4, 2)), rng.uniform(-3, 3, 4)])
    gF, bF = express_in_frame(g, b, T_WF)
    g2, b2 = express_in_world(gF, bF, T_WF)
    np.testing.assert_allclose(g2, g, atol=1e-12)
    np.testing.assert_allclose(b2, b, atol=1e-12)
    # the affine map sends frame features to world features (rotation vectors rotate like vectors)
    R_ref = Rotation.from_rotvec([0.1, -0.2, 0.3]).as_matrix()
    A, c = frame_affine(T_WF, 0.0)
    r_F = so3_log(gF[:, :3, :3] @ R_ref.T)
    x_F = np.column_stack([np.zeros(4), gF[:, :3, 3], r_F, bF])
    x_W = x_F @ A.T + c
    np.testing.assert_allclose(x_W[:, 1:4], g[:, :3, 3], atol=1e-12)
    R_W = Rotation.from_rotvec(x_W[:, 4:7]).as_matrix() @ (T_WF[:3, :3] @ R_ref)
    np.testing.assert_allclose(R_W, g[:, :3, :3], atol=1e-12)
    np.testing.assert_allclose(wrap_angle(x_W[:, 9] - b[:, 2]), 0.0, atol=1e-12)


# ------------------------------------------------------------------------------------------ reach


def _speeds(tr: PhaseTrajectory):
    dt = np.diff(tr.times)
    v_g = np.linalg.norm(np.diff(tr.positions, axis=0), axis=1) / dt
    w_g = rotation_distance(tr.gripper[:-1, :3, :3], tr.gripper[1:, :3, :3]) / dt
    v_b = np.linalg.norm(np.diff(tr.base[:, :2], axis=0), axis=1) / dt
    w_b = np.abs(np.diff(tr.base[:, 2])) / dt
    return v_g, w_g, v_b, w_b


def _check_caps(model: PhaseMotionModel, tr: PhaseTrajectory):
    cfg = model.settings
    v_g, w_g, v_b, w_b = _speeds(tr)
    assert v_g.max() <= cfg.max_gripper_speed + 1e-6
    assert w_g.max() <= cfg.max_gripper_rate + 1e-6
    assert v_b.max() <= cfg.max_base_speed + 1e-6
    assert w_b.max() <= cfg.max_base_rate + 1e-6


def _final_error(tr: PhaseTrajectory, target: np.ndarray):
    e_p = np.linalg.norm(tr.gripper[-1, :3, 3] - target[:3, 3])
    e_r = np.rad2deg(rotation_distance(tr.gripper[-1, :3, :3], target[:3, :3]))
    return e_p, e_r


def test_reach_components_spread_over_time(reach_model):
    model, _, _ = reach_model
    t_means = model.frame_models_[0].mixture.means[:, 0]
    assert 3 <= len(t_means) <= 10
    assert t_means.min() < 0.25 and t_means.max() > 0.75


def test_reach_generalises_to_new_object_pose(reach_model):
    model, objs, demos = reach_model
    O_new = pose([1.0 + 0.3 * np.cos(0.5), 0.3 * np.sin(0.5), 0.8], yaw=np.deg2rad(40.0))
    start_g = O_new @ REL_START
    start_b = base_behind(start_g[None])[0]
    target = O_new @ GRASP
    tr = model.generate(start_g, start_b, O_new[None], target, dt=0.05, duration=model.duration_)

    np.testing.assert_array_equal(tr.gripper[0], start_g)
    np.testing.assert_array_equal(tr.base[0], start_b)
    e_p, e_r = _final_error(tr, target)
    assert e_p < 0.01 and e_r < 3.0
    _check_caps(model, tr)
    jerk = np.linalg.norm(np.diff(tr.positions, 3, axis=0), axis=1) / 0.05**3
    assert jerk.max() < JERK_BOUND

    # shape: the demonstrations' mean in the object frame, re-anchored to the new object, vs the generation
    n = 61
    rel = np.mean([(invert(X_WO) @ d.resampled(n).gripper)[:, :3, 3] for X_WO, d in zip(objs, demos, strict=True)], axis=0)
    mean_W = rel @ O_new[:3, :3].T + O_new[:3, 3]
    t_nom = np.linspace(0.0, model.duration_, n)
    gen = np.column_stack([np.interp(t_nom, tr.times, tr.positions[:, k]) for k in range(3)])
    assert np.linalg.norm(gen - mean_W, axis=1).mean() < 0.05
    # the base ends where the demonstrations' base stood relative to the object
    base_goal = base_behind(target[None])[0]
    assert np.linalg.norm(tr.base[-1, :2] - base_goal[:2]) < 0.03
    assert abs(wrap_angle(tr.base[-1, 2] - base_goal[2])) < np.deg2rad(3.0)


def test_reach_from_an_offset_start_still_converges(reach_model):
    model, _, _ = reach_model
    O_new = pose([0.4, 1.2, 0.7], yaw=np.deg2rad(-120.0))
    start_g = O_new @ REL_START @ pose([0.1, -0.15, 0.05], yaw=0.3)
    start_b = np.array([-0.5, 0.2, 2.9])
    tr = model.generate(start_g, start_b, O_new[None], O_new @ GRASP)
    np.testing.assert_array_equal(tr.gripper[0], start_g)
    e_p, e_r = _final_error(tr, O_new @ GRASP)
    assert e_p < 0.01 and e_r < 3.0
    _check_caps(model, tr)
    assert np.isfinite(model.score([tr], O_new[None]))


@settings(max_examples=5, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
def test_generation_is_equivariant_under_planar_moves(reach_model, yaw, dx, dy):
    """Moving object, robot and target rigidly on the floor moves the generated motion the same way."""
    model, _, _ = reach_model
    X_WO = pose([1.0, 0.1, 0.8], yaw=0.2)
    start_g = X_WO @ REL_START @ pose([0.05, 0.05, 0.0])
    start_b = base_behind(start_g[None])[0]
    a = model.generate(start_g, start_b, X_WO[None], X_WO @ GRASP)
    M = pose([dx, dy, 0.0], yaw=yaw)
    sb = base_behind((M @ start_g)[None])[0]
    b = model.generate(M @ start_g, sb, (M @ X_WO)[None], M @ X_WO @ GRASP)
    assert len(a) == len(b)
    np.testing.assert_allclose(b.gripper, M @ a.gripper, atol=1e-6)
    moved_xy = a.base[:, :2] @ M[:2, :2].T + M[:2, 3]
    np.testing.assert_allclose(b.base[:, :2], moved_xy, atol=1e-6)
    np.testing.assert_allclose(wrap_angle(b.base[:, 2] - a.base[:, 2] - yaw), 0.0, atol=1e-6)


# ------------------------------------------------------------------------------ manipulate, TP-GMM


def manipulate_demos(rng: np.random.Generator, n: int):
    demos, frames = [], []
    for _ in range(n):
        O_s = pose([1.0 + rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), 0.8], yaw=rng.uniform(-0.5, 0.5))
        d = rng.uniform(0.3, 0.5) * np.array([np.cos(a := rng.uniform(-1.0, 1.0)), np.sin(a), 0.0])
        O_g = pose(O_s[:3, 3] + d + [0, 0, rng.uniform(-0.1, 0.1)], yaw=np.arctan2(O_s[1, 0], O_s[0, 0])
                   + rng.uniform(-0.6, 0.6))
        t, X_WO = carry(O_s, O_g, rng.uniform(3.0, 4.0))
        demos.append(traj(t, X_WO @ GRASP))
        frames.append([O_s, O_g])
    return demos, np.asarray(frames)


def test_manipulate_tp_gmm_starts_at_start_and_ends_at_goal():
    rng = np.random.default_rng(5)
    demos, frames = manipulate_demos(rng, 6)
    model = PhaseMotionModel().fit(demos, frames, rng=np.random.default_rng(6))
    assert model.n_frames == 2
    O_s = pose([0.2, -0.8, 0.75], yaw=np.deg2rad(-70))
    O_g = O_s @ pose([0.35, 0.25, 0.05], yaw=0.4)
    start_g = O_s @ GRASP
    start_b = base_behind(start_g[None])[0]
    # the regression itself (before any blending) starts at the start and ends at the goal
    att = model.attractor(np.stack([O_s, O_g]), np.array([0.0, 1.0]))
    assert np.linalg.norm(att.position[0] - start_g[:3, 3]) < 0.02
    assert np.linalg.norm(att.position[1] - (O_g @ GRASP)[:3, 3]) < 0.02
    tr = model.generate(start_g, start_b, np.stack([O_s, O_g]), O_g @ GRASP)
    np.testing.assert_array_equal(tr.gripper[0], start_g)
    e_p, e_r = _final_error(tr, O_g @ GRASP)
    assert e_p < 0.01 and e_r < 3.0
    _check_caps(model, tr)
    # the learned lift: mid-way the object is carried above the straight line
    mid = len(tr) // 2
    line_z = 0.5 * (start_g[2, 3] + (O_g @ GRASP)[2, 3])
    assert tr.positions[mid, 2] - line_z > 0.04


# ------------------------------------------------------------------------------------------- door


def test_door_arc_stays_on_hinge_circle():
    rng = np.random.default_rng(7)
    grasp = pose([0.05, 0.0, 0.0], yaw=np.pi)  # tool x points into the door (object -x)
    demos, frames = [], []
    for _ in range(6):
        O_s = pose([2.0 + rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), 0.9], yaw=rng.uniform(-np.pi, np.pi))
        angle = np.deg2rad(rng.uniform(75.0, 85.0))
        T = rng.uniform(6.0, 8.0)
        t = np.linspace(0.0, T, 60)
        X_WO = np.stack([hinge_rotation(O_s, angle * q) for q in min_jerk(t / T)])
        demos.append(traj(t, X_WO @ grasp))
        frames.append([O_s, X_WO[-1]])
    model = PhaseMotionModel().fit(demos, np.asarray(frames), rng=np.random.default_rng(8))

    O_s = pose([-0.7, 1.5, 0.85], yaw=np.deg2rad(137.0))
    O_g = hinge_rotation(O_s, np.deg2rad(80.0))
    start_g = O_s @ grasp
    tr = model.generate(start_g, base_behind(start_g[None])[0], np.stack([O_s, O_g]), O_g @ grasp)
    hinge = (O_s @ pose([0.0, 0.5, 0.0]))[:2, 3]
    r0 = np.linalg.norm(start_g[:2, 3] - hinge)
    radius_err = np.abs(np.linalg.norm(tr.positions[:, :2] - hinge, axis=1) - r0)
    assert radius_err.max() < 0.02
    e_p, e_r = _final_error(tr, O_g @ grasp)
    assert e_p < 0.01 and e_r < 3.0
    _check_caps(model, tr)


# ----------------------------------------------------------------------------------- full action


def action_demos(rng: np.random.Generator, n: int):
    demos, starts, goals = [], [], []
    retreat = GRASP @ pose([-0.15, 0.0, 0.08])
    for _ in range(n):
        O_s = pose([1.0 + rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), 0.8], yaw=rng.uniform(-0.4, 0.4))
        O_g = O_s @ pose([rng.uniform(0.1, 0.3), rng.uniform(0.2, 0.4), 0.0], yaw=rng.uniform(-0.4, 0.4))
        reach = reach_demo(O_s, rng)
        t, X_WO = carry(O_s, O_g, rng.uniform(3.0, 4.0))
        Tr = rng.uniform(1.5, 2.0)
        tr = np.linspace(0.0, Tr, 30)
        release = O_g @ interpolate(GRASP, retreat, min_jerk(tr / Tr))
        demos.append({"reach": reach, "manipulate": traj(t, X_WO @ GRASP), "release": traj(tr, release)})
        starts.append(O_s)
        goals.append(O_g)
    return demos, np.asarray(starts), np.asarray(goals)


@pytest.fixture(scope="module")
def action_model():
    rng = np.random.default_rng(11)
    demos, starts, goals = action_demos(rng, 5)
    return ActionMotionModel().fit(demos, starts, goals, GRASP, rng=np.random.default_rng(12))


def test_action_chains_phases(action_model):
    O_s = pose([0.9, 0.4, 0.8], yaw=np.deg2rad(30))
    O_g = O_s @ pose([0.2, 0.3, 0.0], yaw=0.2)
    start_g = O_s @ REL_START
    start_b = base_behind(start_g[None])[0]
    out = action_model.generate_action(O_s, O_g, start_g, start_b)
    assert tuple(out) == PHASES
    np.testing.assert_array_equal(out["reach"].gripper[0], start_g)
    for a, b in pairwise(PHASES):
        np.testing.assert_array_equal(out[b].gripper[0], out[a].gripper[-1])
        np.testing.assert_array_equal(out[b].base[0], out[a].base[-1])
    for phase, target in (("reach", O_s @ GRASP), ("manipulate", O_g @ GRASP)):
        e_p, e_r = _final_error(out[phase], target)
        assert e_p < 0.01 and e_r < 3.0, phase
    obj = action_model.carried_object(out["manipulate"])
    assert np.linalg.norm(obj[-1, :3, 3] - O_g[:3, 3]) < 0.01
    # the release retreats as demonstrated (15 cm back, 8 cm up in the tool frame)
    retreat = O_g @ GRASP @ pose([-0.15, 0.0, 0.08])
    assert _final_error(out["release"], retreat)[0] < 0.03


def test_round_trip_gives_identical_generations(action_model):
    restored = ActionMotionModel.from_dict(json.loads(json.dumps(action_model.to_dict())))
    O_s = pose([1.1, -0.3, 0.8], yaw=-0.3)
    O_g = O_s @ pose([0.25, 0.3, 0.0], yaw=0.3)
    start_g = O_s @ REL_START
    start_b = base_behind(start_g[None])[0]
    a = action_model.generate_action(O_s, O_g, start_g, start_b)
    b = restored.generate_action(O_s, O_g, start_g, start_b)
    for p in PHASES:
        np.testing.assert_array_equal(a[p].times, b[p].times)
        np.testing.assert_array_equal(a[p].gripper, b[p].gripper)
        np.testing.assert_array_equal(a[p].base, b[p].base)
    tr = a["manipulate"]
    assert PhaseTrajectory.from_dict(json.loads(json.dumps(tr.to_dict()))).gripper.tolist() == tr.gripper.tolist()


def test_fit_is_deterministic_given_the_generator():
    rng = np.random.default_rng(0)
    objs = demo_objects(rng, 4)
    demos = [reach_demo(X_WO, rng) for X_WO in objs]
    m1 = PhaseMotionModel(n_components=5).fit(demos, objs, rng=np.random.default_rng(3))
    m2 = PhaseMotionModel(n_components=5).fit(demos, objs, rng=np.random.default_rng(3))
    np.testing.assert_array_equal(m1.frame_models_[0].mixture.means, m2.frame_models_[0].mixture.means)
    assert m1.sample(10, rng=np.random.default_rng(1)).shape == (10, 10)


# ---------------------------------------------------------------------------------- trajectories


def test_phase_trajectory_resample_and_round_trip():
    t = np.array([0.0, 1.0, 3.0])
    g = np.stack([pose([0, 0, 0]), pose([1, 0, 0], yaw=1.0), pose([1, 2, 0], yaw=3.0)])
    b = np.array([[0, 0, 3.0], [1, 0, -3.0], [2, 0, -2.5]])  # yaw crosses +-pi
    tr = PhaseTrajectory(t, g, b)
    r = tr.resampled(7)
    assert r.duration == pytest.approx(3.0)
    np.testing.assert_allclose(r.positions[2], [1.0, 0.0, 0.0], atol=1e-12)  # t = 1.0
    np.testing.assert_allclose(Rotation.from_matrix(r.gripper[4, :3, :3]).as_euler("ZYX")[0], 2.0, atol=1e-12)
    assert np.all(np.abs(np.diff(r.base[:, 2])) < 0.5)  # unwrapped, no 2 pi jump
    np.testing.assert_allclose(r.base[1, 2], 3.0 + 0.5 * (2 * np.pi - 6.0), atol=1e-12)
    back = PhaseTrajectory.from_dict(json.loads(json.dumps(tr.to_dict())))
    np.testing.assert_array_equal(back.gripper, tr.gripper)
    with pytest.raises(ValueError):
        PhaseTrajectory(np.array([0.0, 0.0]), g[:2], b[:2])
