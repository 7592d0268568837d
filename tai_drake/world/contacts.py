"""What the planning world's geometry queries answer: contacts named by owner, and the query counters.

Owners are an object name, ``pr2/<link>`` or ``scene/<model>``; each geometry is of one kind, ``ROBOT``,
``OBJECT`` or ``SCENE``.
"""

from __future__ import annotations

from dataclasses import dataclass

ROBOT = "robot"
OBJECT = "object"
SCENE = "scene"
# The PR2's primitive links are slightly fatter than the real ones where they nest (upper arm beside the
# torso, shoulder housings): self-contact shallower than this is the approximation, not a collision.
SELF_TOLERANCE = 5e-3


@dataclass(frozen=True)
class Contact:
    """A penetrating pair of geometries, named by owner (an object name, ``pr2/<link>`` or ``scene/<model>``)."""

    a: str
    b: str
    depth: float
    kind_a: str
    kind_b: str


@dataclass
class QueryCounts:
    """How many queries of each kind were asked, and the time spent in them (the planner reports them).

    SceneGraph: penetration queries (``collision``) and signed-distance queries (``distance``). IK in three
    kinds: closed-form batches (numpy, no Drake), damped Gauss-Newton runs on Drake's Jacobians, and
    ``InverseKinematics`` programs solved by SNOPT; each has its count and its time (a Newton run's or a
    program's own collision checks are counted as collision queries, not in its time).
    """

    collision: int = 0
    distance: int = 0
    ik_closed_form: int = 0
    ik_newton: int = 0
    ik_drake: int = 0
    collision_s: float = 0.0
    distance_s: float = 0.0
    ik_closed_form_s: float = 0.0
    ik_newton_s: float = 0.0
    ik_drake_s: float = 0.0

    @property
    def ik(self) -> int:
        return self.ik_closed_form + self.ik_newton + self.ik_drake

    @property
    def ik_s(self) -> float:
        return self.ik_closed_form_s + self.ik_newton_s + self.ik_drake_s

    @property
    def query_s(self) -> float:
        """Time inside SceneGraph queries."""
        return self.collision_s + self.distance_s

    def as_dict(self) -> dict[str, float]:
        counts = {k: getattr(self, k) for k in ("collision", "distance", "ik", "ik_closed_form", "ik_newton",
                                                 "ik_drake")}
        times = {k: round(getattr(self, k), 4) for k in ("query_s", "collision_s", "distance_s", "ik_s",
                                                          "ik_closed_form_s", "ik_newton_s", "ik_drake_s")}
        return counts | times


class Interrupted(Exception):
    """Raised by a query asked after the caller's ``interrupt`` said stop (a planning time cap)."""
