"""Time to adapt one demonstration to the PR2: grasp candidates, programs (SCP / SNOPT) and node checks.

Run: ``python benchmarks/bench_adaptation.py [--repeats 5] [--snopt]``. Uses the synthetic demonstrations of
``tests/test_adaptation.py`` (Task-1 small box pick-and-place with sampled placements, Task-2 cabinet door).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import test_adaptation as ta  # noqa: E402

from tai_drake.learning.adaptation import AdaptationConfig, adapt_action, adapted_follow_error  # noqa: E402
from tai_drake.learning.grasps import grasp_candidates  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--snopt", action="store_true", help="also time the full NLP with SNOPT (slow)")
    args = ap.parse_args()
    s1 = load_scenario(ROOT / "scenarios/task1_box_lid.yaml")
    s2 = load_scenario(ROOT / "scenarios/task2_cabinet_cereal.yaml")
    w1, w2 = PlanningWorld(s1), PlanningWorld(s2)
    for name, world, obj in (("small_box", w1, "small_box"), ("cabinet_door", w2, "cabinet_door")):
        t0 = time.perf_counter()
        grasp_candidates(world, obj)
        print(f"{name:13s} grasp candidates: {time.perf_counter() - t0:.3f} s")
    solvers = ["scp"] + (["snopt"] if args.snopt else [])
    for solver in solvers:
        cfg = AdaptationConfig(solver=solver)
        for name in ("small_box", "cabinet_door"):
            rows = []
            for k in range(args.repeats):
                rng = np.random.default_rng(100 + k)
                if name == "small_box":
                    world, action = w1, ta.small_box_demo(s1, rng, sample_placement=True, yaw_jitter_deg=10)
                else:
                    world, action = w2, ta.door_demo(s2, rng, angle_deg=rng.uniform(70, 95))
                t0 = time.perf_counter()
                res = adapt_action(world, action, config=cfg)
                dt = time.perf_counter() - t0
                err = adapted_follow_error(action, res)
                rows.append((dt, res.feasible_share, res.rounds, float(np.median(np.concatenate(list(err.values()))))))
            a = np.array(rows)
            n_nodes = sum(len(p) for p in res.phases.values())
            print(f"{solver:5s} {name:13s} adapt (incl. candidates, {n_nodes} node slots): median {np.median(a[:, 0]):.2f} s "
                  f"(min {a[:, 0].min():.2f}, max {a[:, 0].max():.2f}); feasible share mean {a[:, 1].mean():.3f} "
                  f"(min {a[:, 1].min():.3f}); rounds mean {a[:, 2].mean():.1f}; follow error median "
                  f"{1000 * np.median(a[:, 3]):.1f} mm")


if __name__ == "__main__":
    main()
