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

from tai_drake.planning.base_checker import BaseChecker
from tai_drake.planning.base_motion import plan_base_path
from tai_drake.planning.base_path import BaseMotionConfig, BasePath, min_jerk_times, path_length
from tai_drake.poses import wrap_angle
from tai_drake.state import BasePose, State
from tai_drake.world.kinematics import Carried
from tai_drake.world.planning_world import PlanningWorld

_SLACK = 0.02  # m added to the reach: numerics and the lattice's rounding
NEAR, NEAR_YAW = 0.15, 0.3  # m, rad: a path to a goal this near another's is that path and a checked step


@dataclass
class _Entry:
    poses: dict[str, np.ndarray]  # the state's object poses when the path was found
    path: BasePath
    goal: tuple[float, ...]  # the goal asked for, rounded


@dataclass
class BasePathCache:
    """A planning problem's base paths by (start, goal, arm configuration, carried object, settings)."""

    max_per_key: int = 16
    hits: int = 0
    misses: int = 0
    _entries: dict[tuple, list[_Entry]] = field(default_factory=dict)
    _reach: dict[tuple, float] = field(default_factory=dict)

    def plan(self, world: PlanningWorld, state: State, start: BasePose, goal: BasePose, q_robot: np.ndarray, *,
             carried: Carried | None = None, config: BaseMotionConfig | None = None) -> BasePath:
        """``plan_base_path``, from the cache when a path found in another state still holds: the path to
        this very goal, else one to a goal within ``NEAR`` m and ``NEAR_YAW`` rad of it and a straight step
        from there (the grasp bases of one object in states differing elsewhere lie a few cm apart)."""
        config = config or BaseMotionConfig()
        key = _key(start, q_robot, carried, config)
        target = tuple(np.round(goal.as_array(), 9))
        poses = {n: state.pose(n).GetAsMatrix4() for n in state.names}
        entries = self._entries.setdefault(key, [])
        for e in entries:
            if e.goal != target:
                continue
            moved = self._moved(poses, e)
            if not e.path.feasible:
                if not moved:
                    self.hits += 1
                    return e.path
                continue
            if not moved or self._still_free(world, state, e.path, moved, q_robot, carried, config, key):
                self.hits += 1
                return e.path
        for e in entries:
            last = e.path.poses[-1]
            if (not e.path.feasible or e.goal == target or math.hypot(last.x - goal.x, last.y - goal.y) > NEAR
                    or abs(float(wrap_angle(last.yaw - goal.yaw))) > NEAR_YAW):
                continue
            moved = self._moved(poses, e)
            if (not moved or self._still_free(world, state, e.path, moved, q_robot, carried, config, key)) and \
                    self._step_free(world, state, e.path, goal, q_robot, carried, config):
                path = self._extended(e.path, goal, config)
                entries.insert(0, _Entry(poses, path, target))
                del entries[self.max_per_key:]
                self.hits += 1
                return path
        self.misses += 1
        path = plan_base_path(world, state, start, goal, q_robot, carried=carried, config=config)
        entries.insert(0, _Entry(poses, path, target))
        del entries[self.max_per_key:]
        return path

    @staticmethod
    def _moved(poses: dict[str, np.ndarray], e: _Entry) -> list[str]:
        return [n for n, X in poses.items() if not np.allclose(X, e.poses[n], atol=1e-9)]

    @staticmethod
    def _step_free(world, state, path: BasePath, goal: BasePose, q_robot, carried, config) -> bool:
        """The straight step from the path's end to ``goal`` is free, and so is every pose of the path that the
        old end excused from the base's clearance but the new one does not."""
        checker = BaseChecker(world, state, q_robot, carried, config)
        checker.ends = (path.poses[0], goal)
        old_end = path.poses[-1]
        with checker.active():
            if checker.collision(goal) or not checker.segment_free(old_end, goal):
                return False
            for p in path.densify(config.check_step, config.check_angle):
                if math.hypot(p.x - old_end.x, p.y - old_end.y) <= config.end_radius + NEAR and not checker.free(p):
                    return False
        return True

    @staticmethod
    def _extended(path: BasePath, goal: BasePose, config: BaseMotionConfig) -> BasePath:
        poses = list(path.poses) + [goal]
        return BasePath(poses, min_jerk_times(poses, config), path_length(poses), True, "", 0, 0, 0.0)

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

def _key(start: BasePose, q_robot: np.ndarray, carried: Carried | None, config: BaseMotionConfig) -> tuple:
    held = None if carried is None else (carried.name, np.round(carried.X_GO.GetAsMatrix4(), 9).tobytes())
    return (tuple(np.round(start.as_array(), 9)), np.round(np.asarray(q_robot, float), 9).tobytes(), held, config)
