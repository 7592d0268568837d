"""Why an IK query or a tracked waypoint failed, as a typed value.

Callers that act on a failure (adaptation backs the base off what the body hits, by how deep) read its kind,
bodies and depth; people and saved reports read ``str(failure)``, the human text; ``label`` drops the numbers so
failures can be counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

ROBOT_PREFIX = "pr2/"  # the robot's bodies are named "<model instance>/<link>"


class FailureKind(Enum):
    COLLISION = "collision"
    UNREACHABLE = "unreachable"  # the tool is off its target (by ``offset``, when known)
    JOINT_LIMITS = "joint limits"
    NOT_REACHED = "not reached"  # a waypoint after the first failure of a tracked path
    OFF_TARGET = "IK off target"  # Drake's program converged beside the target
    NOT_CONVERGED = "IK did not converge"
    NO_SOLUTION = "no solution"
    GRAZES = "grazes"  # a carried object passes closer than the transit clearance (``depth``: the distance)


@dataclass(frozen=True)
class Failure:
    """One failure: its kind, the two bodies in contact and how deep (m, collisions), how far the tool is off
    (m, rad; unreachable / off target), and a fixed detail (``unreachable (no arm configuration ...)``)."""

    kind: FailureKind
    bodies: tuple[str, ...] = ()
    depth: float = 0.0
    offset: tuple[float, float] | None = None
    detail: str = ""
    context: str = ""  # where on a path it happened ("pre-grasp"), prefixed to the text and the label

    @staticmethod
    def collision(a: str, b: str, depth: float) -> Failure:
        return Failure(FailureKind.COLLISION, (a, b), depth)

    @staticmethod
    def grazing(carried: str, other: str, distance: float) -> Failure:
        return Failure(FailureKind.GRAZES, (carried, other), distance)

    def __str__(self) -> str:
        text = self._text()
        return f"{self.context}: {text}" if self.context else text

    def _text(self) -> str:
        k = self.kind
        if k is FailureKind.COLLISION:
            return f"collision {self.bodies[0]} - {self.bodies[1]} ({self.depth * 1000:.1f} mm)"
        if k is FailureKind.GRAZES:
            return f"carried {self.bodies[0]} grazes {self.bodies[1]} ({1e3 * self.depth:.1f} mm)"
        if k is FailureKind.UNREACHABLE and self.offset is not None:
            dp, da = self.offset
            return f"unreachable ({dp * 1000:.0f} mm, {np.degrees(da):.0f} deg off)"
        if k is FailureKind.OFF_TARGET and self.offset is not None:
            dp, da = self.offset
            return f"IK off target by {dp * 1000:.1f} mm / {np.degrees(da):.1f} deg"
        return f"{k.value} ({self.detail})" if self.detail else k.value

    @property
    def label(self) -> str:
        """The failure without its numbers (``collision pr2/r_forearm_link - table``), for counting."""
        if self.kind is FailureKind.COLLISION:
            label = f"collision {self.bodies[0]} - {self.bodies[1]}"
        elif self.kind is FailureKind.GRAZES:
            label = f"carried {self.bodies[0]} grazes {self.bodies[1]}"
        else:
            label = f"{self.kind.value} ({self.detail})" if self.detail else self.kind.value
        return f"{self.context}: {label}" if self.context else label

    @property
    def robot_links(self) -> tuple[str, ...]:
        """The robot links among the bodies, in order, without the robot's prefix."""
        return tuple(b[len(ROBOT_PREFIX):] for b in self.bodies if b.startswith(ROBOT_PREFIX))

    def involves_robot(self) -> bool:
        return any(b.startswith(ROBOT_PREFIX) for b in self.bodies)


def kind_of(failure: Failure | None) -> FailureKind | None:
    """The failure's kind, None for none (a feasible waypoint)."""
    return None if failure is None else failure.kind


def describe(failure: Failure | None) -> str:
    """The human text of a failure, empty for none."""
    return "" if failure is None else str(failure)
