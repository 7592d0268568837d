"""A timed base path and its parts: the base planner's configuration, the path (poses and rest-to-rest
minimum-jerk times: the poses and times alone determine the motion), and the pose arithmetic of segments."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tai_drake.poses import min_jerk, wrap_angle
from tai_drake.state import BasePose

MIN_JERK_PEAK_SPEED = 1.875  # max ds/dtau of 10 tau^3 - 15 tau^4 + 6 tau^5
MIN_JERK_PEAK_ACCEL = 10.0 / math.sqrt(3.0)  # max d2s/dtau2 of the same


@dataclass(frozen=True)
class BaseMotionConfig:
    """Resolution, limits and costs of the base planner (defaults suit the PR2 in the shipped scenes)."""

    xy_resolution: float = 0.05  # m, lattice spacing (the doorway leaves ~14 cm each side)
    yaw_bins: int = 16  # headings, 22.5 deg apart, anchored at the start yaw
    turn_weight: float = 0.3  # m of path that one radian of in-place turn costs
    margin: float = 1.0  # m, the search box is the start/goal bounding box grown by this
    max_expansions: int = 20000  # A* gives up after this many expanded vertices
    max_replans: int = 10  # times a densely-refuted path edge may send A* back to search
    check_step: float = 0.02  # m, dense check spacing along segments
    check_angle: float = math.radians(3.0)  # rad, dense check spacing in yaw
    object_tolerance: float = 1e-3  # m, carried-object touches shallower than this are resting contact
    disc_slack: float = 0.005  # m, the 2-D relaxation shrinks the inscribed disc by this (numerics)
    obstacle_aware: bool = True  # 2-D relaxation heuristic (else Euclidean distance)
    try_straight: bool = True  # return the straight segment when it is free, skipping the search
    shortcut: bool = True
    max_speed: float = 0.5  # m/s
    max_yaw_rate: float = 1.0  # rad/s
    max_accel: float = 0.5  # m/s^2
    max_yaw_accel: float = 1.0  # rad/s^2
    # m a carried object keeps from the scene (0: not touching is enough): the arm lags the base in a turn,
    # and a box swept millimetres past a cabinet's corner in the plan hits it in the simulator
    carried_clearance: float = 0.0  # (held to the clearance the path's ends have, if less)
    # m the base keeps from the scene and the objects, except within ``end_radius`` m of the path's ends
    # (where a grasp may need the base right by a table leg): the simulated base runs a few cm off its path
    # when it turns, and a plan that turns close to a doorway's jamb hits the wall hard
    base_clearance: float = 0.04
    end_radius: float = 0.3


DEFAULT_BASE_MOTION = BaseMotionConfig()  # the defaults, shared by the functions that take a config


@dataclass(frozen=True, eq=False)
class BasePath:
    """A timed, piecewise-linear base path (linear in x, y and shortest-way yaw between ``poses``)."""

    poses: list[BasePose]
    times: np.ndarray  # (len(poses),) s, the robot rests at every pose
    length: float  # m, translation length
    feasible: bool
    reason: str = ""
    checks: int = 0  # collision queries asked of the world (memoised repeats not counted)
    expansions: int = 0  # A* vertices expanded (0 when the straight line or the relaxation decided)
    seconds: float = 0.0  # planning wall time

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    def pose_at(self, t: float) -> BasePose:
        """Pose at time ``t`` (clamped), min-jerk along the current segment."""
        if not self.poses:
            raise ValueError("an infeasible path has no poses")
        if len(self.poses) == 1 or t <= self.times[0]:
            return self.poses[0]
        if t >= self.times[-1]:
            return self.poses[-1]
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        i = min(i, len(self.poses) - 2)
        span = self.times[i + 1] - self.times[i]
        tau = (t - self.times[i]) / span if span > 0 else 1.0
        return lerp_pose(self.poses[i], self.poses[i + 1], float(min_jerk(tau)))

    def sample(self, dt: float) -> list[BasePose]:
        """Poses every ``dt`` seconds from 0 to the end (the last pose always included)."""
        if not self.poses:
            return []
        ts = np.arange(0.0, self.duration, dt)
        return [self.pose_at(float(t)) for t in ts] + [self.poses[-1]]

    def densify(self, step: float = 0.02, angle_step: float = math.radians(3.0)) -> list[BasePose]:
        """Geometric resampling, spacing <= ``step`` and <= ``angle_step`` (for checking and display)."""
        if not self.poses:
            return []
        out = [self.poses[0]]
        for a, b in zip(self.poses, self.poses[1:], strict=False):
            n = pose_steps(a, b, step, angle_step)
            out.extend(lerp_pose(a, b, m / n) for m in range(1, n + 1))
        return out

    def to_dict(self) -> dict:
        return {
            "poses": [[p.x, p.y, p.yaw] for p in self.poses],
            "times": [float(t) for t in self.times],
            "length": self.length,
            "feasible": self.feasible,
            "reason": self.reason,
            "checks": self.checks,
            "expansions": self.expansions,
            "seconds": self.seconds,
        }

    @staticmethod
    def from_dict(d: dict) -> BasePath:
        return BasePath(
            poses=[BasePose(*map(float, p)) for p in d["poses"]],
            times=np.asarray(d["times"], float),
            length=float(d["length"]),
            feasible=bool(d["feasible"]),
            reason=str(d.get("reason", "")),
            checks=int(d.get("checks", 0)),
            expansions=int(d.get("expansions", 0)),
            seconds=float(d.get("seconds", 0.0)),
        )


def yaw_change(a: BasePose, b: BasePose) -> float:
    return float(wrap_angle(b.yaw - a.yaw))


def lerp_pose(a: BasePose, b: BasePose, s: float) -> BasePose:
    return BasePose(a.x + s * (b.x - a.x), a.y + s * (b.y - a.y), float(wrap_angle(a.yaw + s * yaw_change(a, b))))


def pose_steps(a: BasePose, b: BasePose, step: float, angle_step: float) -> int:
    d = math.hypot(b.x - a.x, b.y - a.y)
    return max(1, math.ceil(d / step - 1e-9), math.ceil(abs(yaw_change(a, b)) / angle_step - 1e-9))


def path_length(poses: Sequence[BasePose]) -> float:
    """Driven distance of a base path (m), rotations not counted."""
    return float(sum(math.hypot(b.x - a.x, b.y - a.y) for a, b in zip(poses, poses[1:], strict=False)))


def min_jerk_times(poses: Sequence[BasePose], config: BaseMotionConfig = DEFAULT_BASE_MOTION) -> np.ndarray:
    """Arrival time at each pose: per segment the shortest rest-to-rest min-jerk duration within limits."""
    times = [0.0]
    for a, b in zip(poses, poses[1:], strict=False):
        d, r = math.hypot(b.x - a.x, b.y - a.y), abs(yaw_change(a, b))
        T = max(MIN_JERK_PEAK_SPEED * d / config.max_speed, MIN_JERK_PEAK_SPEED * r / config.max_yaw_rate,
                math.sqrt(MIN_JERK_PEAK_ACCEL * d / config.max_accel),
                math.sqrt(MIN_JERK_PEAK_ACCEL * r / config.max_yaw_accel))
        times.append(times[-1] + T)
    return np.asarray(times)
