"""The task model on synthetic task-2-like demonstrations: open the cabinet door, put the cereal next to the bowl."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation

from tai_drake.learning.task_model import FORMAT, TaskModel
from tai_drake.learning.templates import NOOP, ActionExample
from tai_drake.poses import planar
from tai_drake.state import State

HINGE = RigidTransform([-0.25, 0.0, 0.0])
CEREAL_IN_BOWL_FRAME = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.0, 0.18, 0.08])


def _jitter(X: RigidTransform, rng, t=0.003, r_deg=1.0) -> RigidTransform:
    R = Rotation.from_rotvec(np.deg2rad(r_deg) * rng.standard_normal(3) / np.sqrt(3)).as_matrix()
    return RigidTransform(RotationMatrix(X.rotation().matrix() @ R), X.translation() + t * rng.standard_normal(3))


def _opened(door: RigidTransform, deg: float) -> RigidTransform:
    return door @ HINGE @ RigidTransform(RotationMatrix.MakeZRotation(np.deg2rad(deg))) @ HINGE.inverse()


def start_state(rng) -> State:
    table = planar(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi))
    cabinet = table @ planar(rng.uniform(1.2, 1.8), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5) + np.pi)
    return State({
        "table": table,
        "cabinet": cabinet,
        "door": cabinet @ RigidTransform([0.3, 0.0, 0.5]),
        "cereal": _jitter(cabinet @ RigidTransform([0.0, 0.0, 0.4]), rng, 0.02, 5.0),
        "bowl": table @ planar(rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3), rng.uniform(-np.pi, np.pi), 0.75),
    })


def demo(rng):
    """Start, final and the two segmented actions of one demonstration."""
    s0 = start_state(rng)
    s1 = s0.with_object("door", _jitter(_opened(s0.pose("door"), rng.uniform(85, 95)), rng))
    s2 = s1.with_object("cereal", _jitter(s1.pose("bowl") @ CEREAL_IN_BOWL_FRAME, rng))
    return s0, s2, [ActionExample("door", s0, s1), ActionExample("cereal", s1, s2)]


@cache
def data(n=5, seed=0):
    rng = np.random.default_rng(seed)
    demos = [demo(rng) for _ in range(n)]
    starts = tuple(d[0] for d in demos)
    finals = tuple(d[1] for d in demos)
    examples = tuple(e for d in demos for e in d[2])
    return starts, finals, examples


@cache
def fitted() -> TaskModel:
    starts, finals, examples = data()
    return TaskModel().fit(finals, examples, starts, rng=np.random.default_rng(0))


def test_actions_templates_and_exclusions():
    m = fitted()
    assert m.actions == ("cereal", "door", NOOP) and m.noop == NOOP
    assert [t.reference for t in m.templates("door")] == ["door", "table", "cabinet", "cereal", "bowl"]
    assert m.templates(NOOP) == ()
    static = {"table", "cabinet", "bowl"}
    assert set(m.intention.excluded_) == {(k, ref) for k in static for ref in static if k != ref}
    assert len(m.intention.relations_) == 20 - 6


def test_moved_from_action_examples_when_no_start_states():
    _, finals, examples = data()
    m = TaskModel().fit(finals, examples, rng=np.random.default_rng(0))
    assert set(m.intention.excluded_) == set(fitted().intention.excluded_)


def test_reference_score_separates_complete_and_partial_plans():
    m = fitted()
    starts, finals, _ = data()
    ref = m.reference_score()
    n = len(finals)  # leave-one-out: each final state scored without its own kernel (which is 1 at its centre)
    loo = [m.intention.eta_ * sum(w * (n * p - 1.0) / (n - 1) for (r, p), w in zip(
        m.intention.relation_scores(f).items(), m.intention.weights_.values(), strict=True)) for f in finals]
    assert ref == pytest.approx(float(np.median(loo)), rel=1e-9)
    assert ref < float(np.median(m.score_many(list(finals))))
    assert 0.2 < ref <= 1.0  # free relations (the bowl vs the door) keep the demonstrations below 1
    # improvise on a new scene with the learned templates: open the door, then cereal next to the bowl
    rng = np.random.default_rng(42)
    s0 = start_state(rng)
    s1 = m.sample_goals(s0, "door", "door", rng=rng)[0].state
    s2 = m.sample_goals(s1, "cereal", "bowl", rng=rng)[0].state
    wrong = m.sample_goals(s1, "cereal", "table", rng=rng)[0].state
    assert m.score(s0) < 0.2 * ref
    assert m.score(s0) < m.score(s1) < 0.5 * ref
    assert m.score(s2) > 0.7 * ref  # the free relations of this sample (cereal vs cabinet) match no demo exactly
    assert m.score(wrong) < m.score(s2)


def test_save_load_gives_identical_scores_and_samples(tmp_path):
    m = fitted()
    m.extras["motion:door"] = {"kind": "gmm", "means": [[0.0, 1.0], [2.0, 3.5]], "k": 8}
    try:
        path = m.save(tmp_path / "sub" / "task.json")
        assert sorted(p.name for p in path.parent.iterdir()) == ["task.json"]  # no temp file left behind
        doc = json.loads(path.read_text())
        assert doc["format"] == FORMAT and doc["version"] == 1
        other = TaskModel.load(path)
    finally:
        m.extras.clear()
    assert other.extras == {"motion:door": {"kind": "gmm", "means": [[0.0, 1.0], [2.0, 3.5]], "k": 8}}
    starts, finals, _ = data()
    states = list(starts + finals)
    np.testing.assert_array_equal(other.score_many(states), m.score_many(states))
    assert other.reference_score() == m.reference_score()
    assert other.actions == m.actions
    for action in ("door", "cereal"):
        for t in m.templates(action):
            a = m.sample_goals(starts[0], action, t.reference, rng=np.random.default_rng(5))
            b = other.sample_goals(starts[0], action, t.reference, rng=np.random.default_rng(5))
            assert [g.probability for g in a] == [g.probability for g in b]
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(x.pose.GetAsMatrix4(), y.pose.GetAsMatrix4())


def test_save_overwrites_atomically_and_refuses_foreign_documents(tmp_path):
    m = fitted()
    path = tmp_path / "task.json"
    path.write_text("old")
    m.save(path)
    assert TaskModel.load(path).reference_score() == m.reference_score()
    bad = m.to_dict() | {"format": "something-else"}
    with pytest.raises(ValueError):
        TaskModel.from_dict(bad)


def test_a_failing_save_leaves_the_old_file_whole(tmp_path, monkeypatch):
    """TaskModel.save goes through atomic_files: a write that fails half-way (here fsync) leaves the
    previous model readable, byte for byte, and no temporary file behind."""
    import tai_drake.atomic_files as atomic_files

    path = fitted().save(tmp_path / "task.json")
    before = path.read_bytes()
    starts, finals, examples = data()
    other = TaskModel().fit(finals, examples, starts, rng=np.random.default_rng(7))
    assert json.dumps(other.to_dict()) != json.dumps(fitted().to_dict())  # the failed save would change it

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic_files.os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space left"):
        other.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["task.json"]
    monkeypatch.undo()
    assert TaskModel.load(path).reference_score() == fitted().reference_score()


def test_same_seed_same_fit():
    starts, finals, examples = data()
    a = TaskModel().fit(finals, examples, starts, rng=np.random.default_rng(3))
    b = TaskModel().fit(finals, examples, starts, rng=np.random.default_rng(3))
    assert a.to_dict() == b.to_dict()


# -- objects symmetric about their z axis (a bowl: its tracked heading is arbitrary)

CEREAL_BESIDE_BOWL = np.array([-0.2, 0.0, 0.0])  # world-aligned: on the robot's side of the bowl


def _spun(X: RigidTransform, angle: float) -> RigidTransform:
    return X @ RigidTransform(RotationMatrix.MakeZRotation(angle))


@cache
def symmetric_data(n=6, seed=3):
    """The teacher stands the cereal 20 cm on the -x side of the bowl; the bowl's heading is tracker noise."""
    rng = np.random.default_rng(seed)
    starts, finals, examples = [], [], []
    for _ in range(n):
        s0 = start_state(rng)
        bowl = s0.pose("bowl")
        s0 = s0.with_object("bowl", _spun(bowl, rng.uniform(-np.pi, np.pi)))
        cereal = RigidTransform(RotationMatrix.MakeZRotation(rng.uniform(-0.1, 0.1)),
                                bowl.translation() + CEREAL_BESIDE_BOWL + 0.003 * rng.standard_normal(3))
        s1 = s0.with_object("cereal", cereal)
        starts.append(s0)
        finals.append(s1)
        examples.append(ActionExample("cereal", s0, s1))
    return tuple(starts), tuple(finals), tuple(examples)


