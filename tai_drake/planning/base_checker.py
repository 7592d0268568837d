"""Collision queries of the base planner: the robot at a base pose with the arms fixed (and what it carries),
memoised, with the clearances the base and a carried object keep; dense checks of straight segments."""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from tai_drake.planning.base_path import DEFAULT_BASE_MOTION, BaseMotionConfig, lerp_pose, pose_steps
from tai_drake.poses import wrap_angle
from tai_drake.state import BasePose, State
from tai_drake.world.kinematics import Carried
from tai_drake.world.planning_world import ROBOT, Contact, PlanningWorld

BASE_LINK = "pr2/base_link"


def bisection_order(n: int) -> list[int]:
    """1..n, the far end first, then midpoints coarse to fine: collisions surface after few checks."""
    order, seen = [n], {0, n}
    queue = [(0, n)]
    while queue:
        nxt = []
        for lo, hi in queue:
            if hi - lo < 2:
                continue
            mid = (lo + hi) // 2
            if mid not in seen:
                seen.add(mid)
                order.append(mid)
            nxt += [(lo, mid), (mid, hi)]
        queue = nxt
    order += [m for m in range(1, n) if m not in seen]
    return order


class BaseChecker:
    """Collision queries for base poses with the arms fixed; memoised; restores the world when closed."""

    def __init__(self, world: PlanningWorld, state: State, q_robot: np.ndarray, carried: Carried | None,
                 config: BaseMotionConfig):
        self.world = world
        self.carried = carried
        self.config = config
        self.q = np.asarray(q_robot, float).copy()
        self.checks = 0
        self._memo: dict[tuple[int, int, int], bool] = {}
        self.state = state
        self._saved = (world.current_state(), world.robot_positions())
        self.ends: tuple[BasePose, ...] = ()  # the path's ends, where the base need only not touch

    @contextmanager
    def active(self) -> Iterator[BaseChecker]:
        """While open: the grasp is filtered; afterwards the world's state and robot are as before."""
        w = self.world
        try:
            w.set_state(self.state, robot_base=False)
            if self.carried is None:
                yield self
            else:
                with w.carrying(self.carried.name):
                    yield self
        finally:
            state, q = self._saved
            w.set_state(state, robot_base=False)
            w.set_robot_positions(q)

    def place(self, pose: BasePose) -> None:
        """The robot (and what it carries) at ``pose`` in the world, as the checks see it."""
        w = self.world
        self.q[w.base_indices] = (pose.x, pose.y, pose.yaw)
        w.set_robot_positions(self.q)
        if self.carried is not None:
            w.set_object_pose(self.carried.name, w.tool_pose() @ self.carried.X_GO)

    def carried_clearance(self, pose: BasePose) -> float:
        """The carried object's distance to the scene at ``pose``, capped at the configured margin."""
        self.place(pose)
        return self.world.object_clearance(self.carried.name, self.config.carried_clearance)[0]

    def collision(self, pose: BasePose) -> str:
        """Empty when free, else the deepest offending pair (uncached: for messages)."""
        self.place(pose)
        self.checks += 1
        bad = self._offending(pose)
        if not bad:
            return ""
        c = max(bad, key=lambda c: c.depth)
        return f"{c.a} - {c.b} ({c.depth * 1000:.1f} mm)"

    def _offending(self, pose: BasePose) -> list:
        name = self.carried.name if self.carried is not None else None
        bad = self.world.robot_contacts(ignore_depth=0.0)
        if name is not None:
            bad += self.world.object_contacts([name], tolerance=self.config.object_tolerance)
        margin = self.config.carried_clearance
        if not bad and name is not None and margin > 0.0:
            d, what = self.world.object_clearance(name, margin)
            if what:
                bad = [Contact(name, what, margin - d, "object", "object")]
        base_margin = self.config.base_clearance
        if not bad and base_margin > 0.0 and all(math.hypot(pose.x - e.x, pose.y - e.y) > self.config.end_radius
                                                 for e in self.ends):
            d, what = self.world.body_clearance(BASE_LINK, base_margin)
            if what:
                bad = [Contact(BASE_LINK, what, base_margin - d, ROBOT, "scene")]
        return bad

    def free(self, pose: BasePose) -> bool:
        key = (round(pose.x * 1e4), round(pose.y * 1e4), round(float(wrap_angle(pose.yaw)) * 1e4))
        hit = self._memo.get(key)
        if hit is None:
            self.place(pose)
            self.checks += 1
            hit = not self._offending(pose)
            self._memo[key] = hit
        return hit

    def segment_free(self, a: BasePose, b: BasePose) -> bool:
        """Every dense sample after ``a`` up to ``b`` is free (``a`` is assumed checked)."""
        n = pose_steps(a, b, self.config.check_step, self.config.check_angle)
        return all(self.free(lerp_pose(a, b, m / n)) for m in bisection_order(n))


def straight_line_clear(world: PlanningWorld, state: State, a: BasePose, b: BasePose, q_robot: np.ndarray,
                        carried: Carried | None = None, config: BaseMotionConfig = DEFAULT_BASE_MOTION) -> bool:
    """Is the straight segment a -> b (yaw interpolated the short way) free, both ends included?"""
    checker = BaseChecker(world, state, q_robot, carried, config)
    checker.ends = (a, b)
    with checker.active():
        return checker.free(a) and checker.segment_free(a, b)
