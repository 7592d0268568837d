"""Do the closed form and Drake's multi-seed program agree on the lazy check's grasp and place questions?

    python benchmarks/bench_ik_agreement.py [--tasks task1_box_lid ...] [--trials 3] [--seed 2]

For each task, the start states of evaluation trials 0..N-1 are planned (closed form, as ``evaluate`` plans
them) and every reachability question the lazy goal check asks is recorded: the grasp of an object in the
parent state, the place with it held in the child state. Each question is then answered again by both
solvers (``Kinematics(world, solver=...)``) from the same world state. Prints per task and kind the table
(both / Drake only / closed form only / neither), the share of Drake's feasible answers the closed form also
finds, and the median time per question of each.
"""

from __future__ import annotations

import argparse
import os
import time
from contextlib import contextmanager

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

import numpy as np  # noqa: E402

from tai_drake.evaluation.sampling import draw_trial_start, planning_seed  # noqa: E402
from tai_drake.improvise import improvise, make_problem  # noqa: E402
from tai_drake.learning.pipeline import learn_or_load  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.kinematics import Kinematics  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402


def record_questions(scenario, world, learned, seed: int, index: int) -> list[dict]:
    """Every ``reachable`` call of one closed-form search's lazy checks, with the world it was asked in."""
    start = draw_trial_start(scenario, world, seed, index)
    problem = make_problem(scenario, learned, world, start)
    held: list[tuple[str, str]] = []
    carrying = world.carrying

    @contextmanager
    def tracked(name, side=None):
        held.append((name, side))
        try:
            with carrying(name, side):
                yield
        finally:
            held.pop()

    world.carrying = tracked
    questions: list[dict] = []
    reachable = problem.kin.reachable
    in_check = [False]
    check = problem.check_goal

    def checked(*a, **kw):
        in_check[0] = True
        try:
            return check(*a, **kw)
        finally:
            in_check[0] = False

    def asked(X_WG, **kw):
        if in_check[0]:
            questions.append({"X": X_WG, "kw": dict(kw), "state": world.current_state(),
                              "q": world.robot_positions(), "held": list(held),
                              "kind": "place" if kw.get("carried") is not None else "grasp"})
        return reachable(X_WG, **kw)

    problem.check_goal, problem.kin.reachable = checked, asked
    try:
        improvise(scenario, world, learned, start, seed=planning_seed(seed, index), problem=problem)
    finally:
        del world.carrying
    return questions


def answer(kin: Kinematics, world, question: dict) -> tuple[bool, float]:
    world.set_robot_positions(question["q"])
    world.set_state(question["state"], robot_base=False)
    kw = dict(question["kw"])
    kw["rng"] = np.random.default_rng(0)  # as the lazy check asks it (a fresh generator per question)

    @contextmanager
    def held():
        if question["held"]:
            name, side = question["held"][-1]
            with world.carrying(name, side):
                yield
        else:
            yield

    with held():
        t = time.perf_counter()
        ok = kin.reachable(question["X"], **kw).success
        return ok, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", nargs="*", default=["task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet"])
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--seed", type=int, default=2)
    args = ap.parse_args()
    total = {"drake": 0, "both": 0}
    for task in args.tasks:
        scenario = load_scenario(f"scenarios/{task}.yaml")
        world = PlanningWorld(scenario)
        learned, _ = learn_or_load(scenario, world)
        solvers = {ik: Kinematics(world, scenario.planner.arm, solver=ik) for ik in ("drake", "closed_form")}
        rows: dict[str, dict[str, int]] = {}
        times: dict[str, list[float]] = {"drake": [], "closed_form": []}
        for i in range(args.trials):
            for q in record_questions(scenario, world, learned, args.seed, i):
                (d_ok, d_t), (c_ok, c_t) = (answer(solvers[ik], world, q) for ik in ("drake", "closed_form"))
                times["drake"].append(d_t)
                times["closed_form"].append(c_t)
                cell = "both" if d_ok and c_ok else "drake only" if d_ok else "closed form only" if c_ok else "neither"
                rows.setdefault(q["kind"], {}).setdefault(cell, 0)
                rows[q["kind"]][cell] += 1
            print(f"{task}: trial {i} recorded and answered", flush=True)
        print(f"{task} ({args.trials} trials, seed {args.seed}): median per question drake "
              f"{1e3 * np.median(times['drake']):.1f} ms, closed form {1e3 * np.median(times['closed_form']):.1f} ms")
        for kind, cells in rows.items():
            d = cells.get("both", 0) + cells.get("drake only", 0)
            total["drake"] += d
            total["both"] += cells.get("both", 0)
            share = f"{cells.get('both', 0) / d:.1%}" if d else "-"
            print(f"  {kind:5s}: " + ", ".join(f"{k} {cells.get(k, 0)}" for k in
                                             ("both", "drake only", "closed form only", "neither"))
                  + f"; of Drake's feasible the closed form finds {share}", flush=True)
    if total["drake"]:
        print(f"all tasks: the closed form finds {total['both']} of Drake's {total['drake']} feasible answers "
              f"({total['both'] / total['drake']:.1%})")


if __name__ == "__main__":
    main()