@cache
def symmetric_fits() -> tuple[TaskModel, TaskModel]:
    starts, finals, examples = symmetric_data()
    plain = TaskModel().fit(finals, examples, starts, rng=np.random.default_rng(0))
    sym = TaskModel(symmetric=["bowl"]).fit(finals, examples, starts, rng=np.random.default_rng(0))
    return plain, sym


def test_symmetric_reference_goals_ignore_its_heading():
    """Declared symmetric, the bowl's arbitrary heading no longer turns the goal around it: every cereal
    goal drawn relative to the bowl, whatever way a new bowl is spun, lies within 3 cm of the demonstrated
    spot; undeclared, the demonstrations' headings scatter the goals round the bowl (> 10 cm off)."""
    plain, sym = symmetric_fits()
    rng = np.random.default_rng(7)
    state = symmetric_data()[0][0]
    for spin in (0.0, 1.3, -2.5):
        s = state.with_object("bowl", _spun(state.pose("bowl"), spin))
        target = s.pose("bowl").translation() + CEREAL_BESIDE_BOWL
        goals = sym.sample_goals(s, "cereal", "bowl", 30, rng=rng)
        assert goals
        errors = [np.linalg.norm(g.pose.translation() - target) for g in goals]
        assert max(errors) < 0.03, errors
    scattered = plain.sample_goals(state, "cereal", "bowl", 30, rng=rng)
    assert max(np.linalg.norm(g.pose.translation() - state.pose("bowl").translation() - CEREAL_BESIDE_BOWL)
               for g in scattered) > 0.10


