"""The intention likelihood Psi on synthetic task-1-like demonstrations (table, box, lid, small box, free cup)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from sklearn.neighbors import KernelDensity

from tai_drake.learning.intention import (
    Bandwidth,
    BandwidthRule,
    IntentionModel,
    entropy_weights,
    gaussian_entropy,
    mixture_entropy,
    moved_objects,
    relation_kde,
)
from tai_drake.poses import from_pq, matrices_from_pq, planar, symmetric_relative, without_spin
from tai_drake.state import State

TABLE_Z = 0.75


def _noisy(X: RigidTransform, rng: np.random.Generator, t=0.003, r_deg=1.0) -> RigidTransform:
    """Pose-tracking noise on a demonstrated pose."""
    axis = rng.standard_normal(3)
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(np.deg2rad(r_deg) * axis / np.linalg.norm(axis) * rng.standard_normal()).as_matrix()
    return RigidTransform(RotationMatrix(X.rotation().matrix() @ R), X.translation() + t * rng.standard_normal(3))


def _on_table(rng, half=(0.5, 0.35)) -> RigidTransform:
    return planar(rng.uniform(-half[0], half[0]), rng.uniform(-half[1], half[1]), rng.uniform(-np.pi, np.pi), TABLE_Z)


def task1_demo(rng: np.random.Generator, lid_side: int) -> tuple[State, State]:
    """(start, final) of one demonstration: lid off the box to its left (+1) or right (-1), small box into the
    box, cup anywhere; table and box do not move. The whole scene is shifted rigidly per demonstration."""
    box = planar(rng.uniform(-0.2, 0.2), rng.uniform(-0.1, 0.1), rng.uniform(-np.pi, np.pi), TABLE_Z)
    start = {
        "table": planar(0, 0, 0),
        "box": box,
        "lid": box @ RigidTransform([0, 0, 0.12]),
        "small": _on_table(rng),
        "cup": _on_table(rng),
    }
    final = dict(start)
    final["lid"] = _noisy(box @ RigidTransform([0, lid_side * 0.3, 0.0]), rng)
    final["small"] = _noisy(box @ RigidTransform([0.0, 0.0, 0.02]), rng)
    final["cup"] = _on_table(rng)
    X = planar(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi))
    return State(start).transformed(X), State(final).transformed(X)


def task1_demos(n: int = 5, seed: int = 0):
    rng = np.random.default_rng(seed)
    sides = [1, -1, 1, -1, 1, -1, 1][:n]
    pairs = [task1_demo(rng, s) for s in sides]
    return [a for a, _ in pairs], [b for _, b in pairs]


def random_placement(rng: np.random.Generator, like: State) -> State:
    """Movable objects dropped anywhere on the table (table and box as in ``like``)."""
    X_t = like.pose("table")
    objects = dict(like.objects)
    for n in ("lid", "small", "cup"):
        objects[n] = X_t @ _on_table(rng)
    return State(objects)


@cache
def fitted(n: int = 5) -> tuple[IntentionModel, tuple, tuple]:
    starts, finals = task1_demos(n)
    model = IntentionModel().fit(finals, starts, rng=np.random.default_rng(1))
    return model, tuple(starts), tuple(finals)


def test_demo_finals_high_random_and_starts_low():
    model, starts, finals = fitted()
    rng = np.random.default_rng(5)
    randoms = [random_placement(rng, finals[i % 5]) for i in range(200)]
    s_final = model.score_many(finals)
    s_start = model.score_many(starts)
    s_rand = model.score_many(randoms)
    best = max(s_final.max(), s_start.max(), s_rand.max())
    # near the best of all: a demonstration's free objects (the cup) match only their own kernel, and free
    # relations weigh about half a tight one, so the demonstrations' own scores spread by ~15 %
    assert np.all(s_final >= 0.85 * best)
    assert s_start.max() < 0.2 * s_final.min()
    assert np.percentile(s_rand, 99) < 0.2 * s_final.min()
    assert np.all((s_rand >= 0) & (s_rand <= 1)) and np.all(s_final <= 1.0 + 1e-12)


def test_held_out_final_state_beats_random_placements():
    starts, finals = task1_demos(6, seed=3)
    model = IntentionModel().fit(finals[:5], starts[:5], rng=np.random.default_rng(2))
    rng = np.random.default_rng(9)
    s_rand = model.score_many([random_placement(rng, finals[5]) for _ in range(200)])
    assert model.score(finals[5]) > np.percentile(s_rand, 95)
    assert model.score(finals[5]) > 0.5 * np.median(model.score_many(finals[:5]))


def test_static_pairs_excluded_and_consistent_relation_weighs_more():
    model, starts, finals = fitted()
    assert set(model.excluded_) == {("table", "box"), ("box", "table")}
    assert ("small", "box") in model.relations_ and ("box", "table") not in model.relations_
    w = model.weights_
    assert w[("small", "box")] > 1.5 * w[("cup", "box")]
    assert w[("small", "box")] > 1.5 * w[("cup", "table")]
    # no single relation dominates through the eps_H shift (entropies are in units of the tracking noise)
    assert max(w.values()) < 5 * min(w.values())
    assert all(model.entropies_[r] - model.bandwidth_rule.log_noise_volume() > 0 for r in w)
    assert w[("lid", "box")] > w[("cup", "box")]  # bimodal but tight beats free
    assert model.entropies_[("small", "box")] < model.entropies_[("lid", "box")] < model.entropies_[("cup", "box")]
    assert np.isclose(model.eta_ * sum(w.values()), 1.0)
    assert all(v > 0 and np.isfinite(v) for v in w.values())


def test_moved_detection_without_start_states_uses_final_states():
    _, starts, finals = fitted()
    assert moved_objects(finals, starts) == {"lid", "small", "cup"}
    # scene shifted between demonstrations: every object moved in the world, nothing is excluded
    assert moved_objects(finals) == {"table", "box", "lid", "small", "cup"}
    model = IntentionModel().fit(finals, moved={"lid", "small", "cup"}, rng=np.random.default_rng(1))
    assert set(model.excluded_) == {("table", "box"), ("box", "table")}


def test_entropy_weights_follow_paper_formula():
    H = np.array([-3.0, -1.0, 2.0])
    w = entropy_weights(H)
    np.testing.assert_allclose(w, 1.0 / (0.01 + 3.0 + H))
    np.testing.assert_allclose(entropy_weights(np.array([1.0, 2.0])), [1 / 1.01, 1 / 2.01])


def test_bandwidth_rule_floors_ceiling_and_bimodality():
    rule = BandwidthRule()
    rng = np.random.default_rng(0)
    tight = matrices_from_pq(0.001 * rng.standard_normal((5, 3)), np.tile([1.0, 0, 0, 0], (5, 1)))
    b = rule(tight)
    assert b == Bandwidth(rule.min_translation, rule.min_rotation)
    wide = matrices_from_pq(3.0 * rng.standard_normal((5, 3)), rng.standard_normal((5, 4)))
    assert rule(wide) == Bandwidth(rule.max_translation, rule.max_rotation)
    p = np.array([[0, 0.3, 0], [0, 0.301, 0], [0, 0.299, 0.001], [0, -0.3, 0], [0, -0.301, 0]])
    bimodal = matrices_from_pq(p, np.tile([1.0, 0, 0, 0], (5, 1)))
    assert rule(bimodal).translation == pytest.approx(rule.min_translation)
    assert rule(tight[:1]) == Bandwidth(rule.min_translation, rule.min_rotation)


def test_translation_only_kde_matches_sklearn():
    rng = np.random.default_rng(4)
    sigma = 0.07
    demo_p = rng.normal(size=(7, 3)) * 0.2
    query_p = rng.normal(size=(50, 3)) * 0.25
    ident = np.tile([1.0, 0, 0, 0], (7, 1))
    ours = relation_kde(matrices_from_pq(query_p, np.tile([1.0, 0, 0, 0], (50, 1))),
                        matrices_from_pq(demo_p, ident), Bandwidth(sigma, 0.1))
    kde = KernelDensity(kernel="gaussian", bandwidth=sigma).fit(demo_p)
    theirs = np.exp(kde.score_samples(query_p)) * (2 * np.pi * sigma**2) ** 1.5
    np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("sig_t, sig_r_deg", [(0.02, 5.0), (0.1, 20.0), (0.5, 10.0)])
def test_entropy_of_single_gaussian_matches_closed_form(sig_t, sig_r_deg):
    b = Bandwidth(sig_t, np.deg2rad(sig_r_deg))
    T = matrices_from_pq([[0.1, 0.2, 0.3]], [[0.9, 0.1, 0.3, 0.2]])
    H = gaussian_entropy(b)
    H_plain = mixture_entropy(T, b, np.random.default_rng(0), control_variate=False)
    assert abs(H_plain - H) < 0.02 * abs(H)
    # the control-variate form is exact for one component
    assert mixture_entropy(T, b, np.random.default_rng(0)) == pytest.approx(H, abs=1e-9)


def test_entropy_of_separated_mixture_adds_log_n():
    b = Bandwidth(0.02, np.deg2rad(5))
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    T = matrices_from_pq(p, np.tile([1.0, 0, 0, 0], (4, 1)))
    for cv in (True, False):
        H_mc = mixture_entropy(T, b, np.random.default_rng(0), control_variate=cv)
        assert H_mc == pytest.approx(gaussian_entropy(b) + np.log(4), abs=0.1)


def test_entropy_of_overlapping_mixture_estimators_agree():
    """Two overlapping kernels: both estimators agree, the control variate with less spread."""
    b = Bandwidth(0.02, np.deg2rad(5))
    T = matrices_from_pq([[0, 0, 0], [0.02, 0, 0]], np.tile([1.0, 0, 0, 0], (2, 1)))
    cv = [mixture_entropy(T, b, np.random.default_rng(i)) for i in range(8)]
    plain = [mixture_entropy(T, b, np.random.default_rng(i), control_variate=False) for i in range(8)]
    assert np.mean(cv) == pytest.approx(np.mean(plain), abs=0.02)
    assert np.std(cv) < 0.8 * np.std(plain)
    assert gaussian_entropy(b) < np.mean(cv) < gaussian_entropy(b) + np.log(2)


def test_score_many_matches_score_and_is_pure():
    model, starts, finals = fitted()
    states = list(starts) + list(finals)
    many = model.score_many(states)
    one = np.array([model.score(s) for s in states])
    np.testing.assert_allclose(many, one, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(model.score_many(states), many)
    rel = model.relation_scores(finals[0])
    assert set(rel) == set(model.relations_)
    psi = model.eta_ * sum(model.weights_[r] * p for r, p in rel.items())
    assert psi == pytest.approx(many[len(starts)], abs=1e-12)


def test_dict_round_trip_gives_identical_scores():
    model, starts, finals = fitted()
    other = IntentionModel.from_dict(model.to_dict())
    np.testing.assert_array_equal(other.score_many(starts + finals), model.score_many(starts + finals))
    assert other.relations_ == model.relations_ and other.bandwidths_ == model.bandwidths_


def _quat(q):
    q = np.asarray(q, float)
    return q if np.linalg.norm(q) > 1e-3 else np.array([1.0, 0, 0, 0])


@settings(max_examples=40, deadline=None)
@given(
    q=st.lists(st.floats(-1, 1), min_size=4, max_size=4),
    p=st.lists(st.floats(-10, 10), min_size=3, max_size=3),
    which=st.integers(0, 9),
)
def test_psi_invariant_to_rigid_motion_of_the_scene(q, p, which):
    model, starts, finals = fitted()
    state = (list(starts) + list(finals))[which]
    X = from_pq(p, _quat(q))
    assert model.score(state.transformed(X)) == pytest.approx(model.score(state), abs=1e-9)
    a = model.relation_scores(state)
    b = model.relation_scores(state.transformed(X))
    assert all(abs(a[r] - b[r]) < 1e-9 for r in a)


@settings(max_examples=40, deadline=None)
@given(
    q=st.lists(st.floats(-1, 1), min_size=4, max_size=4),
    p=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
)
def test_kde_is_bounded_and_peaks_at_a_demonstration(q, p):
    rng = np.random.default_rng(0)
    demos = matrices_from_pq(rng.normal(size=(4, 3)), rng.normal(size=(4, 4)))
    b = Bandwidth(0.05, 0.2)
    query = matrices_from_pq([p], [_quat(q)])
    v = relation_kde(query, demos, b)[0]
    assert 0.0 <= v <= 1.0
    # a single demonstration: the kernel is exactly 1 there and symmetric in its arguments
    assert relation_kde(demos[:1], demos[:1], b)[0] == pytest.approx(1.0, abs=1e-12)
    assert relation_kde(query, demos[:1], b)[0] == pytest.approx(relation_kde(demos[:1], query, b)[0], abs=1e-12)


@given(st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi), st.floats(-np.pi / 2, np.pi / 2), st.floats(-np.pi, np.pi),
       st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3))
@settings(max_examples=150, deadline=None)
def test_without_spin_is_a_canonical_frame_of_a_z_symmetric_body(spin, roll, pitch, yaw, xyz):
    """Same frame for every spin about the body's z axis; origin and z axis kept; a proper rotation;
    idempotent."""
    X = RigidTransform(RollPitchYaw(roll, pitch, yaw), xyz).GetAsMatrix4()
    S = RigidTransform(RotationMatrix.MakeZRotation(spin)).GetAsMatrix4()
    C = without_spin(X)
    np.testing.assert_allclose(without_spin(X @ S), C, atol=1e-9)
    np.testing.assert_allclose(C[:3, 3], X[:3, 3], atol=1e-12)
    np.testing.assert_allclose(C[:3, 2], X[:3, 2], atol=1e-12)
    np.testing.assert_allclose(C[:3, :3].T @ C[:3, :3], np.eye(3), atol=1e-9)
    assert np.linalg.det(C[:3, :3]) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(without_spin(C), C, atol=1e-12)


@given(st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi),
       st.floats(0.05, 1.0), st.floats(-np.pi, np.pi), st.floats(-0.3, 0.3))
@settings(max_examples=150, deadline=None)
def test_relations_to_a_symmetric_body_drop_its_spin_and_the_bearing_round_it(a, b, orbit, yaw_l, r, bearing, dz):
    """o_l (a bowl, upright, anywhere) symmetric: the relation of o_k (a box at distance r, bearing and own
    yaw arbitrary) is the same for every spin of o_l and every orbit of o_k round o_l's axis; o_k symmetric
    too: also for every spin of o_k. Neither symmetric: the plain relative pose. Tolerance 1e-9."""
    X_l = RigidTransform(RotationMatrix.MakeZRotation(yaw_l), [0.4, -0.2, 0.7]).GetAsMatrix4()
    k_in_l = RigidTransform(RollPitchYaw(0.1, -0.2, 0.7),
                            [r * np.cos(bearing), r * np.sin(bearing), dz]).GetAsMatrix4()
    X_k = X_l @ k_in_l
    Rz = lambda t: RigidTransform(RotationMatrix.MakeZRotation(t)).GetAsMatrix4()  # noqa: E731
    rel = np.linalg.inv(X_l) @ X_k
    np.testing.assert_allclose(symmetric_relative(rel, False, False), rel, atol=1e-12)
    base = symmetric_relative(rel, True, False)
    spun_l = np.linalg.inv(X_l @ Rz(a)) @ X_k
    orbited = np.linalg.inv(X_l) @ (X_l @ Rz(orbit) @ k_in_l)
    np.testing.assert_allclose(symmetric_relative(spun_l, True, False), base, atol=1e-9)
    np.testing.assert_allclose(symmetric_relative(orbited, True, False), base, atol=1e-9)
    assert base[1, 3] == pytest.approx(0.0, abs=1e-9) and base[0, 3] == pytest.approx(r, abs=1e-9)
    both = symmetric_relative(rel, True, True)
    spun_both = np.linalg.inv(X_l @ Rz(a)) @ (X_l @ Rz(orbit) @ k_in_l @ Rz(b))
    np.testing.assert_allclose(symmetric_relative(spun_both, True, True), both, atol=1e-9)
