"""The plan the search returns: steps of (action, template, goal) with their realized trajectories.

A plan is saved as JSON so a run can be inspected, replayed or executed later without re-planning. Poses
are ``xyz`` + quaternion ``wxyz``; a state is its object poses plus ``base`` (x, y, yaw) and ``torso``.
Step payloads are opaque: a payload with ``to_dict()`` is stored as that dict and turned back by the
``payload_loader`` given to :meth:`Plan.load`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydrake.math import RigidTransform

from tai_drake.atomic_files import write_json_atomic
from tai_drake.poses import from_pq, to_pq
from tai_drake.state import BasePose, State

PLAN_FORMAT = "tai_drake.plan"
PLAN_VERSION = 1


@dataclass(frozen=True)
class PlanStep:
    """Apply ``action`` (move that object) relative to ``template`` so that it ends at ``goal_pose``."""

    action: str
    template: str
    goal_pose: RigidTransform
    state_before: State
    state_after: State
    payload: Any = None


@dataclass(frozen=True)
class Plan:
    """The best feasible plan found, possibly empty (no-op from the start) or partial.

    ``complete`` means ``psi_final`` reached the problem's threshold; ``partial`` means the plan is
    feasible and does something useful but falls short of complete (e.g. "open the cabinet and stop").
    """

    steps: tuple[PlanStep, ...]
    psi_start: float
    psi_final: float
    total_cost: float
    feasible: bool
    complete: bool
    stats: dict = field(default_factory=dict)

    @property
    def objective(self) -> float:
        """The paper's objective Psi(s_T) - sum_t cost(a_t)."""
        return self.psi_final - self.total_cost

    @property
    def partial(self) -> bool:
        improved = len(self.steps) > 0 or self.psi_final > self.psi_start
        return self.feasible and improved and not self.complete

    @property
    def actions(self) -> tuple[tuple[str, str], ...]:
        """``(action, template)`` per step: the plan's symbolic skeleton."""
        return tuple((s.action, s.template) for s in self.steps)

    def __len__(self) -> int:
        return len(self.steps)

    # ------------------------------------------------------------------ JSON

    def to_dict(self) -> dict:
        return {
            "format": PLAN_FORMAT,
            "version": PLAN_VERSION,
            "psi_start": self.psi_start,
            "psi_final": self.psi_final,
            "total_cost": self.total_cost,
            "objective": self.objective,  # derived; written for readers, ignored on load
            "feasible": self.feasible,
            "complete": self.complete,
            "partial": self.partial,  # derived as well
            "steps": [_step_to_json(s) for s in self.steps],
            "stats": self.stats,
        }

    @staticmethod
    def from_dict(d: dict, payload_loader: Callable[[Any], Any] | None = None) -> Plan:
        """The inverse of ``to_dict``; a malformed document raises ``PlanFormatError`` naming the field."""
        if not isinstance(d, dict) or d.get("format") != PLAN_FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise PlanFormatError("format", f"not a plan file (format={got!r})")
        if d.get("version") != PLAN_VERSION:
            raise PlanFormatError("version", f"unsupported plan version {d.get('version')!r}")
        steps = d.get("steps")
        if not isinstance(steps, list):
            raise PlanFormatError("steps", "expected a list of steps")
        stats = d.get("stats", {})
        if not isinstance(stats, dict):
            raise PlanFormatError("stats", "expected a mapping")
        return Plan(
            steps=tuple(_step_from_json(s, payload_loader, f"steps[{i}]") for i, s in enumerate(steps)),
            psi_start=_number(d.get("psi_start"), "psi_start", finite=False),
            psi_final=_number(d.get("psi_final"), "psi_final", finite=False),
            total_cost=_number(d.get("total_cost"), "total_cost"),
            feasible=_flag(d.get("feasible"), "feasible"),
            complete=_flag(d.get("complete"), "complete"),
            stats=dict(stats),
        )

    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically (temp file in the same directory + ``os.replace``): readers never see half a plan."""
        return write_json_atomic(path, self.to_dict(), indent=1, allow_nan=True)

    @staticmethod
    def load(path: str | os.PathLike, payload_loader: Callable[[Any], Any] | None = None) -> Plan:
        """Read a saved plan; ``payload_loader`` maps each stored non-null payload back (default: keep it)."""
        with open(path, encoding="utf-8") as f:
            return Plan.from_dict(json.load(f), payload_loader)


class PlanFormatError(ValueError):
    """A plan document that cannot be a saved plan: ``field`` names where (``steps[1].goal_pose.wxyz``)."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field, self.problem = field, problem


def _number(v: Any, field: str, *, finite: bool = True) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise PlanFormatError(field, f"expected a number, got {v!r:.60}")
    if finite and not math.isfinite(v):
        raise PlanFormatError(field, f"{v} is not a finite number")
    if math.isnan(v):
        raise PlanFormatError(field, "NaN is not a number a plan can hold")
    return float(v)


