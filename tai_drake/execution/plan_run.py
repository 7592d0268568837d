"""One execution plan driving one simulation world, advanced in segments.

Between two segments (``scenario.simulation.monitor_period_s`` apart, and at every grasp event and
disturbance) the run switches grasp welds on at ``t_grasp`` and off at ``t_release``, applies the
disturbances that are due, and lets its ``RunWatch`` check tracking, NaNs and contacts. An ``observe`` hook,
called at its own period, may stop the run early (the closed loop's execution monitor does). ``execute``
runs a single plan to its end; a closed-loop episode runs several, each continuing from the state the
previous one stopped in.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from tai_drake.execution.disturbances import Disturber
from tai_drake.execution.run_watch import RunWatch
from tai_drake.execution.trajectory import ExecutionPlan, GraspEvent
from tai_drake.world.simulation_world import SIDES, SimulationWorld

FINGER_SPEED = 0.1  # m/s, the URDF velocity limit of the finger joints: the close/open ramp rate


@dataclass(frozen=True)
class Advance:
    """Where ``PlanRun.advance`` stopped: the time, a divergence (and why), or what ``observe`` returned."""

    t: float
    diverged: bool = False
    reason: str = ""
    observed: Any = None  # the observe hook's verdict that stopped the run (None: it did not)


class PlanRun:
    """``plan`` commanded to ``world`` and simulated from ``context`` (its time is where the run starts)."""

    def __init__(self, world: SimulationWorld, plan: ExecutionPlan, context, watch: RunWatch, *,
                 settle_s: float, check_interval: float, disturber: Disturber | None = None,
                 realtime: bool = False):
        self.world, self.plan, self.context, self.watch = world, plan, context, watch
        self.disturber, self.check_interval = disturber, check_interval
        traj = plan.trajectory
        self.t_end = traj.end_time + settle_s
        world.set_command(hold_after(traj.polynomial, settle_s + 1.0),
                          hold_after(finger_command(plan, world, self.t_end), 1.0))
        self.events = grasp_events(plan)
        t0 = context.get_time()
        self.k = sum(1 for e in self.events if e[0] < t0 - 1e-9)
        self.simulator = world.simulator(context)
        self.simulator.set_target_realtime_rate(1.0 if realtime else 0.0)

    @property
    def t(self) -> float:
        return self.context.get_time()

    def advance(self, t_until: float | None = None, *, max_tracking_error: float = 0.1,
                observe: Callable[[Any, float], Any] | None = None, observe_period: float = 0.1,
                progress: Callable[[float, float], None] | None = None) -> Advance:
        """Simulate to ``t_until`` (default: the plan's end and its settling), unless the run diverges or
        ``observe(context, t)`` returns something other than None (called every ``observe_period`` s)."""
        t_until = self.t_end if t_until is None else min(t_until, self.t_end)
        t = self.t
        next_progress, next_observe = t, t + observe_period
        while t < t_until - 1e-9:
            while self.k < len(self.events) and self.events[self.k][0] <= t + 1e-9:
                self._switch_weld(self.events[self.k])
                self.k += 1
            t_next = min(t + self.check_interval, t_until,
                         self.events[self.k][0] if self.k < len(self.events) else math.inf,
                         self.disturber.next_time() if self.disturber is not None else math.inf)
            try:
                self.simulator.AdvanceTo(t_next)
            except RuntimeError as e:
                return Advance(t, True, f"simulator failed at t = {t:.3f} s: {str(e).splitlines()[0]}")
            t = t_next
            if self.disturber is not None:
                self.disturber.apply_due(self.context, t)
            reason = self.watch.check(self.context, t, max_tracking_error)
            if reason:
                return Advance(t, True, reason)
            if progress is not None and t >= next_progress:
                progress(t, self.t_end)
                next_progress = t + 0.5
            if observe is not None and t >= next_observe - 1e-9:
                next_observe = t + observe_period
                verdict = observe(self.context, t)
                if verdict is not None:
                    return Advance(t, observed=verdict)
        return Advance(t)

    def _switch_weld(self, event: tuple[float, int, bool]) -> None:
        """A grasp closes (weld on) or opens (off); under disturbances only on an object still in the hand."""
        _t, i, on = event
        if on and self.disturber is not None and not self.disturber.grasp_closes(self.context, i):
            return
        self.world.set_weld(self.context, i, on)


def grasp_events(plan: ExecutionPlan) -> list[tuple[float, int, bool]]:
    """(time, grasp index, weld on?) of every grasp closing and opening, in time order."""
    return sorted([(g.t_grasp, i, True) for i, g in enumerate(plan.grasps)]
                  + [(g.t_release, i, False) for i, g in enumerate(plan.grasps) if math.isfinite(g.t_release)])


# ------------------------------------------------------------------------------------------- commands


def hold_after(pp: PiecewisePolynomial, hold: float) -> PiecewisePolynomial:
    """``pp`` followed by a constant segment, so Drake's evaluation past the end has zero velocity."""
    out = copy.copy(pp)
    end = pp.value(pp.end_time())
    out.ConcatenateInTime(PiecewisePolynomial.FirstOrderHold(
        [pp.end_time(), pp.end_time() + hold], np.hstack([end, end])))
    return out


def finger_command(plan: ExecutionPlan, world: SimulationWorld, t_end: float) -> PiecewisePolynomial:
    """Finger positions (rows r, l): the planned ones, closed onto the object from ``t_grasp`` and opened back
    at ``t_release``, ramped at the fingers' speed limit (a grasp that starts closed, as a segment continuing
    a hold does, starts at its target)."""
    traj = plan.trajectory
    t0 = traj.start_time
    times = set(np.arange(t0, t_end, 0.05).tolist()) | set(traj.times.tolist()) | {t_end}
    events: list[tuple[GraspEvent, float]] = []
    for g, weld in zip(plan.grasps, world.welds, strict=True):
        events.append((g, weld.finger_target))
        for t in (g.t_grasp, g.t_release):
            if math.isfinite(t):
                times |= {t, t + _ramp(1.0), t + 0.5 * _ramp(1.0)}
    ts = np.unique(np.round([t for t in times if t0 <= t <= t_end], 6))
    values = np.zeros((2, len(ts)))
    closed = set(plan.metadata.get("held_at_start", ()))
    for k, side in enumerate(SIDES):
        col = world.layout.gripper_indices[side][0]
        planned = traj.sample(ts)[:, col]
        mine = [(g, target, g.object in closed and g.t_grasp <= t0 + 1e-9) for g, target in events
                if g.side == side]
        for i, t in enumerate(ts):
            values[k, i] = _finger_value(t, planned[i], mine, traj, col)
    return PiecewisePolynomial.FirstOrderHold(ts, values)


def _ramp(distance: float) -> float:
    return max(0.05, abs(distance) / FINGER_SPEED)


def _finger_value(t: float, planned: float, grasps, traj, col: int) -> float:
    for g, target, closed in grasps:
        if t < g.t_grasp:
            continue
        start = target if closed else float(traj.value(g.t_grasp)[col])
        if t < g.t_release:
            s = min(1.0, (t - g.t_grasp) / _ramp(start - target))
            return start + s * (target - start)
        after = float(traj.value(g.t_release)[col])
        s = (t - g.t_release) / _ramp(after - target)
        if s < 1.0:
            return target + s * (after - target)
    return planned
