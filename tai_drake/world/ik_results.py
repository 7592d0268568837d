"""What the IK layer answers with: a held object, one IK answer, a tracked path, and the tolerances."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.state import BasePose
from tai_drake.world.failures import Failure, describe

POSITION_TOL = 1e-3  # m: "reached" means within 1 mm ...
ANGLE_TOL = np.deg2rad(1.0)  # ... and 1 degree


@dataclass(frozen=True)
class Carried:
    """An object held in the gripper: its pose follows the tool frame, ``X_WO = X_WG X_GO``."""

    name: str
    X_GO: RigidTransform


@dataclass(frozen=True)
class IkResult:
    """An IK answer: the joint positions, or why none was found, with the residual errors and the solve time."""
    success: bool
    q: np.ndarray  # robot-instance position vector
    failure: Failure | None = None
    position_error: float = np.inf
    angle_error: float = np.inf
    solve_time: float = 0.0

    @property
    def reason(self) -> str:
        """Why it failed, as text (empty on success)."""
        return describe(self.failure)

    def base(self, world) -> BasePose:
        return BasePose.from_array(self.q[world.base_indices])


@dataclass
class TrackResult:
    """Joint path of a tracked tool trajectory with a verdict per waypoint: ``failures`` (None where feasible)
    are what callers judge and rewrite; ``reasons`` is their text."""

    q: np.ndarray  # (N, n_robot)
    feasible: np.ndarray  # (N,) bool
    failures: list[Failure | None]

    @property
    def reasons(self) -> list[str]:
        return [describe(f) for f in self.failures]

    @property
    def all_feasible(self) -> bool:
        return bool(np.all(self.feasible))

    @property
    def first_failure(self) -> int:
        bad = np.flatnonzero(~self.feasible)
        return int(bad[0]) if len(bad) else -1