def test_symmetric_object_spin_leaves_psi_unchanged_and_survives_save(tmp_path):
    plain, sym = symmetric_fits()
    final = symmetric_data()[1][0]
    spun = final.with_object("bowl", _spun(final.pose("bowl"), 2.0))
    assert sym.score(spun) == pytest.approx(sym.score(final), rel=1e-9, abs=1e-12)
    assert sym.score(final) > 0.5 * sym.reference_score()
    assert abs(plain.score(spun) - plain.score(final)) > 1e-3  # the declaration is what makes it invariant
    back = TaskModel.load(sym.save(tmp_path / "sym.json"))
    assert back.symmetric == ("bowl",)
    assert back.score(spun) == pytest.approx(sym.score(spun), rel=1e-12)


def test_object_scores_tell_which_action_is_left_undone(tmp_path):
    """Door opened, cereal still in the cabinet: the door's part of the intention is met, the cereal's is
    not (that is what makes the plan partial); a demonstration's final state meets both."""
    model = fitted()
    starts, finals, examples = data()
    door_only = examples[0].state_after  # after the first action of the first demonstration
    scores = model.object_scores(door_only)
    assert set(scores) == {"door", "cereal"}
    assert scores["door"] > 0.5 and scores["cereal"] < 0.1, scores
    done = model.object_scores(finals[0])
    assert min(done.values()) > 0.5, done
    back = TaskModel.load(model.save(tmp_path / "m.json"))
    assert back.object_scores(door_only) == pytest.approx(scores, rel=1e-12)


