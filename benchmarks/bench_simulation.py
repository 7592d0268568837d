"""Real-time factor of the Task 1 pick-and-place (small_box moved 15 cm) in the SAP simulation.

Builds the plan with the planning world's IK (the same plan as ``tests/test_simulation.py``), then times the
simulation world build and ``execute`` (without Meshcat). Prints simulated time, wall time, real-time factor,
the box's final error and the worst arm tracking error.

    python benchmarks/bench_simulation.py [--repeats 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_simulation import pick_and_place_plan  # noqa: E402

from tai_drake.execution.simulate import execute  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402
from tai_drake.world.simulation_world import build_simulation  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    scenario = load_scenario(ROOT / "scenarios" / "task1_box_lid.yaml")
    world = PlanningWorld(scenario)
    t = time.perf_counter()
    plan = pick_and_place_plan(world)
    print(f"plan (IK + tracking): {time.perf_counter() - t:.2f} s, trajectory {plan.trajectory.duration:.1f} s, "
          f"{len(plan.trajectory)} knots")
    cfg = scenario.simulation.plant_config
    print(f"plant: time_step {cfg.time_step} s, {cfg.discrete_contact_approximation}, {cfg.contact_model}")
    for i in range(args.repeats):
        t = time.perf_counter()
        sim_world = build_simulation(scenario, plan.start_state, plan.grasps)
        build = time.perf_counter() - t
        r = execute(scenario, plan, world=sim_world)
        e = r.object_errors["small_box"]
        print(f"run {i}: build {build:.2f} s; simulated {r.sim_time:.2f} s in {r.wall_time:.2f} s -> "
              f"real-time factor {r.real_time_factor:.2f}; small_box error {e.position * 1000:.1f} mm "
              f"{e.angle_deg:.2f} deg; worst r-arm tracking {r.arm_tracking_error('r') * 1000:.1f} mrad; "
              f"{'succeeded' if r.succeeded else 'FAILED: ' + r.reason}")


if __name__ == "__main__":
    main()
