"""Does ``--time-budget`` hold? Planning wall time against the cap, per task, over evaluation start states.

    python benchmarks/bench_time_cap.py [--tasks task1_box_lid ...] [--trials 3] [--seed 2] [--caps 1 2 4 8]

For each task and each start state of evaluation trials 0..N-1, plans once without a cap (the budgets that
count iterations and retrieval attempts alone) and once per cap, with the shipped (or cached) model. Prints
per cap the largest and the median ratio of planning time (``timings.plan_s``: search and retrieval, not
building the problem or judging the result) to the cap, where the cap cut (search,
retrieval, realisation) and how often the capped plan is still the uncapped one. The cap is to hold
within 10%, or 0.2 s for caps under 2 s (one search iteration or base-path search is not interrupted).
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

import numpy as np  # noqa: E402

from tai_drake.evaluation.sampling import draw_trial_start, planning_seed  # noqa: E402
from tai_drake.improvise import improvise  # noqa: E402
from tai_drake.learning.pipeline import learn_or_load  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402

TASKS = ("task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet")


def _plan(scenario, world, learned, start, seed, cap):
    out = improvise(scenario, world, learned, start, seed=seed, time_budget=cap)
    wall = out.timings["plan_s"]  # the search and retrieval the cap bounds (result.json's timings.plan_s)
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
    worst = 0.0  # the largest overshoot beyond the allowance, in s
    for task in a.tasks:
        scenario = load_scenario(os.path.join(root, "scenarios", f"{task}.yaml"))
        world = PlanningWorld(scenario)
        learned, _ = learn_or_load(scenario, world)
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
                worst = max(worst, wall - max(1.1 * cap, cap + 0.2))
                print(f"    cap {cap:g} s: {wall:.2f} s ({wall / cap:.2f} of the cap), "
                      f"cut {'+'.join(cut) or '-'}, {len(plan.steps)} steps, same as uncapped: {doc == free_doc}")
        print(f"{task}: uncapped median {np.median(free_times):.2f} s")
        print("  | cap (s) | max time/cap | median time/cap | cut | same plan as uncapped |")
        print("  |---:|---:|---:|---:|---:|")
        for cap, r in rows.items():
            ratios = [x[0] for x in r]
            print(f"  | {cap:g} | {max(ratios):.3f} | {np.median(ratios):.3f} | {sum(bool(x[1]) for x in r)}/{len(r)}"
                  f" | {sum(x[2] for x in r)}/{len(r)} |")
    verdict = "every run within it" if worst <= 0 else f"{worst:.3f} s beyond it at worst"
    print(f"allowance: 10% of the cap, or 0.2 s under 2 s caps: {verdict}")
    return 0 if worst <= 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
