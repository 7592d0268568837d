"""Climbing Psi from a clustered goal to the nearest placement the learned intention rates best.

A template's goal distribution is a kernel mixture over one relation (the object relative to its reference),
and a cluster's mean averages samples of several demonstrations. Psi, though, scores every relation at once, and
some of them couple dimensions that one template leaves free: in Task 2 the teacher stood the cereal box
*beside* the bowl, its broad side facing it, wherever round the bowl it went. The mean of samples drawn round
the (spin-free) bowl breaks that coupling: the box is 20-40 deg off facing the bowl, which the relation "bowl in
the cereal box's frame" (1.5 cm wide) scores near zero, and every sampled cereal goal scored <= 0.1 of a
demonstration's share of Psi. A short local ascent of Psi over the moved object's pose on the floor plane
(x, y, heading; height and tilt are the support's business, see ``DrakeTaskProblem.settle``) restores it.

The ascent is a cross-entropy search: ``samples`` perturbations round the best pose so far, scored in one
vectorised Psi call, the mean and spread of the ``elite`` best taken for the next round, ``rounds`` times; the
start pose stays a candidate, so a goal is never made worse. Steps are bounded (``max_shift``, ``max_turn``)
so a goal stays near the cluster it was sampled in: refinement sharpens the sampled goals, it does not
replace them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation

from tai_drake.state import State

#: Psi of the state with the object at each of the poses ``(M, 4, 4)`` (``TaskModel.score_placements``).
ScorePlacements = Callable[[State, str, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class GoalRefinement:
    """Cross-entropy ascent of Psi over (x, y, yaw) of the moved object; ``rounds = 0`` turns it off."""

    rounds: int = 6
    samples: int = 40
    elite: int = 6
    sigma_xy: float = 0.03  # m: first round's spread, about the relations' translation bandwidths
    sigma_yaw: float = 0.35  # rad: first round's heading spread (~20 deg)
    min_sigma_xy: float = 0.003
    min_sigma_yaw: float = 0.02
    max_shift: float = 0.12  # m from the sampled goal
    max_turn: float = 0.8  # rad from the sampled goal's heading


def _moved_many(X: RigidTransform, D: np.ndarray) -> np.ndarray:
    """``(M, 4, 4)`` poses: ``X`` turned by ``D[:, 2]`` about the world's z through its origin, shifted by
    ``D[:, :2]``."""
    c, s = np.cos(D[:, 2]), np.sin(D[:, 2])
    Rz = np.zeros((len(D), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    T = np.repeat(X.GetAsMatrix4()[None], len(D), axis=0)
    T[:, :3, :3] = Rz @ T[:, :3, :3]
    T[:, :2, 3] += D[:, :2]
    return T


def refine_goal(state: State, obj: str, X_goal: RigidTransform, score: ScorePlacements,
                rng: np.random.Generator, config: GoalRefinement = GoalRefinement()) -> tuple[RigidTransform, float]:
    """The pose of ``obj`` near ``X_goal`` with the highest Psi found (``state`` gives the other objects),
    and that Psi."""

    def scores(D: np.ndarray) -> np.ndarray:
        return np.asarray(score(state, obj, _moved_many(X_goal, D)), float)

    def pose(d: np.ndarray) -> RigidTransform:
        M = _moved_many(X_goal, d[None])[0]
        return RigidTransform(RotationMatrix(M[:3, :3]), M[:3, 3])

    best_d = np.zeros(3)
    best = float(scores(best_d[None])[0])
    if config.rounds <= 0:
        return X_goal, best
    mean = np.zeros(3)
    sigma = np.array([config.sigma_xy, config.sigma_xy, config.sigma_yaw])
    floor = np.array([config.min_sigma_xy, config.min_sigma_xy, config.min_sigma_yaw])
    for _ in range(config.rounds):
        D = mean + sigma * rng.standard_normal((config.samples, 3))
        shift = np.linalg.norm(D[:, :2], axis=1)
        D[:, :2] *= np.minimum(1.0, config.max_shift / np.maximum(shift, 1e-12))[:, None]
        D[:, 2] = np.clip(D[:, 2], -config.max_turn, config.max_turn)
        s = scores(D)
        top = np.argsort(-s)[:config.elite]
        if s[top[0]] > best:
            best, best_d = float(s[top[0]]), D[top[0]].copy()
        mean = D[top].mean(axis=0)
        sigma = np.maximum(D[top].std(axis=0), floor)
    return pose(best_d), best


def refine_goals(state: State, obj: str, X_goals: list[RigidTransform], score: ScorePlacements,
                 rng: np.random.Generator, config: GoalRefinement = GoalRefinement()
                 ) -> list[tuple[RigidTransform, float]]:
    """``refine_goal`` for several goals of one object in one state, each round of all of them scored in one
    Psi call. The same numbers as refining them one after the other: each goal draws its rounds' noise from
    ``rng`` in turn, as ``refine_goal`` would."""
    G = len(X_goals)
    if G == 0:
        return []
    starts = np.stack([X.GetAsMatrix4() for X in X_goals])

    def scores(D: np.ndarray) -> np.ndarray:  # D (G, K, 3) -> (G, K)
        K = D.shape[1]
        T = np.concatenate([_moved_many(X_goals[g], D[g]) for g in range(G)])
        return np.asarray(score(state, obj, T), float).reshape(G, K)

    best = scores(np.zeros((G, 1, 3)))[:, 0]
    if config.rounds <= 0:
        return [(X, float(b)) for X, b in zip(X_goals, best, strict=True)]
    noise = np.stack([rng.standard_normal((config.rounds, config.samples, 3)) for _ in range(G)])
    best_d = np.zeros((G, 3))
    mean = np.zeros((G, 3))
    sigma = np.tile([config.sigma_xy, config.sigma_xy, config.sigma_yaw], (G, 1))
    floor = np.array([config.min_sigma_xy, config.min_sigma_xy, config.min_sigma_yaw])
    for k in range(config.rounds):
        D = mean[:, None] + sigma[:, None] * noise[:, k]
        shift = np.linalg.norm(D[..., :2], axis=-1)
        D[..., :2] *= np.minimum(1.0, config.max_shift / np.maximum(shift, 1e-12))[..., None]
        D[..., 2] = np.clip(D[..., 2], -config.max_turn, config.max_turn)
        s = scores(D)
        for g in range(G):
            top = np.argsort(-s[g])[:config.elite]
            if s[g, top[0]] > best[g]:
                best[g], best_d[g] = float(s[g, top[0]]), D[g, top[0]].copy()
            mean[g] = D[g, top].mean(axis=0)
            sigma[g] = np.maximum(D[g, top].std(axis=0), floor)
    out = []
    for g in range(G):
        M = _moved_many(RigidTransform(starts[g]), best_d[g][None])[0]
        out.append((RigidTransform(RotationMatrix(M[:3, :3]), M[:3, 3]), float(best[g])))
    return out


def arc_poses(X_start: np.ndarray, pivot: np.ndarray, axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """``(M, 4, 4)`` poses of an object turned from ``X_start`` by ``angles`` about the axis through ``pivot``
    (both in the object's frame), as ``Articulation.pose_at`` one at a time."""
    R = Rotation.from_rotvec(np.asarray(angles, float)[:, None] * np.asarray(axis, float)[None]).as_matrix()
    T = np.repeat(np.eye(4)[None], len(R), axis=0)
    T[:, :3, :3] = R
    T[:, :3, 3] = pivot - R @ np.asarray(pivot, float)
    return np.asarray(X_start, float)[None] @ T


def refine_on_arcs(state: State, obj: str, X_start: np.ndarray, pivot: np.ndarray, axis: np.ndarray,
                   angles: list[float], score: ScorePlacements, max_turn: float = 0.2, steps: int = 41
                   ) -> list[tuple[RigidTransform, float]]:
    """``refine_on_arc`` for several sampled angles of one door, each grid of all of them in one Psi call
    (the same numbers as one after the other)."""
    if not angles:
        return []
    G = len(angles)
    grids = np.stack([np.append(a + np.linspace(-max_turn, max_turn, steps), a) for a in angles])
    s = np.asarray(score(state, obj, arc_poses(X_start, pivot, axis, grids.ravel())), float).reshape(G, -1)
    step = 2.0 * max_turn / (steps - 1)
    bests = [grids[g, int(np.argmax(s[g]))] if s[g].max() > s[g, -1] else angles[g] for g in range(G)]
    fines = np.stack([b + np.linspace(-step, step, steps) for b in bests])
    s2 = np.asarray(score(state, obj, arc_poses(X_start, pivot, axis, fines.ravel())), float).reshape(G, -1)
    out = []
    for g in range(G):
        if s2[g].max() > s[g].max():
            a, psi = fines[g, int(np.argmax(s2[g]))], float(s2[g].max())
        else:
            a, psi = bests[g], float(s[g].max())
        M = arc_poses(X_start, pivot, axis, np.array([a]))[0]
        out.append((RigidTransform(RotationMatrix(M[:3, :3]), M[:3, 3]), psi))
    return out


def refine_on_arc(state: State, obj: str, X_start: np.ndarray, pivot: np.ndarray, axis: np.ndarray,
                  angle: float, score: ScorePlacements, max_turn: float = 0.2, steps: int = 41
                  ) -> tuple[RigidTransform, float]:
    """A door's goal: the angle within ``max_turn`` of the sampled ``angle`` (both from ``X_start``) with the
    highest Psi, by a grid of ``steps`` angles and a second grid as fine round the best (one vectorised Psi
    call each); the door cannot leave its arc, so the search is one-dimensional."""
    grid = angle + np.linspace(-max_turn, max_turn, steps)
    grid = np.append(grid, angle)
    s = np.asarray(score(state, obj, arc_poses(X_start, pivot, axis, grid)), float)
    step = 2.0 * max_turn / (steps - 1)
    # strictly better only: where Psi is flat (a door the task demonstrations never show) the goal stays at
    # the sampled angle, not at the grid's first angle 0.2 rad short of it
    best = grid[int(np.argmax(s))] if s.max() > s[-1] else angle
    fine = best + np.linspace(-step, step, steps)
    s2 = np.asarray(score(state, obj, arc_poses(X_start, pivot, axis, fine)), float)
    a, psi = (fine[int(np.argmax(s2))], float(s2.max())) if s2.max() > s.max() else (best, float(s.max()))
    M = arc_poses(X_start, pivot, axis, np.array([a]))[0]
    return RigidTransform(RotationMatrix(M[:3, :3]), M[:3, 3]), psi
