"""Base planner cost: wall time, collision checks and A* expansions for the paths the task planner asks for.

Cases: Task 3 outside -> inside the room through the doorway (door opened 87 deg), the same with the door
closed (relaxation proof, and plain A* up to its expansion limit), Task 2 carrying the cereal box from the
cabinet around the table, and an off-lattice goal.

    python benchmarks/bench_base_motion.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

from pydrake.math import RigidTransform, RotationMatrix  # noqa: E402

from tai_drake.planning.base_motion import plan_base_path  # noqa: E402
from tai_drake.planning.base_path import BaseMotionConfig  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.state import BasePose  # noqa: E402
from tai_drake.world.kinematics import Carried  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def opened(state, name: str, degrees: float):
    return state.with_object(name, state.pose(name) @ RigidTransform(RotationMatrix.MakeZRotation(math.radians(degrees))))


def run(label: str, repeat: int, plan) -> None:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        path = plan()
        times.append(time.perf_counter() - t)
    best = min(times)
    per_check = best / path.checks * 1e6 if path.checks else float("nan")
    verdict = (f"length {path.length:.2f} m, {len(path.poses)} poses, duration {path.duration:.1f} s"
               if path.feasible else f"infeasible: {path.reason}")
    print(f"{label:44s} {best * 1e3:8.1f} ms  {path.checks:6d} checks  {path.expansions:6d} expansions  "
          f"({per_check:.0f} us/check all-in)  {verdict}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    n = args.repeat

    w3 = PlanningWorld(load_scenario(SCENARIOS / "task3_door_cabinet.yaml"))
    closed = w3.scenario.initial()
    door_open = opened(closed, "room_door", 87.0)
    q3 = w3.q_nominal.copy()
    q3[w3.torso_index] = closed.torso
    out, inside = BasePose(-1.9, 0.0, 0.0), BasePose(0.0, -0.2, 0.0)
    run("task3 doorway, door open", n, lambda: plan_base_path(w3, door_open, out, inside, q3))
    run("task3 doorway, door open, Euclidean heuristic", n, lambda: plan_base_path(
        w3, door_open, out, inside, q3, config=BaseMotionConfig(obstacle_aware=False)))
    run("task3 doorway, off-lattice goal", n, lambda: plan_base_path(
        w3, door_open, out, BasePose(0.013, -0.217, 0.1), q3))
    run("task3 door closed (relaxation)", n, lambda: plan_base_path(w3, closed, out, inside, q3))
    run("task3 door closed, plain A* (20000 exp.)", 1, lambda: plan_base_path(
        w3, closed, out, inside, q3, config=BaseMotionConfig(obstacle_aware=False)))

    w2 = PlanningWorld(load_scenario(SCENARIOS / "task2_cabinet_cereal.yaml"))
    state = opened(w2.scenario.initial(), "cabinet_door", 95.0)
    q2 = w2.q_nominal.copy()
    q2[w2.torso_index] = state.torso
    start = BasePose(-0.05, -0.7, 0.0)
    q2[w2.base_indices] = start.as_array()
    w2.set_state(state, robot_base=False)
    X_WG = w2.tool_pose(q=q2)
    X_WO = RigidTransform(RotationMatrix.MakeZRotation(math.pi / 2), X_WG.translation() - [0.0, 0.0, 0.14])
    carried = Carried("cereal", X_WG.inverse() @ X_WO)
    for goal, label in ((BasePose(0.0, 0.85, 0.0), "task2 carry to the table's near side"),
                        (BasePose(0.85, 2.2, -math.pi / 2), "task2 carry around the table"),
                        (BasePose(1.9, 1.0, math.pi), "task2 carry to the table's far end")):
        run(label, n, lambda goal=goal: plan_base_path(w2, state, start, goal, q2, carried=carried))


if __name__ == "__main__":
    main()
