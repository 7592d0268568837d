"""Re-planning time, measured alone: every re-plan a closed-loop evaluation made, planned again from the
state it recorded.

An evaluation's rows keep each re-plan's observed state, the robot's joints and its place in the loop, so
the re-plan can be repeated exactly (``ScenarioReplanner`` with the trial's planning seed) on a quiet
machine, away from the simulations that ran beside it. Prints per re-plan the trial, the deviation, the
seconds and whether the steps are the ones the evaluation got (they must be: the budgets count attempts),
then median, p90 and max.

    python benchmarks/bench_replan.py OUT_CLOSED [--limit N]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tai_drake.improvise import ScenarioReplanner  # noqa: E402
from tai_drake.learning.learned import LearnedTask  # noqa: E402
from tai_drake.planning.plan import state_from_json  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path, help="a closed-loop evaluation's output directory")
    p.add_argument("--limit", type=int, default=None, help="at most this many re-plans")
    args = p.parse_args()
    run = json.loads((args.out / "run.json").read_text())
    scenario = load_scenario(run["scenario_file"])
    world = PlanningWorld(scenario)
    learned = LearnedTask.load(args.out / "model.json")
    rows = [json.loads(line) for line in (args.out / "trials.jsonl").read_text().splitlines() if line]
    times, same = [], 0
    for row in sorted(rows, key=lambda r: r["index"]):
        replans = ((row.get("execution") or {}).get("closed_loop") or {}).get("replans", [])
        for k, r in enumerate(replans):
            if r["outcome"] not in ("new plan", "no plan") or (args.limit and len(times) >= args.limit):
                continue
            planner = ScenarioReplanner(scenario, world, learned, row["planning_seed"])
            observed = state_from_json(r["observed"])
            t = time.perf_counter()
            plan = planner.plan(planner.problem(observed, np.array(r["q_robot"])), k)
            times.append(time.perf_counter() - t)
            steps = [f"{s.action}/{s.template}" for s in plan.steps]
            same += steps == r["steps"]
            print(f"trial {row['index']:2d} re-plan {k}: {r['deviation']['summary']:45s} {times[-1]:6.2f} s "
                  f"{', '.join(steps) or 'no plan'}{'' if steps == r['steps'] else '  (the evaluation got ' + str(r['steps']) + ')'}",
                  flush=True)
    if times:
        print(f"{len(times)} re-plans: median {np.median(times):.2f} s, p90 {np.percentile(times, 90):.2f} s, "
              f"max {max(times):.2f} s; the same steps as in the evaluation: {same}/{len(times)}")


if __name__ == "__main__":
    main()
