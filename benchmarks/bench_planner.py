"""Planning time per task from its initial state at the scenario's default budget.

    python benchmarks/bench_planner.py [--tasks task1_box_lid task2_cabinet_cereal task3_door_cabinet]

Prints the search, plan-retrieval and feasibility times, the IK and collision query counts, and the share
of planning time spent inside Drake queries (SceneGraph queries and IK solves).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

import numpy as np  # noqa: E402

from tai_drake.improvise import improvise  # noqa: E402
from tai_drake.learning.pipeline import learn_or_load  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", nargs="*", default=["task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    for task in args.tasks:
        scenario = load_scenario(f"scenarios/{task}.yaml")
        world = PlanningWorld(scenario)
        t = time.perf_counter()
        learned, cached = learn_or_load(scenario, world, rng=np.random.default_rng(0))
        t_learn = time.perf_counter() - t
        world.counts.__init__()
        out = improvise(scenario, world, learned, scenario.initial(), seed=args.seed)
        plan = out.plan
        st = plan.stats
        c = world.counts
        pc = out.problem.counts
        total = out.timings["plan_s"]
        print(f"{task}: {len(plan.steps)} steps {[s.action for s in plan.steps]} complete={plan.complete} "
              f"Psi {plan.psi_start:.3f}->{plan.psi_final:.3f}")
        print(f"  learning {t_learn:.1f} s ({'cache' if cached else 'fresh'}); planning {total:.1f} s: "
              f"search {sum(v for k, v in st['time_s'].items() if k != 'retrieve'):.1f} s, "
              f"retrieval+realisation {st['time_s'].get('retrieve', 0.0):.1f} s; "
              f"lazy checks {pc.time_check_s:.1f} s, step realisation {pc.time_realize_s:.1f} s")
        print(f"  iterations {st['iterations']}, nodes {st['nodes_by_kind']}, check_goal {pc.check_goal}, "
              f"realize_step {pc.realize}, retrievals {st['retrievals']}")
        print(f"  queries: {c.collision} collision, {c.distance} distance, {c.ik} IK; inside Drake: "
              f"SceneGraph {c.query_s:.1f} s, IK {c.ik_s:.1f} s ({100 * min(1.0, (c.query_s + c.ik_s) / total):.0f}% "
              f"of planning, overlapping)")


if __name__ == "__main__":
    main()