def _numbers(v: Any, n: int, field: str) -> list[float]:
    if not isinstance(v, list) or len(v) != n:
        raise PlanFormatError(field, f"expected {n} numbers, got {v!r:.60}")
    return [_number(x, f"{field}[{i}]") for i, x in enumerate(v)]


def _flag(v: Any, field: str) -> bool:
    if not isinstance(v, bool):
        raise PlanFormatError(field, f"expected true or false, got {v!r:.60}")
    return v


def _text(v: Any, field: str) -> str:
    if not isinstance(v, str) or not v:
        raise PlanFormatError(field, f"expected a name, got {v!r:.60}")
    return v


def _mapping(v: Any, field: str) -> dict:
    if not isinstance(v, dict):
        raise PlanFormatError(field, f"expected a mapping, got {v!r:.60}")
    return v


# ---------------------------------------------------------------------- encoding helpers


def pose_to_json(X: RigidTransform) -> dict:
    """A pose as plain JSON (``xyz`` and ``wxyz``), the plan files' format."""
    p, q = to_pq(X)
    return {"xyz": [float(v) for v in p], "wxyz": [float(v) for v in q]}


QUATERNION_NORM_TOL = 1e-6  # saved quaternions are unit to round-off; anything else is not a rotation


def pose_from_json(d: dict, field: str = "pose") -> RigidTransform:
    """The inverse of ``pose_to_json``; a malformed pose raises ``PlanFormatError`` naming ``field``."""
    d = _mapping(d, field)
    xyz = _numbers(d.get("xyz"), 3, f"{field}.xyz")
    wxyz = _numbers(d.get("wxyz"), 4, f"{field}.wxyz")
    norm = math.sqrt(sum(v * v for v in wxyz))
    if abs(norm - 1.0) > QUATERNION_NORM_TOL:
        raise PlanFormatError(f"{field}.wxyz", f"quaternion of norm {norm:.6g}: a rotation's is 1")
    return from_pq(xyz, wxyz)


def state_to_json(s: State) -> dict:
    """A state as plain JSON (object poses, base, torso), the plan and result files' format."""
    return {
        "objects": {name: pose_to_json(X) for name, X in s.objects.items()},
        "base": [float(v) for v in s.base.as_array()],
        "torso": float(s.torso),
    }


def state_from_json(d: dict, field: str = "state") -> State:
    """The inverse of ``state_to_json``; a malformed state raises ``PlanFormatError`` naming ``field``."""
    d = _mapping(d, field)
    objects = {name: pose_from_json(p, f"{field}.objects.{name}")
               for name, p in _mapping(d.get("objects"), f"{field}.objects").items()}
    x, y, yaw = _numbers(d.get("base"), 3, f"{field}.base")
    return State(objects, BasePose(x, y, yaw), _number(d.get("torso"), f"{field}.torso"))


def _payload_to_json(payload: Any) -> Any:
    if payload is None:
        return None
    if hasattr(payload, "to_dict"):
        return payload.to_dict()
    json.dumps(payload)  # raises TypeError early for payloads JSON cannot hold
    return payload


def _step_to_json(s: PlanStep) -> dict:
    return {
        "action": s.action,
        "template": s.template,
        "goal_pose": pose_to_json(s.goal_pose),
        "state_before": state_to_json(s.state_before),
        "state_after": state_to_json(s.state_after),
        "payload": _payload_to_json(s.payload),
    }


def _step_from_json(d: dict, payload_loader: Callable[[Any], Any] | None, field: str = "step") -> PlanStep:
    d = _mapping(d, field)
    payload = d.get("payload")
    if payload is not None and payload_loader is not None:
        try:
            payload = payload_loader(payload)
        except PlanFormatError as e:
            raise PlanFormatError(f"{field}.payload.{e.field}", e.problem) from None
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
            raise PlanFormatError(f"{field}.payload", f"not a step trajectory ({type(e).__name__}: {e})") from None
    return PlanStep(
        action=_text(d.get("action"), f"{field}.action"),
        template=_text(d.get("template"), f"{field}.template"),
        goal_pose=pose_from_json(d.get("goal_pose"), f"{field}.goal_pose"),
        state_before=state_from_json(d.get("state_before"), f"{field}.state_before"),
        state_after=state_from_json(d.get("state_after"), f"{field}.state_after"),
        payload=payload,
    )


def plans_close(a: Plan, b: Plan, atol: float = 1e-9) -> bool:
    """Equality up to float round-off (poses pass through quaternions, so bitwise equality is too strict)."""
    return _close(a.to_dict(), b.to_dict(), atol)


def _close(x: Any, y: Any, atol: float) -> bool:
    if isinstance(x, dict) and isinstance(y, dict):
        return list(x) == list(y) and all(_close(x[k], y[k], atol) for k in x)
    if isinstance(x, list | tuple) and isinstance(y, list | tuple):
        return len(x) == len(y) and all(_close(u, v, atol) for u, v in zip(x, y, strict=True))
    if isinstance(x, bool) or isinstance(y, bool):
        return x == y
    if isinstance(x, int | float) and isinstance(y, int | float):
        return x == y or abs(float(x) - float(y)) <= atol
    return x == y
