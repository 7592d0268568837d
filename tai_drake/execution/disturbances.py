"""Disturbances: the world not holding still while the robot executes its plan.

A person moves a box the plan has not reached yet, a held object slips out of the gripper, a door swings
back. Each is drawn before the run from a ``numpy.random.Generator`` (so a seed gives the same ones on any
machine) and applied to the simulated plant at its time, between two simulation segments:

- ``displace``: a task object nobody holds at that moment (and no door) slides 5-20 cm over its support and
  turns by up to 45 deg; the move is kept only where the object stays supported and touches nothing (tried
  in four directions, else not applied and said so);
- ``drop_held``: the object in the gripper leaves it and is set back where it was picked up from;
- ``reopen_door``: a door nobody holds swings 30-70 % of the way back to its start angle (less, down to a
  quarter of that, where the full swing would meet the robot or an object; else not applied).

What actually happened is an :class:`AppliedDisturbance` (the object's pose before and after).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from tai_drake.execution.trajectory import ExecutionPlan
from tai_drake.poses import yaw_of
from tai_drake.scenario import Scenario
from tai_drake.state import State

KINDS = ("displace", "drop_held", "reopen_door")
DISPLACEMENT_RANGE = (0.05, 0.20)  # m
MAX_TURN = math.radians(45.0)
REOPEN_SHARE = (0.3, 0.7)
MARGIN_S = 0.5  # s kept between a disturbance and the start, the end or a grasp event of the plan


@dataclass(frozen=True)
class Disturbance:
    """One disturbance, drawn before the run: what, when (s of the plan's time), to which object, how much."""

    kind: str
    time_s: float
    object: str
    distance: float = 0.0  # m (displace)
    direction: float = 0.0  # rad, world frame (displace)
    turn: float = 0.0  # rad about the vertical (displace)
    share: float = 0.0  # of the way back to the start angle (reopen_door)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "time_s": round(self.time_s, 4), "object": self.object,
                "distance": round(self.distance, 4), "direction": round(self.direction, 4),
                "turn": round(self.turn, 4), "share": round(self.share, 4)}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> Disturbance:
        return Disturbance(str(d["kind"]), float(d["time_s"]), str(d["object"]), float(d.get("distance", 0.0)),
                           float(d.get("direction", 0.0)), float(d.get("turn", 0.0)), float(d.get("share", 0.0)))


@dataclass(frozen=True)
class AppliedDisturbance:
    """What a disturbance did in the simulation: the object's pose before and after (``applied`` False and
    ``why_not`` when it could not be applied, e.g. no free spot on the support)."""

    disturbance: Disturbance
    applied: bool
    before: RigidTransform
    after: RigidTransform
    why_not: str = ""

    @property
    def moved(self) -> float:
        return float(np.linalg.norm(self.after.translation() - self.before.translation()))

    @property
    def turned_deg(self) -> float:
        R = self.before.rotation().inverse() @ self.after.rotation()
        return float(np.degrees(np.arccos(np.clip((np.trace(R.matrix()) - 1.0) / 2.0, -1.0, 1.0))))

    def summary(self) -> str:
        d = self.disturbance
        if not self.applied:
            return f"{d.kind} {d.object} at t={d.time_s:.0f} s not applied ({self.why_not})"
        what = {"displace": f"{d.object} moved {100 * self.moved:.0f} cm",
                "drop_held": f"{d.object} taken from the gripper",
                "reopen_door": f"{d.object} swung back {self.turned_deg:.0f} deg"}[d.kind]
        return f"{what} at t={d.time_s:.0f} s"

    def to_dict(self) -> dict[str, Any]:
        def pose(X: RigidTransform) -> dict[str, Any]:
            return {"xyz": [round(float(v), 4) for v in X.translation()], "yaw_deg": round(math.degrees(yaw_of(X)), 2)}
        return {**self.disturbance.to_dict(), "applied": self.applied, "why_not": self.why_not,
                "before": pose(self.before), "after": pose(self.after), "moved_m": round(self.moved, 4),
                "turned_deg": round(self.turned_deg, 2), "summary": self.summary()}


def held_at(plan: ExecutionPlan, t: float, margin: float = 0.0) -> set[str]:
    """The objects in a gripper at ``t`` (within ``margin`` of a grasp interval counts as held)."""
    return {g.object for g in plan.grasps if g.t_grasp - margin <= t <= g.t_release + margin}


