"""Execution monitoring: the state the robot observes, against the one its plan expects at that time.

The observation is the simulated plant's object poses passed through the tracker noise the simulated
teacher is recorded with (white and slowly wandering pose noise, ``demos.tracker_noise``), so the closed
loop never reads ground truth exactly; fixed furniture is the map and is not observed; the robot's own
joints are its encoders. The expectation comes from the plan's steps: an object rests where the step
before left it, the step's own object sits in the gripper at its grasp pose from ``t_grasp`` to
``t_release`` and at its planned place once it has settled. A difference beyond the tolerances is a
:class:`Deviation`: an object moved, a grasp lost, a place missed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation

from tai_drake.demos.teacher_settings import DEFAULT_SETTINGS, TeacherSettings
from tai_drake.demos.tracker_noise import noisy
from tai_drake.planning.motion_plan import StepMotion, concatenate_motions
from tai_drake.planning.plan import Plan
from tai_drake.poses import rotation_distance
from tai_drake.state import State

DEVIATION_KINDS = ("moved", "grasp_lost", "place_missed", "unfinished")
GRASP_GRACE_S = 0.3  # s after a grasp closes before the object must sit at its grasp pose in the hand
SETTLE_S = 0.5  # s after a release before the placed object must rest at its planned place


@dataclass(frozen=True)
class MonitorTolerances:
    """How far the observed state may differ from the planned one before the loop acts; well above the
    tracker's noise (3 mm, 1 deg per axis, plus a 1.5 mm wander), well below the smallest disturbance."""

    position_m: float = 0.03
    angle_deg: float = 8.0
    grasp_m: float = 0.03  # the held object from its grasp pose in the tool frame
    period_s: float = 0.1  # how often the state is observed during a step


@dataclass(frozen=True)
class Deviation:
    """What the monitor saw differ from the plan: which object, how (``DEVIATION_KINDS``; ``unfinished``: the
    plan ran to its end and the observed state falls short of the intention), when, how much."""

    kind: str
    object: str
    t: float  # s of simulated time
    step: int  # index of the plan step under way
    offset_m: float
    angle_deg: float

    def summary(self) -> str:
        turned = self.offset_m < 0.01  # a door swung on its hinge: its origin barely moves
        what = {"moved": f"{self.object} {'turned' if turned else 'moved'} "
                         + (f"{self.angle_deg:.0f} deg" if turned else f"{100 * self.offset_m:.0f} cm"),
                "grasp_lost": f"{self.object} lost from the gripper",
                "place_missed": f"{self.object} placed {100 * self.offset_m:.0f} cm off",
                "unfinished": "the plan ended short of the intention"}[self.kind]
        return f"{what} at t={self.t:.0f} s"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "object": self.object, "t": round(self.t, 3), "step": self.step,
                "offset_m": round(self.offset_m, 4), "angle_deg": round(self.angle_deg, 2),
                "summary": self.summary()}


@dataclass(frozen=True)
class StepWindow:
    """One plan step on the execution's clock: when it starts and ends, when its object is held, and the
    states it goes between."""

    index: int
    object: str
    side: str
    t_start: float
    t_end: float
    t_grasp: float
    t_release: float
    X_GO: RigidTransform
    before: State
    after: State
    riders: frozenset[str] = frozenset()  # other objects the step moves along with its own (a lid on its box)
    template: str = ""  # the object the step's goal is relative to (its own name: the self template)

    def holds(self, t: float) -> bool:
        return self.t_grasp <= t < self.t_release


def step_windows(plan: Plan, t0: float = 0.0) -> list[StepWindow]:
    """The plan's steps on the clock ``execution_plan_from`` gives them, shifted to start at ``t0``."""
    steps = [s for s in plan.steps if isinstance(s.payload, StepMotion)]
    _times, _q, starts = concatenate_motions([s.payload for s in steps])
    out = []
    for i, (step, (m, t)) in enumerate(zip(steps, starts, strict=True)):
        a = t0 + t
        riders = frozenset(n for n in step.state_before.names if n != m.object
                           and _moved(step.state_before.pose(n), step.state_after.pose(n)))
        out.append(StepWindow(i, m.object, m.side, a, a + m.duration, a + m.t_grasp, a + m.t_release,
                              RigidTransform(m.X_GO), step.state_before, step.state_after, riders,
                              step.template))
    return out


def plan_needs(windows: Sequence[StepWindow], name: str, t: float) -> bool:
    """Whether a step of ``windows`` not yet past its release at ``t`` moves ``name`` or places its own
    object relative to it: a goal beside the bowl moves with the bowl, so a moved bowl changes the plan."""
    return any(name in (w.object, w.template) and t < w.t_release for w in windows if w.t_end > t)


