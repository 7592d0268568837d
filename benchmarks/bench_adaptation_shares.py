"""Feasible share of every shipped demonstration's adaptation to the PR2, with why failing nodes fail.

For each scenario: build the ``PlanningWorld``, load and segment every shipped action demonstration (as
``learning.pipeline.learn_task`` does), adapt every action (by default like the learner: the first
demonstration of an action chooses the robot grasp among all candidates, the others reuse it) and print per
action and demonstration the feasible share, the solve time, the rounds, the grasp, the follow error, the
grasp-constraint error during manipulation and a histogram of the failing nodes' (phase, reason).

Run: ``python benchmarks/bench_adaptation_shares.py [--task task2] [--object cereal] [--demo 0]
[--independent] [--nodes]``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tai_drake.demos.format import load_demonstration  # noqa: E402
from tai_drake.demos.segmentation import segment_demonstration  # noqa: E402
from tai_drake.learning.adaptation import adapt_action, adapted_follow_error  # noqa: E402
from tai_drake.learning.adaptation.graph import interp_poses  # noqa: E402
from tai_drake.learning.grasps import grasp_candidates  # noqa: E402
from tai_drake.learning.pipeline import learning_inputs  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.kinematics import Kinematics  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet")


def _grasp_error(action, adapted) -> float:
    man = adapted.phases["manipulate"]
    ph = action.phases["manipulate"]
    expected = interp_poses(ph.times, ph.object, man.times) @ adapted.X_OG
    return float(np.max(np.linalg.norm(man.positions - expected[:, :3, 3], axis=1)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--task", default="", help="only scenarios whose name contains this (e.g. task2)")
    ap.add_argument("--object", default="", help="only this action (object name)")
    ap.add_argument("--demo", type=int, default=None, help="only the k-th demonstration of each action")
    ap.add_argument("--independent", action="store_true",
                    help="every demonstration chooses its own grasp (default: the learner's shared grasp)")
    ap.add_argument("--nodes", action="store_true", help="print every failing node")
    ap.add_argument("--verbose", action="store_true", help="log every round of the adaptation")
    args = ap.parse_args()
    if args.verbose:
        logging.basicConfig(format="      %(message)s")
        logging.getLogger("tai_drake.learning.adaptation").setLevel(logging.DEBUG)
    table: list[tuple[str, str, list[float], float, float]] = []
    for task in SCENARIOS:
        if args.task not in task:
            continue
        scenario = load_scenario(ROOT / "scenarios" / f"{task}.yaml")
        world = PlanningWorld(scenario)
        kin = Kinematics(world)
        files = learning_inputs(scenario).action_files
        examples = []
        for f in files:
            demo, _ = load_demonstration(f)
            examples += [(f.name, a) for a in segment_demonstration(demo).actions]
        objects = sorted({a.object for _, a in examples}, key=[a.object for _, a in examples].index)
        print(f"== {task}: {len(files)} action demonstration files, actions {objects}")
        for obj in objects:
            if args.object and obj != args.object:
                continue
            demos = [(n, a) for n, a in examples if a.object == obj]
            cands = grasp_candidates(world, obj)
            chosen = None
            shares, t_total, cpu_total = [], 0.0, 0.0
            for k, (name, action) in enumerate(demos):
                if args.demo is not None and k != args.demo:
                    continue
                t0, c0 = time.perf_counter(), time.process_time()
                res = adapt_action(world, action, candidates=cands if chosen is None else [chosen],
                                   kinematics=kin)
                dt = time.perf_counter() - t0
                t_total += dt
                cpu_total += time.process_time() - c0
                if chosen is None and not args.independent:
                    chosen = min(cands, key=lambda c: float(np.abs(c.matrix() - res.X_OG).max()))
                shares.append(res.feasible_share)
                err = adapted_follow_error(action, res)
                free = np.concatenate([err["reach"][:-1], err["release"][1:]])
                bad = [r for r in res.node_reports if not r.feasible]
                hist = Counter((r.phase, r.failure.label if r.failure else r.reason) for r in bad)
                print(f"  {obj:13s} {name:28s} share {res.feasible_share:.3f} ({len(bad):2d}/"
                      f"{len(res.node_reports)} fail)  {dt:5.1f} s  rounds {res.rounds}  torso {res.torso:.3f}  "
                      f"grasp approach {np.round(res.X_OG[:3, 0], 2)} at {np.round(res.X_OG[:3, 3], 3)} "
                      f"d {res.grasp_distance:.3f}  "
                      f"follow median {1000 * np.median(free):.0f} mm max {1000 * np.max(free):.0f} mm  "
                      f"grasp err {1000 * _grasp_error(action, res):.2f} mm")
                for (phase, reason), n in hist.most_common():
                    print(f"      {n:3d} x {phase:10s} {reason}")
                if args.nodes:
                    for r in bad:
                        print(f"        {r.phase:10s} {r.index:3d} t={r.time:6.2f} {r.reason}")
            table.append((task, obj, shares, t_total, cpu_total))
    print("\n== summary (share per demonstration; mean; min; adaptation time of the action: wall, CPU -- on a shared "
          "machine compare CPU)")
    for task, obj, shares, t, cpu in table:
        s = " ".join(f"{x:.2f}" for x in shares)
        print(f"  {task:22s} {obj:13s} [{s}] mean {np.mean(shares):.3f} min {np.min(shares):.3f}  {t:6.1f} s  "
              f"cpu {cpu:6.1f} s")


if __name__ == "__main__":
    main()
