"""The robot motion of one plan step: a timed joint trajectory with its grasp and release, and what it did.

This is the ``payload`` of a ``PlanStep``. Execution turns it into simulator commands; visualisation draws
its gripper and base paths. It is plain data (numpy arrays, JSON round trip), so plans save and load.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class RobotContext:
    """Where the robot is between two steps: its full robot-instance position vector."""

    q: np.ndarray


@dataclass(frozen=True)
class StepMotion:
    """Joint trajectory of one step: drive to the object, reach, grasp, manipulate, release, retreat.

    ``segments`` maps a segment name (``retract``, ``drive``, ``reach``, ``manipulate``, ``open``, ``release``,
    ``clear``) to the half-open index range of its waypoints; ``<segment> jump <k>`` ranges (inside their
    segment) are the in-between configurations of a jump the tracking made (the wrist turning over). ``X_GO`` is the held object's pose in the tool frame between
    ``t_grasp`` and ``t_release``.
    """

    object: str
    side: str
    times: np.ndarray  # (N,) s, strictly increasing, starting at 0
    q: np.ndarray  # (N, n_robot)
    t_grasp: float
    t_release: float
    X_GO: np.ndarray  # (4, 4)
    segments: Mapping[str, tuple[int, int]]
    gripper_path: np.ndarray  # (N, 3) tool positions, for drawing
    base_path: np.ndarray  # (N, 3) x, y, yaw
    checks: Mapping[str, int] = field(default_factory=dict)
    strategy: str = ""  # the realisation strategy that gave this motion ("" when not recorded)
    carry: str = ""  # how its manipulate phase was realised: as learned or by a fall-back ("" when not recorded)

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "object": self.object, "side": self.side,
            "times": np.round(self.times, 6).tolist(), "q": np.round(self.q, 6).tolist(),
            "t_grasp": self.t_grasp, "t_release": self.t_release, "X_GO": self.X_GO.tolist(),
            "segments": {k: list(v) for k, v in self.segments.items()},
            "gripper_path": np.round(self.gripper_path, 5).tolist(),
            "base_path": np.round(self.base_path, 5).tolist(),
            "checks": dict(self.checks), "strategy": self.strategy, "carry": self.carry,
        }

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> StepMotion:
        """The inverse of ``to_dict``; trajectories that cannot be executed (NaN, times that do not increase,
        rows of unequal length) raise ``ValueError`` naming the field."""
        times, q = np.asarray(d["times"], float), np.asarray(d["q"], float)
        if times.ndim != 1 or len(times) < 2 or q.ndim != 2 or len(q) != len(times):
            raise ValueError(f"times ({times.shape}) and q ({q.shape}) must give one row of q per time")
        for name, values in (("times", times), ("q", q)):
            if not np.isfinite(values).all():
                raise ValueError(f"{name} holds a value that is not finite (NaN/inf)")
        if not (np.diff(times) > 0).all():
            raise ValueError("times must increase")
        motion = StepMotion(
            d["object"], d["side"], times, q,
            float(d["t_grasp"]), float(d["t_release"]), np.asarray(d["X_GO"], float).reshape(4, 4),
            {k: (int(v[0]), int(v[1])) for k, v in d["segments"].items()},
            np.asarray(d["gripper_path"], float).reshape(-1, 3), np.asarray(d["base_path"], float).reshape(-1, 3),
            dict(d.get("checks", {})), str(d.get("strategy", "")), str(d.get("carry", "")),
        )
        if not (times[0] <= motion.t_grasp <= motion.t_release <= times[-1]):
            raise ValueError("t_grasp and t_release must lie in order within the step's times")
        return motion


def concatenate_motions(motions: list[StepMotion]) -> tuple[np.ndarray, np.ndarray, list[tuple[StepMotion, float]]]:
    """One timeline for a whole plan: times, joint positions, and each step with its start time."""
    times: list[np.ndarray] = []
    qs: list[np.ndarray] = []
    starts: list[tuple[StepMotion, float]] = []
    t0 = 0.0
    for m in motions:
        starts.append((m, t0))
        skip = 1 if times else 0  # the first waypoint of a step repeats the last of the previous one
        times.append(m.times[skip:] + t0)
        qs.append(m.q[skip:])
        t0 += m.duration
    if not times:
        return np.zeros(0), np.zeros((0, 0)), []
    return np.concatenate(times), np.vstack(qs), starts
