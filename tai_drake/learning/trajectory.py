"""Robot-suited phase trajectories: the data that crosses from adaptation to learning to planning.

A demonstrated action has three phases (reach, manipulate, release). After adaptation each phase is a
sequence of nodes with a time stamp, the world pose of the PR2 gripper tool frame (4x4) and the base pose
(x, y, yaw) on the floor. The motion models consume and produce exactly this type.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


class Phase(str, Enum):
    """The three phases of one learned action; values are the plain strings used as dict keys."""

    REACH = "reach"
    MANIPULATE = "manipulate"
    RELEASE = "release"


PHASES: tuple[str, ...] = (Phase.REACH.value, Phase.MANIPULATE.value, Phase.RELEASE.value)


@dataclass(frozen=True, eq=False)
class PhaseTrajectory:
    """One phase as F nodes: ``times`` (F,) s, ``gripper`` (F,4,4) tool frame in world, ``base`` (F,3) x, y, yaw.

    ``base`` yaw is kept continuous (unwrapped) along the trajectory so that differences and interpolation
    never jump by 2 pi; wrap it with ``poses.wrap_angle`` where a canonical heading is needed.
    """

    times: np.ndarray
    gripper: np.ndarray
    base: np.ndarray

    def __post_init__(self) -> None:
        t = np.array(self.times, float).reshape(-1)  # copies: the arrays are frozen below
        g = np.array(self.gripper, float).reshape(-1, 4, 4)
        b = np.array(self.base, float).reshape(-1, 3)
        if not (len(t) == len(g) == len(b)) or len(t) == 0:
            raise ValueError(f"times/gripper/base lengths differ or are empty: {len(t)}, {len(g)}, {len(b)}")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError("times must be strictly increasing")
        for name, a in (("times", t), ("gripper", g), ("base", b)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return len(self.times)

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    @property
    def positions(self) -> np.ndarray:
        """``(F, 3)`` gripper positions."""
        return self.gripper[:, :3, 3]

    def resampled(self, n: int) -> PhaseTrajectory:
        """``n`` nodes uniformly spaced in time: positions linear, rotations slerp, yaw unwrapped then linear."""
        if n < 2:
            raise ValueError("need n >= 2")
        t_new = np.linspace(self.times[0], self.times[-1], n)
        if len(self) == 1:
            return PhaseTrajectory(t_new, np.repeat(self.gripper, n, 0), np.repeat(self.base, n, 0))
        g = np.tile(np.eye(4), (n, 1, 1))
        for k in range(3):
            g[:, k, 3] = np.interp(t_new, self.times, self.gripper[:, k, 3])
        g[:, :3, :3] = Slerp(self.times, Rotation.from_matrix(self.gripper[:, :3, :3]))(t_new).as_matrix()
        yaw = np.unwrap(self.base[:, 2])
        b = np.stack(
            [np.interp(t_new, self.times, self.base[:, 0]), np.interp(t_new, self.times, self.base[:, 1]),
             np.interp(t_new, self.times, yaw)],
            axis=1,
        )
        return PhaseTrajectory(t_new, g, b)

    def shifted(self, dt: float) -> PhaseTrajectory:
        """The same motion with all times offset by ``dt`` (chaining phases on one clock)."""
        return PhaseTrajectory(self.times + dt, self.gripper, self.base)

    def to_dict(self) -> dict[str, Any]:
        return {"times": self.times.tolist(), "gripper": self.gripper.tolist(), "base": self.base.tolist()}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> PhaseTrajectory:
        return PhaseTrajectory(np.asarray(d["times"], float), np.asarray(d["gripper"], float),
                               np.asarray(d["base"], float))
