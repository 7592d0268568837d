"""RRT-Connect in a robot's joint space, for the few moves no straight or hand-guided path gets out of.

An arm that held a door's handle round its free edge is wrapped round the door when it lets go: every
straight joint path back to the carry configuration swings the upper arm through the slab. A bidirectional
rapidly-exploring random tree (Kuffner & LaValle, ICRA 2000) finds the way round; random shortcuts then
straighten it. Drake's Python API ships no sampling-based planner, so this is the small one we need: it
knows nothing of robots, only a configuration check and box limits.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RrtConfig:
    """Budgets of the joint-space RRT-Connect (step, goal bias, iterations)."""
    step: float = 0.3  # largest joint-space extension per tree step (rad, infinity norm)
    resolution: float = 0.03  # edges are checked at this joint-space spacing (rad, infinity norm)
    max_iterations: int = 1500  # tree extensions per tree before giving up
    goal_bias: float = 0.1  # share of samples that are the other tree's root
    shortcut_rounds: int = 60


@dataclass
class RrtResult:
    """A joint path (or none) and how much searching it took."""
    path: np.ndarray | None  # (N, n) waypoints from start to goal, or None
    iterations: int
    checks: int


def _segment_free(is_free: Callable[[np.ndarray], bool], qa: np.ndarray, qb: np.ndarray, resolution: float,
                  counter: list[int]) -> bool:
    n = max(1, int(np.ceil(np.max(np.abs(qb - qa)) / resolution)))
    for k in range(1, n + 1):
        counter[0] += 1
        if not is_free(qa + (k / n) * (qb - qa)):
            return False
    return True


class _Tree:
    def __init__(self, root: np.ndarray):
        self.q = [root]
        self.parent = [-1]

    def nearest(self, q: np.ndarray) -> int:
        return int(np.argmin(np.max(np.abs(np.asarray(self.q) - q), axis=1)))

    def add(self, q: np.ndarray, parent: int) -> int:
        self.q.append(q)
        self.parent.append(parent)
        return len(self.q) - 1

    def branch(self, i: int) -> list[np.ndarray]:
        out = []
        while i >= 0:
            out.append(self.q[i])
            i = self.parent[i]
        return out  # from node i to the root


def rrt_connect(is_free: Callable[[np.ndarray], bool], q_start: np.ndarray, q_goal: np.ndarray,
                lower: np.ndarray, upper: np.ndarray, rng: np.random.Generator,
                config: RrtConfig | None = None) -> RrtResult:
    """A collision-free joint path from ``q_start`` to ``q_goal`` (both assumed free), or ``path=None``.

    ``is_free(q)`` judges one configuration; edges are checked every ``config.resolution``. Samples are
    drawn uniformly in ``[lower, upper]`` from ``rng``, so the result is reproducible from its seed.
    """
    cfg = config or RrtConfig()
    q_start, q_goal = np.asarray(q_start, float), np.asarray(q_goal, float)
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    counter = [0]
    if _segment_free(is_free, q_start, q_goal, cfg.resolution, counter):
        return RrtResult(np.array([q_start, q_goal]), 0, counter[0])
    trees = (_Tree(q_start), _Tree(q_goal))
    for it in range(1, cfg.max_iterations + 1):
        a, b = trees if it % 2 else trees[::-1]
        target = b.q[0] if rng.random() < cfg.goal_bias else rng.uniform(lower, upper)
        new = _extend(a, target, is_free, cfg, counter)
        if new is None:
            continue
        # connect: grow the other tree toward the new node until it gets there or is blocked
        q_new = a.q[new]
        while True:
            j = _extend(b, q_new, is_free, cfg, counter)
            if j is None:
                break
            if np.max(np.abs(b.q[j] - q_new)) < 1e-9:
                half_a, half_b = a.branch(new)[::-1], b.branch(j)[1:]
                path = half_a + half_b
                if a is not trees[0]:
                    path = path[::-1]
                smooth = shortcut(np.array(path), is_free, rng, cfg, counter)
                return RrtResult(smooth, it, counter[0])
    return RrtResult(None, cfg.max_iterations, counter[0])


def _extend(tree: _Tree, target: np.ndarray, is_free, cfg: RrtConfig, counter: list[int]) -> int | None:
    i = tree.nearest(target)
    q_near = tree.q[i]
    d = target - q_near
    span = float(np.max(np.abs(d)))
    if span < 1e-9:
        return i
    q_new = target if span <= cfg.step else q_near + d * (cfg.step / span)
    if not _segment_free(is_free, q_near, q_new, cfg.resolution, counter):
        return None
    return tree.add(q_new, i)


def shortcut(path: np.ndarray, is_free: Callable[[np.ndarray], bool], rng: np.random.Generator,
             config: RrtConfig | None = None, counter: list[int] | None = None) -> np.ndarray:
    """Random shortcuts: two points on the path joined straight wherever that edge is free."""
    cfg = config or RrtConfig()
    counter = counter if counter is not None else [0]
    path = [np.asarray(q, float) for q in path]
    for _ in range(cfg.shortcut_rounds):
        if len(path) < 3:
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i < 2:
            continue
        if _segment_free(is_free, path[i], path[j], cfg.resolution, counter):
            path = path[:i + 1] + path[j:]
    return np.array(path)


def densify(path: np.ndarray, resolution: float) -> np.ndarray:
    """The path's waypoints after its start, with straight pieces cut to at most ``resolution`` apart."""
    out = []
    for qa, qb in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(np.ceil(np.max(np.abs(qb - qa)) / resolution)))
        out.extend(qa + (k / n) * (qb - qa) for k in range(1, n + 1))
    return np.array(out)