@cache
def ring_fit() -> tuple[TaskModel, tuple[State, ...]]:
    """The teacher stands the cereal 20 cm from the bowl, broad side facing it, at a bearing set by the
    bowl's arbitrary heading (as the simulated teacher of Task 2 does): 8 demonstrations, 8 bearings."""
    rng = np.random.default_rng(11)
    starts, finals, examples = [], [], []
    for _ in range(8):
        s0 = start_state(rng)
        s0 = s0.with_object("bowl", _spun(s0.pose("bowl"), rng.uniform(-np.pi, np.pi)))
        s1 = s0.with_object("cereal", _jitter(s0.pose("bowl") @ RigidTransform([0.0, 0.2, 0.0]), rng))
        starts.append(s0)
        finals.append(s1)
        examples.append(ActionExample("cereal", s0, s1))
    model = TaskModel(symmetric=["bowl"]).fit(finals, examples, starts, rng=np.random.default_rng(0))
    return model, tuple(finals)


def test_beside_a_symmetric_bowl_any_bearing_scores_like_a_demonstration():
    """Relative to a symmetric bowl only distance, height and facing count: the cereal set beside the bowl
    at bearings no demonstration used (every 45 deg) keeps >= 0.8 of the demonstrations' cereal share; 10 cm
    too far out, or turned 45 deg away from facing the bowl, it keeps < 0.3."""
    model, finals = ring_fit()
    state = finals[0]
    bowl = state.pose("bowl")
    for bearing in np.deg2rad(np.arange(0, 360, 45) + 20):
        beside = bowl @ RigidTransform(RotationMatrix.MakeZRotation(bearing)) @ RigidTransform([0.0, 0.2, 0.0])
        assert model.object_scores(state.with_object("cereal", beside))["cereal"] >= 0.8, np.rad2deg(bearing)
        far = bowl @ RigidTransform(RotationMatrix.MakeZRotation(bearing)) @ RigidTransform([0.0, 0.3, 0.0])
        assert model.object_scores(state.with_object("cereal", far))["cereal"] < 0.3
        turned = beside @ RigidTransform(RotationMatrix.MakeZRotation(np.pi / 4))
        assert model.object_scores(state.with_object("cereal", turned))["cereal"] < 0.3


def test_reference_is_what_a_new_demonstration_scores():
    """Leave-one-out reference: a demonstration the model was not fitted on scores about the reference
    (median over 8 folds within a factor 0.6-1.6 of it), and so does each object's share; scored with
    their own kernels the demonstrations would sit at every relation's peak at once, above it (> 1.2x here)."""
    rng = np.random.default_rng(5)
    demos = [demo(rng) for _ in range(8)]
    full = TaskModel().fit([d[1] for d in demos], [e for d in demos for e in d[2]], [d[0] for d in demos],
                           rng=np.random.default_rng(0))
    held, shares = [], []
    for i in range(len(demos)):
        rest = demos[:i] + demos[i + 1:]
        m = TaskModel().fit([d[1] for d in rest], [e for d in rest for e in d[2]], [d[0] for d in rest],
                            rng=np.random.default_rng(0))
        held.append(m.score(demos[i][1]) / m.reference_score())
        shares.append(min(m.object_scores(demos[i][1]).values()))
    assert 0.6 <= np.median(held) <= 1.6, held
    assert 0.6 <= np.median(shares) <= 1.6, shares
    self_scored = np.median([full.score(d[1]) for d in demos])
    assert self_scored > 1.2 * full.reference_score()


def test_goal_refinement_climbs_psi_from_sampled_goals():
    """``planning.goal_refinement``: the bowl template's clustered cereal goals (cluster means of samples
    round the ring, so neither at 20 cm nor facing the bowl) climb to >= 0.8 of the demonstrations' cereal
    share; no goal loses Psi; no goal moves more than the bound (0.12 m, 0.8 rad); same seed, same goals."""
    from tai_drake.planning.goal_refinement import GoalRefinement, refine_goal
    from tai_drake.poses import rotation_angle

    model, finals = ring_fit()
    state = finals[0].with_object("cereal", RigidTransform([5.0, 5.0, 0.0]))  # cereal away: goals only
    goals = model.sample_goals(state, "cereal", "bowl", 30, rng=np.random.default_rng(2))
    cfg = GoalRefinement()
    before, after = [], []
    for g in goals:
        X, psi = refine_goal(state, "cereal", g.pose, model.score_placements, np.random.default_rng(4), cfg)
        X2, _ = refine_goal(state, "cereal", g.pose, model.score_placements, np.random.default_rng(4), cfg)
        np.testing.assert_array_equal(X.GetAsMatrix4(), X2.GetAsMatrix4())
        assert psi == pytest.approx(model.score(state.with_object("cereal", X)), rel=1e-9)
        assert psi >= model.score(g.state) - 1e-12
        assert np.linalg.norm(X.translation()[:2] - g.pose.translation()[:2]) <= cfg.max_shift + 1e-9
        assert rotation_angle((g.pose.rotation().inverse() @ X.rotation()).matrix()) <= cfg.max_turn + 1e-9
        before.append(model.object_scores(g.state)["cereal"])
        after.append(model.object_scores(state.with_object("cereal", X))["cereal"])
    assert max(after) >= 0.8 and np.median(after) > np.median(before), (before, after)


