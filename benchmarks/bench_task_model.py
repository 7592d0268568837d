"""Throughput of the task model on a task-2-like 5-object scene (table, cabinet, door, cereal, bowl).

Prints: fit time; Psi evaluations per second through ``score_many`` (States in) and ``score_matrices`` (pose stacks
in); goal-sampling calls per second (one action, one template, S = 30) and full node expansions per second (every
action x every template, the paper's expansion of one action-selection node).

    python benchmarks/bench_task_model.py [--states 20000] [--expansions 200]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation

from tai_drake.learning.intention import stack_states
from tai_drake.learning.task_model import TaskModel
from tai_drake.learning.templates import ActionExample
from tai_drake.poses import planar
from tai_drake.state import State

HINGE = RigidTransform([-0.25, 0.0, 0.0])


def _jitter(X: RigidTransform, rng, t=0.003, r_deg=1.0) -> RigidTransform:
    R = Rotation.from_rotvec(np.deg2rad(r_deg) * rng.standard_normal(3) / np.sqrt(3)).as_matrix()
    return RigidTransform(RotationMatrix(X.rotation().matrix() @ R), X.translation() + t * rng.standard_normal(3))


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


def demonstrations(n: int, rng):
    starts, finals, examples = [], [], []
    for _ in range(n):
        s0 = start_state(rng)
        opening = HINGE @ RigidTransform(RotationMatrix.MakeZRotation(np.deg2rad(rng.uniform(85, 95)))) @ HINGE.inverse()
        s1 = s0.with_object("door", _jitter(s0.pose("door") @ opening, rng))
        s2 = s1.with_object("cereal", _jitter(s1.pose("bowl") @ planar(0.0, 0.18, 0.3, 0.08), rng))
        starts.append(s0)
        finals.append(s2)
        examples += [ActionExample("door", s0, s1), ActionExample("cereal", s1, s2)]
    return starts, finals, examples


def random_states(n: int, like: State, rng) -> list[State]:
    out = []
    for _ in range(n):
        objs = dict(like.objects)
        for name in ("door", "cereal"):
            objs[name] = like.pose("table") @ planar(*rng.uniform(-0.5, 0.5, 2), rng.uniform(-np.pi, np.pi), 0.8)
        out.append(State(objs))
    return out


def _rate(fn, reps: int) -> float:
    fn()  # warm-up
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return reps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=20000)
    ap.add_argument("--expansions", type=int, default=200)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    starts, finals, examples = demonstrations(5, rng)

    t0 = time.perf_counter()
    model = TaskModel().fit(finals, examples, starts, rng=np.random.default_rng(1))
    t_fit = time.perf_counter() - t0
    n_rel = len(model.intention.relations_)
    print(f"fit: {t_fit * 1e3:.1f} ms  (5 demos, {n_rel} relations, {len(examples)} action examples)")

    states = random_states(args.states, starts[0], rng)
    t0 = time.perf_counter()
    model.score_many(states)
    dt = time.perf_counter() - t0
    print(f"score_many:     {args.states / dt:12,.0f} states/s  ({args.states} States, incl. pose stacking)")
    T = stack_states(states, model.intention.names_)
    t0 = time.perf_counter()
    model.intention.score_matrices(T)
    dt = time.perf_counter() - t0
    print(f"score_matrices: {args.states / dt:12,.0f} states/s  (pre-stacked (M, 5, 4, 4) poses)")
    print(f"score (one):    {_rate(lambda: model.score(states[0]), 2000):12,.0f} calls/s")

    g_rng = np.random.default_rng(2)
    s0 = starts[0]
    calls = _rate(lambda: model.sample_goals(s0, "cereal", "bowl", rng=g_rng), args.expansions)
    print(f"sample_goals:   {calls:12,.0f} calls/s  (one action x template, S = 30)")

    pairs = [(a, t) for a in model.actions for t in model.templates(a)]

    def expand():
        return sum(len(model.sample_goals(s0, a, t, rng=g_rng)) for a, t in pairs)

    n_goals = expand()
    rate = _rate(expand, max(1, args.expansions // len(pairs)))
    print(f"node expansion: {rate:12,.1f} expansions/s ({len(pairs)} action-template pairs, {n_goals} goals each)")


if __name__ == "__main__":
    main()
