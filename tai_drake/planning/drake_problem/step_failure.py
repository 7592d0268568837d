"""Why a plan step could not be realised, as typed values: which phase of which strategy failed, where in
it, and the IK or collision failure behind it. ``str()`` is the full reason people read (depths, waypoint
numbers); ``label`` leaves the numbers out, so that the counts of a run add up equal causes."""

from __future__ import annotations

from dataclasses import dataclass

from tai_drake.world.failures import Failure


@dataclass(frozen=True)
class StepFailure:
    """One strategy's failure: the ``phase`` (``retract``, ``drive``, ``reach``, ``manipulate``, ``release``,
    ``reach: turning between waypoints``, ...), ``where`` in it (``waypoint 12/40``), the typed ``cause`` when
    there is one, else a ``detail`` (a base path's reason) that the label keeps only as ``label_detail``
    (None: the detail itself, which then has no numbers), and ``also``: why the fall-backs failed too."""

    phase: str
    cause: Failure | None = None
    detail: str = ""
    where: str = ""
    label_detail: str | None = None
    also: str = ""

    def __str__(self) -> str:
        head = f"{self.phase} {self.where}" if self.where else self.phase
        inner = str(self.cause) if self.cause is not None else self.detail
        return (f"{head}: {inner}" if inner else head) + self.also

    @property
    def label(self) -> str:
        if self.cause is not None:
            inner = self.cause.label
        else:
            inner = self.detail if self.label_detail is None else self.label_detail
        return f"{self.phase}: {inner}" if inner else self.phase


@dataclass(frozen=True)
class RealisationFailure:
    """Every strategy tried on a step, each with its failure, in the order tried."""

    attempts: tuple[tuple[str, StepFailure], ...]

    def __str__(self) -> str:
        return "; ".join(f"{strategy}: {failure}" for strategy, failure in self.attempts)

    @property
    def label(self) -> str:
        return "; ".join(f"{strategy}: {failure.label}" for strategy, failure in self.attempts)
