"""Does ``--time-budget`` hold? Planning wall time against the cap, per task, over evaluation start states.

    python benchmarks/bench_time_cap.py [--tasks task1_box_lid ...] [--trials 3] [--seed 2] [--caps 1 2 4 8]

For each task and each start state of evaluation trials 0..N-1, plans once without a cap (the budgets that
count iterations and retrieval attempts alone) and once per cap, with the shipped (or cached) model. Prints
per cap the largest and the median ratio of planning time to the cap, where the cap cut (search,
retrieval, realisation) and how often the capped plan is still the uncapped one. The cap is to hold
within 10% (ratio <= 1.1).
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

import numpy as np  # noqa: E402

from tai_drake.evaluation.sampling import draw_trial_start, planning_seed  # noqa: E402
from tai_drake.improvise import improvise  # noqa: E402
from tai_drake.learning.pipeline import learn_or_load  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402

TASKS = ("task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet")


def _plan(scenario, world, learned, start, seed, cap):
    t = time.perf_counter()
    out = improvise(scenario, world, learned, start, seed=seed, time_budget=cap)
    wall = time.perf_counter() - t
    doc = json.dumps(out.plan.to_dict(), sort_keys=True)
    return wall, out.time_cap_cut, doc, out.plan


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=list(TASKS))
    p.add_argument("--trials", type=int, default=3)
    p.add_argument("--seed", type=int, default=2)
    p.add_argument("--caps", type=float, nargs="+", default=[1.0, 2.0, 4.0, 8.0])
    a = p.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    print(f"bench_time_cap: seed {a.seed}, trials 0..{a.trials - 1}, caps {a.caps} s")
    worst = 0.0
    for task in a.tasks:
        scenario = load_scenario(os.path.join(root, "scenarios", f"{task}.yaml"))
        world = PlanningWorld(scenario)
        learned, _ = learn_or_load(scenario, world, rng=np.random.default_rng(a.seed))
        rows = {c: [] for c in a.caps}
        free_times = []
        for i in range(a.trials):
            start = draw_trial_start(scenario, world, a.seed, i)
            seed = planning_seed(a.seed, i)
            free_wall, _, free_doc, free_plan = _plan(scenario, world, learned, start, seed, None)
            again_wall, _, again_doc, _ = _plan(scenario, world, learned, start, seed, None)
            free_times.append(free_wall)
            print(f"  {task} trial {i}: uncapped {free_wall:.2f} s and {again_wall:.2f} s, "
                  f"{len(free_plan.steps)} steps, {'complete' if free_plan.complete else 'incomplete'}, "
                  f"same plan twice: {free_doc == again_doc}")
            for cap in a.caps:
                wall, cut, doc, plan = _plan(scenario, world, learned, start, seed, cap)
                rows[cap].append((wall / cap, cut, doc == free_doc))
                print(f"    cap {cap:g} s: {wall:.2f} s ({wall / cap:.2f} of the cap), "
                      f"cut {'+'.join(cut) or '-'}, {len(plan.steps)} steps, same as uncapped: {doc == free_doc}")
        print(f"{task}: uncapped median {np.median(free_times):.2f} s")
        print("  | cap (s) | max time/cap | median time/cap | cut | same plan as uncapped |")
        print("  |---:|---:|---:|---:|---:|")
        for cap, r in rows.items():
            ratios = [x[0] for x in r]
            worst = max(worst, max(ratios))
            print(f"  | {cap:g} | {max(ratios):.3f} | {np.median(ratios):.3f} | {sum(bool(x[1]) for x in r)}/{len(r)}"
                  f" | {sum(x[2] for x in r)}/{len(r)} |")
    print(f"largest planning time / cap over all runs: {worst:.3f} (target <= 1.1)")
    return 0 if worst <= 1.1 else 1


if __name__ == "__main__":
    raise SystemExit(main())
