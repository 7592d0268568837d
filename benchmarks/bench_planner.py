"""Planning time per stage with Drake's IK program and with the closed form, side by side, in one process.

    python benchmarks/bench_planner.py [--tasks task1_box_lid ...] [--trials 3] [--seed 2] [--eager-goals]
                                       [--tracking]

For each task, the start states of evaluation trials 0..N-1 (``python -m tai_drake.evaluate ... --seed S``)
are planned with ``planner.ik: drake`` and ``planner.ik: closed_form``, alternately (so that a change in the
machine's load hits both alike), with the shipped (or cached) learned model. Prints per trial the outcome
and the planning time, then per stage and per kind of query the median seconds of each solver and their
ratio. ``--eager-goals`` sharpens every sampled goal when it is sampled (the search before lazy goals).
``--tracking`` compares instead, both with the closed form, tracking waypoint by waypoint (``newton``) with
solving each tool path whole (``closed_form``, ``ProblemConfig.tracking``).
"""

from __future__ import annotations

import argparse
import dataclasses
import os

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

import numpy as np  # noqa: E402

from tai_drake.evaluation.sampling import draw_trial_start, planning_seed  # noqa: E402
from tai_drake.improvise import improvise, make_problem  # noqa: E402
from tai_drake.learning.pipeline import learn_or_load  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402


def plan_trial(scenario, world, learned, seed: int, index: int, ik: str, eager: bool, tracking: str = "newton"
               ) -> dict:
    s = dataclasses.replace(scenario, planner=dataclasses.replace(scenario.planner, ik=ik))
    start = draw_trial_start(s, world, seed, index)
    problem = make_problem(s, learned, world, start)
    problem.config = dataclasses.replace(problem.config, tracking=tracking,
                                         goals=dataclasses.replace(problem.config.goals, lazy_goals=not eager))
    problem.kin.tracking = tracking
    world.counts.__init__()
    out = improvise(s, world, learned, start, seed=planning_seed(seed, index), problem=problem)
    ok = bool(out.plan.complete and all(out.success_relations.values()))
    return {"ok": ok, "plan_s": out.timings["plan_s"], **out.profile(world)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", nargs="*", default=["task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet"])
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--eager-goals", action="store_true")
    ap.add_argument("--tracking", action="store_true", help="compare newton with closed-form path tracking")
    args = ap.parse_args()
    # (label, ik, tracking): the baseline first
    runs_of = ([("newton", "closed_form", "newton"), ("closed_form", "closed_form", "closed_form")] if args.tracking
               else [("drake", "drake", "newton"), ("closed_form", "closed_form", "newton")])
    labels = tuple(label for label, _, _ in runs_of)
    for task in args.tasks:
        scenario = load_scenario(f"scenarios/{task}.yaml")
        world = PlanningWorld(scenario)
        learned, _ = learn_or_load(scenario, world)
        runs: dict[str, list[dict]] = {label: [] for label in labels}
        for i in range(args.trials):
            line = []
            for label, ik, tracking in (runs_of if i % 2 == 0 else runs_of[::-1]):
                r = plan_trial(scenario, world, learned, args.seed, i, ik, args.eager_goals, tracking)
                runs[label].append(r)
                line.append(f"{label} {'ok' if r['ok'] else 'NOT ok'} {r['plan_s']:.1f} s")
            print(f"{task} trial {i}: " + ", ".join(sorted(line)), flush=True)
        a, b = labels
        print(f"{task}: median seconds over {args.trials} trials ({a} / {b} = ratio)")
        for group, label in (("stages", "stage"), ("queries", "query")):
            for name in runs[a][0][group]:
                d = float(np.median([r[group][name]["s"] for r in runs[a]]))
                c = float(np.median([r[group][name]["s"] for r in runs[b]]))
                n_d = int(np.median([r[group][name]["n"] for r in runs[a]]))
                n_c = int(np.median([r[group][name]["n"] for r in runs[b]]))
                ratio = f"{d / c:6.1f}x" if c > 1e-3 else "     -"
                print(f"  {label:6s} {name:15s} {d:8.2f} s ({n_d:6d}) / {c:8.2f} s ({n_c:6d})  {ratio}")
        d = float(np.median([r["plan_s"] for r in runs[a]]))
        c = float(np.median([r["plan_s"] for r in runs[b]]))
        ok_d, ok_c = (sum(r["ok"] for r in runs[label]) for label in labels)
        print(f"  planning {d:.2f} s / {c:.2f} s = {d / c:.1f}x; planned successes {ok_d} / {ok_c} of {args.trials}",
              flush=True)


if __name__ == "__main__":
    main()
