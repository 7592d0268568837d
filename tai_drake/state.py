"""The symbolic-geometric state the learner and the planner reason about.

A state is the 6-DoF pose of every task object (doors included: the planner never knows a hinge) plus
the robot's base pose (x, y, yaw) and torso height. It is immutable; actions return new states.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.poses import as_matrices, planar, wrap_angle


@dataclass(frozen=True)
class BasePose:
    """Pose of the PR2's base footprint on the floor."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw])

    @staticmethod
    def from_array(a: Iterable[float]) -> BasePose:
        x, y, yaw = (float(v) for v in a)
        return BasePose(x, y, float(wrap_angle(yaw)))

    def transform(self) -> RigidTransform:
        return planar(self.x, self.y, self.yaw)


@dataclass(frozen=True)
class State:
    """Poses of the task objects in the world frame, and the robot's base and torso."""

    objects: Mapping[str, RigidTransform]
    base: BasePose = field(default_factory=BasePose)
    torso: float = 0.0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.objects)

    def pose(self, name: str) -> RigidTransform:
        return self.objects[name]

    def with_object(self, name: str, X_WO: RigidTransform) -> State:
        if name not in self.objects:
            raise KeyError(f"unknown object {name!r}")
        objects = dict(self.objects)
        objects[name] = X_WO
        return replace(self, objects=objects)

    def with_base(self, base: BasePose, torso: float | None = None) -> State:
        return replace(self, base=base, torso=self.torso if torso is None else float(torso))

    def matrices(self, names: Iterable[str] | None = None) -> np.ndarray:
        """``(N, 4, 4)`` object poses in the given (default: stored) order."""
        names = self.names if names is None else tuple(names)
        return as_matrices([self.objects[n] for n in names])

    def transformed(self, X_NW: RigidTransform) -> State:
        """The whole scene moved rigidly by ``X_NW`` (objects and base)."""
        objects = {n: X_NW @ X for n, X in self.objects.items()}
        X_base = X_NW @ self.base.transform()
        R = X_base.rotation().matrix()
        base = BasePose(X_base.translation()[0], X_base.translation()[1], float(np.arctan2(R[1, 0], R[0, 0])))
        return State(objects, base, self.torso)