def sample_disturbances(scenario: Scenario, plan: ExecutionPlan, count: int, rng: np.random.Generator,
                        kinds: Sequence[str] = KINDS) -> list[Disturbance]:
    """``count`` disturbances at random times of the plan, each of a kind possible then, in time order."""
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise ValueError(f"unknown disturbance kinds {unknown}; known: {', '.join(KINDS)}")
    hinged = {o.name for o in scenario.objects if o.hinge is not None}
    free = [n for n in scenario.movable_objects if n not in hinged]
    t0, t1 = plan.trajectory.start_time + MARGIN_S, plan.end_time - MARGIN_S
    out: list[Disturbance] = []
    for _ in range(count):
        for _attempt in range(50):
            t = float(rng.uniform(t0, t1))
            held = held_at(plan, t, MARGIN_S)
            options = {"displace": [n for n in free if n not in held_at(plan, t, 1.0)],
                       "drop_held": [n for n in free if n in held_at(plan, t) and n in held
                                     and all(abs(t - e) > MARGIN_S for g in plan.grasps if g.object == n
                                             for e in (g.t_grasp, g.t_release))],
                       "reopen_door": [n for n in sorted(hinged) if n not in held]}
            possible = [k for k in kinds if options[k]]
            if possible:
                kind = possible[int(rng.integers(len(possible)))]
                names = options[kind]
                name = names[int(rng.integers(len(names)))]
                out.append(Disturbance(kind, t, name, float(rng.uniform(*DISPLACEMENT_RANGE)),
                                       float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(-MAX_TURN, MAX_TURN)),
                                       float(rng.uniform(*REOPEN_SHARE))))
                break
    return sorted(out, key=lambda d: d.time_s)


def displaced(X: RigidTransform, distance: float, direction: float, turn: float) -> RigidTransform:
    """``X`` slid ``distance`` along the world heading ``direction`` and turned ``turn`` about its vertical."""
    p = X.translation() + distance * np.array([math.cos(direction), math.sin(direction), 0.0])
    return RigidTransform(RotationMatrix.MakeZRotation(turn) @ X.rotation(), p)


def riders(planning_world, state: State, name: str, movable: Sequence[str]) -> list[str]:
    """The objects resting on ``name`` in ``state`` (a lid on its box): supported with it there, not without."""
    w = planning_world
    w.set_state(state)
    supported = [o for o in movable if o != name and w.is_supported(o)]
    away = RigidTransform(state.pose(name).rotation(), state.pose(name).translation() + [0.0, 0.0, -10.0])
    w.set_state(state.with_object(name, away))
    return [o for o in supported if not w.is_supported(o)]


def free_displacement(planning_world, state: State, d: Disturbance, riding: Sequence[str] = ()
                      ) -> RigidTransform | None:
    """Where a ``displace`` disturbance puts its object in ``state`` (what rides on it moved alike): its
    direction first, then turned by 90 deg at a time; the first pose where it is supported and it and its
    riders touch nothing else, else None."""
    w = planning_world
    X0 = state.pose(d.object)
    for k in range(4):
        X = displaced(X0, d.distance, d.direction + k * math.pi / 2, d.turn)
        w.set_state(carried_along(state, d.object, X, riding))
        if w.is_supported(d.object) and not touches_robot(w, [d.object, *riding]) and not [
                c for c in w.object_contacts([d.object, *riding]) if {c.a, c.b} - {d.object, *riding}]:
            return X
    return None


def carried_along(state: State, name: str, X: RigidTransform, riding: Sequence[str]) -> State:
    """``state`` with ``name`` at ``X`` and each rider moved by the same rigid motion."""
    motion = X @ state.pose(name).inverse()
    out = state.with_object(name, X)
    for o in riding:
        out = out.with_object(o, motion @ state.pose(o))
    return out


def turn_back(X_now: RigidTransform, X_start: RigidTransform, share: float) -> float:
    """The hinge turn (rad about the vertical) that takes a door ``share`` of the way back to its start."""
    gap = math.atan2(math.sin(yaw_of(X_start) - yaw_of(X_now)), math.cos(yaw_of(X_start) - yaw_of(X_now)))
    return share * gap


GRASP_CAPTURE = 0.03  # m: a closing gripper catches its object within this of where the plan holds it


