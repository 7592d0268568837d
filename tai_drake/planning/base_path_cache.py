"""Base paths found before, reused in a new state when nothing that moved comes near them.

The lazy checks of one search ask the base planner the same question many times: can the robot drive from
where it starts to the base before a grasp, in a state that differs from the last one only in objects far
from the way (a cereal box set down on the far table does not block the way to the cabinet). A cached path
is returned for such a state after re-checking only the poses within reach of what moved (the robot's
reach round the base centre plus the clearances, against a disc round each moved object); a failure is
reused only in the very same state. Every pose of a returned path has been checked in a state that agrees
with the asked one on everything within reach of that pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tai_drake.planning.base_motion import BaseChecker, BaseMotionConfig, BasePath, plan_base_path
from tai_drake.state import BasePose, State
from tai_drake.world.kinematics import Carried
from tai_drake.world.planning_world import PlanningWorld

_SLACK = 0.02  # m added to the reach: numerics and the lattice's rounding


@dataclass
class _Entry:
    poses: dict[str, np.ndarray]  # the state's object poses when the path was found
    path: BasePath


@dataclass
class BasePathCache:
    """A planning problem's base paths by (start, goal, arm configuration, carried object, settings)."""

    max_per_key: int = 8
    hits: int = 0
    misses: int = 0
    _entries: dict[tuple, list[_Entry]] = field(default_factory=dict)
    _reach: dict[tuple, float] = field(default_factory=dict)

    def plan(self, world: PlanningWorld, state: State, start: BasePose, goal: BasePose, q_robot: np.ndarray, *,
             carried: Carried | None = None, config: BaseMotionConfig | None = None) -> BasePath:
        """``plan_base_path``, from the cache when a path found in another state still holds."""
        config = config or BaseMotionConfig()
        key = _key(start, goal, q_robot, carried, config)
        poses = {n: state.pose(n).GetAsMatrix4() for n in state.names}
        entries = self._entries.setdefault(key, [])
        for e in entries:
            moved = [n for n, X in poses.items() if not np.allclose(X, e.poses[n], atol=1e-9)]
            if not e.path.feasible:
                if not moved:
                    self.hits += 1
                    return e.path
                continue
            if not moved or self._still_free(world, state, e.path, moved, q_robot, carried, config, key):
                self.hits += 1
                return e.path
        self.misses += 1
        path = plan_base_path(world, state, start, goal, q_robot, carried=carried, config=config)
        entries.insert(0, _Entry(poses, path))
        del entries[self.max_per_key:]
        return path

    def _still_free(self, world, state, path: BasePath, moved: list[str], q_robot, carried, config, key) -> bool:
        checker = BaseChecker(world, state, q_robot, carried, config)
        checker.ends = (path.poses[0], path.poses[-1])
        held = carried.name if carried is not None else None
        with checker.active():
            reach = self._reach.get(key)
            if reach is None:
                checker.place(path.poses[0])
                reach = self._reach[key] = world.robot_reach(checker.q, held)
            reach += max(config.base_clearance, config.carried_clearance) + _SLACK
            discs = [world.object_footprint(n) for n in moved if n != held]
            for p in path.densify(config.check_step, config.check_angle):
                if any(math.hypot(p.x - c[0], p.y - c[1]) - r <= reach for c, r in discs) and not checker.free(p):
                    return False
        return True

def _key(start: BasePose, goal: BasePose, q_robot: np.ndarray, carried: Carried | None,
         config: BaseMotionConfig) -> tuple:
    held = None if carried is None else (carried.name, np.round(carried.X_GO.GetAsMatrix4(), 9).tobytes())
    return (tuple(np.round(start.as_array(), 9)), tuple(np.round(goal.as_array(), 9)),
            np.round(np.asarray(q_robot, float), 9).tobytes(), held, config)