class Observer:
    """The robot's view of the scene: each movable object's simulated pose through the tracker's noise. A
    door is seen on its hinge (the robot knows where its hinges are): its noise is an angle about it."""

    def __init__(self, movable: Sequence[str], rng: np.random.Generator,
                 settings: TeacherSettings = DEFAULT_SETTINGS):
        self.movable, self.rng, self.s = tuple(movable), rng, settings

    def observe(self, truth: State, t: float,
                hinges: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None) -> State:
        """``truth`` as tracked at ``t``; ``hinges``: door -> (a point on its hinge, its axis), world frame."""
        s, objects, hinges = self.s, dict(truth.objects), hinges or {}
        for name in self.movable:
            if name in hinges:
                objects[name] = _turned_about(truth.pose(name), *hinges[name],
                                              float(self.rng.normal(0.0, math.radians(s.sigma_rot_object_deg))))
                continue
            T = noisy(truth.pose(name).GetAsMatrix4()[None], np.array([t]), s.sigma_object,
                      math.radians(s.sigma_rot_object_deg), s.drift_position, math.radians(s.drift_rotation_deg),
                      self.rng)[0]
            objects[name] = RigidTransform(T)
        return State(objects, truth.base, truth.torso)


    def estimate(self, truth: State, t: float, hinges: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
                 frames: int = 30) -> State:
        """The state to plan from, seen while the robot stands still: ``frames`` tracker frames (30 Hz) of
        the same scene averaged (positions by their mean, orientations by ``Rotation.mean``). One frame's
        tilt of a degree or two puts a lid into its box for the planner's collision and support checks."""
        seen = [self.observe(truth, t + i / 30.0, hinges) for i in range(frames)]
        objects = dict(truth.objects)
        for name in self.movable:
            poses = [x.pose(name) for x in seen]
            R = Rotation.from_matrix([X.rotation().matrix() for X in poses]).mean().as_matrix()
            objects[name] = RigidTransform(RotationMatrix(R), np.mean([X.translation() for X in poses], axis=0))
        return State(objects, truth.base, truth.torso)


def _turned_about(X: RigidTransform, point: np.ndarray, axis: np.ndarray, angle: float) -> RigidTransform:
    """``X`` turned by ``angle`` about the line through ``point`` along ``axis``."""
    from pydrake.common.eigen_geometry import AngleAxis

    R = RotationMatrix(AngleAxis(angle, axis / np.linalg.norm(axis)))
    return RigidTransform(R @ X.rotation(), point + R.multiply(X.translation() - point))


def pose_offset(a: RigidTransform, b: RigidTransform) -> tuple[float, float]:
    """Distance (m) and rotation angle (deg) between two poses."""
    return (float(np.linalg.norm(a.translation() - b.translation())),
            float(np.degrees(rotation_distance(a.rotation().matrix(), b.rotation().matrix()))))


class ExecutionMonitor:
    """Compares an observed state with the plan's expectation at its time (``check``)."""

    def __init__(self, windows: Sequence[StepWindow], movable: Sequence[str],
                 tolerances: MonitorTolerances | None = None):
        self.windows, self.movable = list(windows), tuple(movable)
        self.tol = tolerances or MonitorTolerances()
        self.accepted: dict[str, RigidTransform] = {}

    def accept(self, name: str, X_WO: RigidTransform) -> None:
        """Expect ``name`` resting at ``X_WO`` from now on (a deviation the plan can live with)."""
        self.accepted[name] = X_WO

    def window_at(self, t: float) -> StepWindow | None:
        """The step under way at ``t`` (the last one after the plan's end; None before a plan with no step)."""
        for w in self.windows:
            if t < w.t_end:
                return w
        return self.windows[-1] if self.windows else None

    def check(self, observed: State, tools: Mapping[str, RigidTransform], t: float) -> Deviation | None:
        """The largest deviation of ``observed`` (tool poses ``tools`` by side) at ``t``, or None."""
        w = self.window_at(t)
        if w is None:
            return None
        worst: Deviation | None = None
        for name in self.movable:
            d = self._deviation(name, w, observed, tools, t)
            if d is not None and (worst is None or d.offset_m > worst.offset_m):
                worst = d
        return worst

    def _deviation(self, name: str, w: StepWindow, observed: State, tools, t: float) -> Deviation | None:
        X = observed.pose(name)
        if name == w.object and w.holds(t):
            if t < w.t_grasp + GRASP_GRACE_S:
                return None
            dp, da = pose_offset(X, tools[w.side] @ w.X_GO)
            return Deviation("grasp_lost", name, t, w.index, dp, da) if dp > self.tol.grasp_m else None
        if name == w.object and t >= w.t_release:
            if t < w.t_release + SETTLE_S:
                return None
            dp, da = pose_offset(X, self.accepted.get(name, w.after.pose(name)))
            kind = "place_missed"
        else:
            if name in w.riders:
                return None  # it rides along with the step's object (a lid on its box)
            dp, da = pose_offset(X, self.accepted.get(name, w.before.pose(name)))
            kind = "moved"
        if dp > self.tol.position_m or da > self.tol.angle_deg:
            return Deviation(kind, name, t, w.index, dp, da)
        return None


def _moved(a: RigidTransform, b: RigidTransform) -> bool:
    dp, da = pose_offset(a, b)
    return dp > 1e-4 or da > 0.01