def test_door_goal_refinement_stays_on_the_arc():
    """``planning.goal_refinement.refine_on_arc``: a sampled door goal moves only along the hinge arc (hinge
    point fixed to 1e-9 m), by at most the bound, and never loses Psi."""
    from tai_drake.planning.goal_refinement import refine_on_arc
    from tai_drake.poses import rotation_angle

    model = fitted()
    starts, _, _ = data()
    state = starts[0]
    door = state.pose("door").GetAsMatrix4()
    pivot, axis = HINGE.translation(), np.array([0.0, 0.0, 1.0])
    hinge = door @ np.append(pivot, 1.0)
    for g in model.sample_goals(state, "door", "door", rng=np.random.default_rng(3)):
        rel = np.linalg.inv(door) @ g.pose.GetAsMatrix4()
        angle = float(np.arctan2(rel[1, 0], rel[0, 0]))
        on_arc = door @ HINGE.GetAsMatrix4() @ RigidTransform(RotationMatrix.MakeZRotation(angle)).GetAsMatrix4() \
            @ HINGE.inverse().GetAsMatrix4()
        X, psi = refine_on_arc(state, "door", door, pivot, axis, angle, model.score_placements, max_turn=0.2)
        np.testing.assert_allclose(X.GetAsMatrix4() @ np.append(pivot, 1.0), hinge, atol=1e-9)
        turn = rotation_angle(on_arc[:3, :3].T @ X.rotation().matrix())
        assert turn <= 0.2 + 1e-9
        assert psi >= model.score(state.with_object("door", RigidTransform(on_arc))) - 1e-12


def test_placements_of_an_object_psi_does_not_see_score_the_state():
    """An object in the state but not in the demonstrations' final states (Task 3's room door when the task
    demonstrations did not record it) leaves Psi as it is wherever it goes (1e-12)."""
    model = fitted()
    final = data()[1][0]
    state = State({**final.objects, "room_door": RigidTransform([1.0, 2.0, 0.0])})
    X = np.repeat(RigidTransform([0.5, 0.5, 0.0]).GetAsMatrix4()[None], 3, axis=0)
    np.testing.assert_allclose(model.score_placements(state, "room_door", X), model.score(state), atol=1e-12)


def test_door_goal_on_a_flat_psi_stays_at_the_sampled_angle():
    """Where Psi does not change along the arc (Task 3's room door, which the task demonstrations never
    show), the refined goal is the sampled angle itself (1e-9 rad), not the first angle of the search grid:
    that took the demonstrated 85 deg opening down to 73 deg and left the doorway too narrow."""
    from tai_drake.planning.goal_refinement import arc_poses, refine_on_arc

    model = fitted()
    final = data()[1][0]
    state = State({**final.objects, "room_door": RigidTransform([1.0, 2.0, 0.0])})
    door = state.pose("room_door").GetAsMatrix4()
    pivot, axis = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    for angle in (0.3, 1.0, 1.48):
        X, psi = refine_on_arc(state, "room_door", door, pivot, axis, angle, model.score_placements, max_turn=0.2)
        np.testing.assert_allclose(X.GetAsMatrix4(), arc_poses(door, pivot, axis, np.array([angle]))[0], atol=1e-9)
        assert psi == pytest.approx(model.score(state), abs=1e-12)
