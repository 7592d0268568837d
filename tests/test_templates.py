"""Action templates and goal sampling: the two-mode lid, a door's self template, determinism, the no-op."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation

from tai_drake.learning.intention import BandwidthRule
from tai_drake.learning.templates import (
    DEFAULT_N_GOAL_SAMPLES,
    NOOP,
    ActionExample,
    ActionLibrary,
    GoalClustering,
    cluster_poses,
    fit_templates,
    sample_goals,
)
from tai_drake.poses import matrices_from_pq, planar, rotation_distance
from tai_drake.state import State

LID_LEFT = RigidTransform([0.0, 0.3, 0.0])
LID_RIGHT = RigidTransform([0.0, -0.3, 0.0])
HINGE = RigidTransform([-0.25, 0.0, 0.0])  # hinge axis at the door's edge, parallel to its z axis


def _jitter(X: RigidTransform, rng, t=0.003, r_deg=1.0) -> RigidTransform:
    R = Rotation.from_rotvec(np.deg2rad(r_deg) * rng.standard_normal(3) / np.sqrt(3)).as_matrix()
    return RigidTransform(RotationMatrix(X.rotation().matrix() @ R), X.translation() + t * rng.standard_normal(3))


def lid_examples(n=6, seed=0) -> list[ActionExample]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        box = planar(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi), 0.75)
        before = State({"table": planar(0, 0, 0), "box": box, "lid": box @ RigidTransform([0, 0, 0.12])})
        after = before.with_object("lid", _jitter(box @ (LID_LEFT if i % 2 == 0 else LID_RIGHT), rng))
        out.append(ActionExample("lid", before, after))
    return out


def door_opening(angle_deg: float) -> RigidTransform:
    return HINGE @ RigidTransform(RotationMatrix.MakeZRotation(np.deg2rad(angle_deg))) @ HINGE.inverse()


def door_examples(angles=(85.0, 92.0, 88.0, 95.0, 90.0), seed=1) -> list[ActionExample]:
    rng = np.random.default_rng(seed)
    out = []
    for a in angles:
        cabinet = planar(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi))
        door = cabinet @ RigidTransform([0.3, 0.0, 0.5])
        before = State({"cabinet": cabinet, "door": door})
        out.append(ActionExample("door", before, before.with_object("door", _jitter(door @ door_opening(a), rng))))
    return out


def new_lid_state() -> State:
    box = planar(0.4, -0.7, 2.1, 0.75)
    return State({"table": planar(0, 0, 0), "box": box, "lid": box @ RigidTransform([0, 0, 0.12])})


def test_actions_and_templates():
    lib = ActionLibrary.fit(lid_examples() + door_examples())
    assert lib.actions == ("door", "lid", NOOP)
    assert [t.reference for t in lib.templates("lid")] == ["lid", "table", "box"]
    assert [t.reference for t in lib.templates("door")] == ["door", "cabinet"]
    assert lib.templates("lid")[0].is_self and not lib.templates("lid")[2].is_self
    assert lib.templates(NOOP) == ()
    assert lib.template("lid", "box").relative.shape == (6, 4, 4)
    with pytest.raises(KeyError):
        lib.template("lid", "door")
    with pytest.raises(ValueError):
        lib.sample_goals(new_lid_state(), NOOP, "lid", rng=np.random.default_rng(0))


def test_protocol_accepts_other_example_types():
    @dataclass
    class SegmentedAction:  # the segmenter's own type, with extra fields
        object: str
        state_before: State
        state_after: State
        t_start: float = 0.0

    exs = lid_examples()
    mine = fit_templates(exs)
    theirs = fit_templates([SegmentedAction(e.object, e.state_before, e.state_after, 1.0) for e in exs])
    for a, b in zip(mine["lid"], theirs["lid"], strict=True):
        np.testing.assert_array_equal(a.relative, b.relative)


def test_two_mode_lid_goals_sit_on_both_modes():
    lib = ActionLibrary.fit(lid_examples())
    state = new_lid_state()
    goals = lib.sample_goals(state, "lid", "box", rng=np.random.default_rng(3))
    assert sum(g.probability for g in goals) == pytest.approx(1.0)
    assert [g.probability for g in goals] == sorted((g.probability for g in goals), reverse=True)
    main = goals[:2]
    assert sum(g.n_members for g in main) >= 0.8 * DEFAULT_N_GOAL_SAMPLES
    modes = [(state.pose("box") @ X).translation() for X in (LID_LEFT, LID_RIGHT)]
    for m in modes:
        assert min(np.linalg.norm(g.pose.translation() - m) for g in main) < 0.02
    for g in goals:  # only the lid moved
        assert set(g.state.names) == set(state.names)
        for n in ("table", "box"):
            np.testing.assert_array_equal(g.state.pose(n).GetAsMatrix4(), state.pose(n).GetAsMatrix4())
        np.testing.assert_array_equal(g.state.pose("lid").GetAsMatrix4(), g.pose.GetAsMatrix4())


def test_door_self_template_reproduces_the_opening():
    lib = ActionLibrary.fit(door_examples())
    cabinet = planar(5.0, -3.0, -0.8)
    door = cabinet @ RigidTransform([0.3, 0.0, 0.5])
    state = State({"cabinet": cabinet, "door": door})
    goals = lib.sample_goals(state, "door", "door", rng=np.random.default_rng(0))
    assert goals[0].probability > 0.9
    expected = door @ door_opening(90.0)  # the mean demonstrated opening
    rel = expected.inverse() @ goals[0].pose
    assert np.rad2deg(rel.rotation().ToAngleAxis().angle()) < 3.0
    assert np.linalg.norm(rel.translation()) < 0.02
    # the opening angle about the door's own z axis, measured in the door's frame
    R = (door.inverse() @ goals[0].pose).rotation().matrix()
    assert np.rad2deg(np.arctan2(R[1, 0], R[0, 0])) == pytest.approx(90.0, abs=3.0)


def test_same_generator_same_goals_and_different_seed_differs():
    lib = ActionLibrary.fit(lid_examples())
    state = new_lid_state()
    a = lib.sample_goals(state, "lid", "box", rng=np.random.default_rng(7))
    b = lib.sample_goals(state, "lid", "box", rng=np.random.default_rng(7))
    c = lib.sample_goals(state, "lid", "box", rng=np.random.default_rng(8))
    assert [g.probability for g in a] == [g.probability for g in b]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.pose.GetAsMatrix4(), y.pose.GetAsMatrix4())
    assert not np.array_equal(a[0].pose.GetAsMatrix4(), c[0].pose.GetAsMatrix4())


def test_template_action_mismatch_is_refused():
    lib = ActionLibrary.fit(lid_examples() + door_examples())
    with pytest.raises(ValueError):
        sample_goals(new_lid_state(), "lid", lib.template("door", "door"), rng=np.random.default_rng(0))


def test_clustering_threshold_and_labels():
    c = GoalClustering()
    rule = BandwidthRule()
    assert c.threshold(rule(np.eye(4)[None])) == pytest.approx(0.10)
    rng = np.random.default_rng(0)
    p = np.concatenate([rng.normal(0, 0.01, (7, 3)), rng.normal([1, 0, 0], 0.01, (12, 3))])
    T = matrices_from_pq(p, np.tile([1.0, 0, 0, 0], (19, 1)))
    labels = cluster_poses(T, 0.1, c)
    assert np.all(labels[7:] == 0) and np.all(labels[:7] == 1)  # biggest cluster first


def test_round_trip_library():
    lib = ActionLibrary.fit(lid_examples() + door_examples())
    other = ActionLibrary.from_dict(lib.to_dict())
    assert other.actions == lib.actions
    s = new_lid_state()
    a = lib.sample_goals(s, "lid", "box", rng=np.random.default_rng(1))
    b = other.sample_goals(s, "lid", "box", rng=np.random.default_rng(1))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.pose.GetAsMatrix4(), y.pose.GetAsMatrix4())


@settings(max_examples=30, deadline=None)
@given(
    x=st.floats(-3, 3), y=st.floats(-3, 3), yaw=st.floats(-np.pi, np.pi),
    seed=st.integers(0, 2**16),
)
def test_goals_move_with_the_reference(x, y, yaw, seed):
    """Moving the whole scene moves every goal with it (same draws): T_k(t+1) = T_l(t) lT_k."""
    lib = ActionLibrary.fit(lid_examples())
    s = new_lid_state()
    X = planar(x, y, yaw, 0.1)
    a = lib.sample_goals(s, "lid", "box", rng=np.random.default_rng(seed))
    b = lib.sample_goals(s.transformed(X), "lid", "box", rng=np.random.default_rng(seed))
    assert [g.n_members for g in a] == [g.n_members for g in b]
    for ga, gb in zip(a, b, strict=True):
        Ta, Tb = (X @ ga.pose).GetAsMatrix4(), gb.pose.GetAsMatrix4()
        assert np.allclose(Ta[:3, 3], Tb[:3, 3], atol=1e-9)
        assert rotation_distance(Ta[:3, :3], Tb[:3, :3]) < 1e-7


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**16), n=st.integers(2, 40), threshold=st.floats(0.01, 0.5))
def test_cluster_cut_matches_scipy_fcluster(seed, n, threshold):
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    from tai_drake.poses import rotation_angle

    rng = np.random.default_rng(seed)
    T = matrices_from_pq(rng.normal(0, 0.2, (n, 3)), rng.normal(size=(n, 4)))
    ours = cluster_poses(T, threshold)
    D = np.linalg.norm(T[:, None, :3, 3] - T[None, :, :3, 3], axis=-1)
    D = D + 0.1 * rotation_angle(np.swapaxes(T[:, None, :3, :3], -1, -2) @ T[None, :, :3, :3])
    ref = fcluster(linkage(squareform(0.5 * (D + D.T), checks=False), "average"), threshold, "distance")
    # same partition: the pairs that share a label agree
    np.testing.assert_array_equal(ours[:, None] == ours[None], ref[:, None] == ref[None])
