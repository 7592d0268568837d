"""World query speed: collision checks, IK (base free / base fixed), tracking IK per waypoint.

    python benchmarks/bench_world.py [--scenario scenarios/task2_cabinet_cereal.yaml]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

import numpy as np  # noqa: E402
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix  # noqa: E402

from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.state import BasePose  # noqa: E402
from tai_drake.world.kinematics import Kinematics  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402


def rate(n: int, seconds: float) -> str:
    return f"{n / seconds:,.0f}/s ({seconds / n * 1e3:.3f} ms each)"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="scenarios/task1_box_lid.yaml")
    ap.add_argument("--n", type=int, default=2000)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    world = PlanningWorld(load_scenario(args.scenario))
    kin = Kinematics(world)
    q0 = world.q_nominal.copy()
    arm = world.arm_indices[world.arm]
    qs = []
    for _ in range(args.n):
        q = q0.copy()
        q[arm] = np.clip(q0[arm] + rng.normal(0, 0.6, 7), world.q_lower[arm], world.q_upper[arm])
        qs.append(q)
    t = time.perf_counter()
    hits = 0
    for q in qs:
        world.set_robot_positions(q)
        hits += world.has_collisions()
    dt = time.perf_counter() - t
    print(f"collision checks (HasCollisions, robot in scene, random arm): {rate(args.n, dt)}; {hits} in collision")
    t = time.perf_counter()
    for q in qs[:500]:
        world.set_robot_positions(q)
        world.robot_contacts()
    print(f"contacts (penetration pairs, named):                          {rate(500, time.perf_counter() - t)}")
    t = time.perf_counter()
    for q in qs[:300]:
        world.set_robot_positions(q)
        world.robot_min_distance(0.05)
    print(f"signed distance (robot min distance, 5 cm):                   {rate(300, time.perf_counter() - t)}")

    top = RotationMatrix(RollPitchYaw(0, np.pi / 2, 0))
    targets = [RigidTransform(top, [rng.uniform(0.5, 0.65), rng.uniform(-0.45, -0.15), rng.uniform(0.8, 0.95)])
               for _ in range(30)]
    for label, kwargs in (("base fixed", {"base": BasePose(), "torso": 0.2}), ("base free", {})):
        t = time.perf_counter()
        ok = 0
        for X in targets:
            res = kin.solve(X, q_seed=q0, rng=np.random.default_rng(1), **kwargs)
            ok += res.success
        dt = time.perf_counter() - t
        print(f"IK {label:10s} (collision-free, 30 table poses):            {rate(len(targets), dt)}; solved {ok}/30")

    start = kin.solve(RigidTransform(top, [0.55, -0.35, 0.95]), base=BasePose(), torso=0.2, q_seed=q0)
    line = [RigidTransform(top, [0.55 + 0.1 * s, -0.35 + 0.2 * s, 0.95 - 0.1 * s]) for s in np.linspace(0, 1, 200)]
    t = time.perf_counter()
    tr = kin.track(line, [BasePose()] * len(line), 0.2, start.q)
    dt = time.perf_counter() - t
    print(f"tracking IK (200 waypoints, 1.5 mm apart, with collision checks): {dt / len(line) * 1e3:.3f} ms per "
          f"waypoint; feasible {int(tr.feasible.sum())}/{len(line)}")


if __name__ == "__main__":
    main()