class Disturber:
    """Applies a run's disturbances to the simulation as their times come, and keeps what they did."""

    def __init__(self, world, plan: ExecutionPlan, disturbances: Sequence[Disturbance], planning_world=None):
        self.world, self.plan, self.planning_world = world, plan, planning_world
        self.episode_start = plan.start_state  # where a swung-back door returns toward
        self.pending = sorted(disturbances, key=lambda d: d.time_s)
        self.applied: list[AppliedDisturbance] = []
        self.missed_grasps: list[str] = []
        self.picked_from: dict[str, RigidTransform] = {}
        hinged = set(world.models.hinges)
        self.movable = [n for n in world.scenario.movable_objects if n not in hinged]

    def rebind(self, world, plan: ExecutionPlan) -> None:
        """Go on striking ``plan`` running in ``world`` (a closed loop's next segment): the disturbances
        still pending, and what is held and where it was picked up from, carry over."""
        self.world, self.plan = world, plan

    def next_time(self) -> float:
        return self.pending[0].time_s if self.pending else math.inf

    def grasp_closes(self, context, index: int) -> bool:
        """Whether grasp ``index`` catches its object (noting where it was picked up from), else a miss."""
        g = self.plan.grasps[index]
        if self.world.weld_gap(context, index, g.X_GO) > GRASP_CAPTURE:
            self.missed_grasps.append(g.object)
            return False
        if g.object not in self.plan.metadata.get("held_at_start", ()):  # a hold going on keeps where it began
            self.picked_from[g.object] = self.world.object_pose(context, g.object)
        return True

    def apply_due(self, context, t: float) -> None:
        while self.pending and self.pending[0].time_s <= t + 1e-9:
            self.applied.append(self._apply(context, self.pending.pop(0), t))

    def _apply(self, context, d: Disturbance, t: float) -> AppliedDisturbance:
        w = self.world
        X0 = w.object_pose(context, d.object)
        if self.planning_world is not None:  # the planner's robot is the simulated one, joint for joint
            self.planning_world.set_robot_positions(w.robot_positions(context))
        margin = {"displace": 1.0, "reopen_door": MARGIN_S}.get(d.kind)  # as sample_disturbances chose them
        if margin is not None and d.object in held_at(self.plan, t, margin) | self.world.held(context):
            return AppliedDisturbance(d, False, X0, X0, "in the gripper now")
        if d.kind == "displace":
            now, riding = w.state(context), []
            if self.planning_world is not None:
                riding = riders(self.planning_world, now, d.object, self.movable)
                X = free_displacement(self.planning_world, now, d, riding)
            else:
                X = displaced(X0, d.distance, d.direction, d.turn)
            if X is None:
                return AppliedDisturbance(d, False, X0, X0, "no free spot on its support")
            moved = carried_along(now, d.object, X, riding)
            for o in (d.object, *riding):
                w.set_object_pose(context, o, moved.pose(o))
        elif d.kind == "drop_held":
            active = [i for i, g in enumerate(self.plan.grasps)
                      if g.object == d.object and g.t_grasp <= t <= g.t_release and d.object in self.picked_from]
            if not active or d.object not in w.held(context):
                return AppliedDisturbance(d, False, X0, X0, "not in the gripper")
            w.set_weld(context, active[0], False)
            w.set_object_pose(context, d.object, self.picked_from[d.object])
        else:
            X_start = self.episode_start.pose(d.object)
            turn = turn_back(X0, X_start, d.share)
            if abs(turn) < math.radians(3.0):
                return AppliedDisturbance(d, False, X0, X0, "the door is where it started")
            if not self._swing(context, d.object, turn, X0, X_start):
                return AppliedDisturbance(d, False, X0, X0, "it would swing into the robot or an object")
        return AppliedDisturbance(d, True, X0, w.object_pose(context, d.object))

    def _swing(self, context, name: str, turn: float, X0: RigidTransform, X_start: RigidTransform) -> bool:
        """Swing the door ``turn`` back toward ``X_start`` (or a half, a quarter of it where the full swing
        meets something); False, the door left as it was, when every swing does."""
        w, angle0 = self.world, self.world.hinge_angle(context, name)
        for scale in (1.0, 0.5, 0.25):
            w.set_hinge_angle(context, name, angle0 + scale * turn)
            X = w.object_pose(context, name)
            if abs(turn_back(X, X_start, 1.0)) > abs(turn_back(X0, X_start, 1.0)):
                w.set_hinge_angle(context, name, angle0 - scale * turn)  # the hinge axis points down
                X = w.object_pose(context, name)
            if self.planning_world is None or self._clear(w.state(context), name):
                return True
        w.set_hinge_angle(context, name, angle0)
        return False

    def _clear(self, state: State, name: str) -> bool:
        """``name`` touches neither another object nor the robot in ``state``."""
        pw = self.planning_world
        pw.set_state(state, robot_base=False)
        return not pw.object_contacts([name]) and not touches_robot(pw, [name])


def touches_robot(planning_world, names: Sequence[str]) -> bool:
    """Whether the robot, as the planning world holds it, penetrates any of the objects ``names``."""
    return any({c.a, c.b} & set(names) for c in planning_world.robot_contacts())
