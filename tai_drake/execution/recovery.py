"""Stopping a step safely when the world deviates from the plan, before planning again.

Three ways, chosen by what the robot is doing when the deviation is seen (``choose_recovery``):

- ``finish``: it carries an object whose place the deviation does not touch, or it is already retreating
  from a place; the step runs to its end (its path is checked clear of the moved object first), so
  progress is kept;
- ``undo``: otherwise, the step is run backwards from where it is to where it began, along the path it
  came (planned and checked collision-free, so known to be safe), putting a held object back down at its
  grasp and retreating from it; a lost object is simply left;
- ``hold``: the robot stops where it is (nothing to undo).

The plans built here are ``ExecutionPlan`` s on the execution's clock, so a run continues with them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tai_drake.execution.monitoring import Deviation, StepWindow
from tai_drake.execution.trajectory import ExecutionPlan, GraspEvent, JointTrajectory
from tai_drake.state import State

RECOVERIES = ("finish", "undo", "hold")
STOP_S = 0.3  # s the robot holds before running a step backwards (it brakes from the planned speed)
PLACE_NEIGHBOURHOOD_M = 0.35  # a moved object this near a held object's planned place changes that place
PATH_STRIDE = 4  # every so many knots of the rest of a step are checked against the moved object


@dataclass(frozen=True)
class Recovery:
    """How the loop stops a step (``RECOVERIES``) and why that way."""

    kind: str
    step: int
    why: str

    def to_dict(self) -> dict[str, object]:
        return {"kind": self.kind, "step": self.step, "why": self.why}


def choose_recovery(d: Deviation, w: StepWindow, observed: State, path_clear) -> Recovery:
    """The safe stop for deviation ``d`` seen during step ``w``; ``path_clear(t_from, t_to, name)`` says
    whether the plan's path between those times (with what it holds) keeps clear of object ``name`` as
    observed."""
    if d.kind == "grasp_lost":
        return Recovery("undo", w.index, f"{d.object} is no longer in the gripper")
    if d.t >= w.t_end:
        return Recovery("hold", w.index, "the plan is over")
    if d.kind == "place_missed":
        return Recovery("finish", w.index, f"{d.object} is down; the retreat goes on")
    held = w.object if w.holds(d.t) else None
    if held is not None:
        goal = w.after.pose(held).translation()
        near = min(np.linalg.norm(observed.pose(d.object).translation() - goal),
                   np.linalg.norm(w.before.pose(d.object).translation() - goal))
        if near < PLACE_NEIGHBOURHOOD_M:
            return Recovery("undo", w.index, f"{d.object} is {100 * near:.0f} cm from where {held} goes")
        if not path_clear(d.t, w.t_end, d.object):
            return Recovery("undo", w.index, f"the rest of the carry meets {d.object}")
        return Recovery("finish", w.index, f"{held}'s place is clear of {d.object}")
    if d.t >= w.t_release:
        if path_clear(d.t, w.t_end, d.object):
            return Recovery("finish", w.index, "retreating from the place")
        return Recovery("hold", w.index, f"the retreat meets {d.object}")
    return Recovery("undo", w.index, f"{d.object} moved before the step's grasp")


def undo_plan(exec_plan: ExecutionPlan, w: StepWindow, t_now: float, q_now: np.ndarray,
              held: str | None) -> ExecutionPlan:
    """Step ``w`` run backwards from ``t_now`` (commanded positions) to its start, after a short stop at
    ``q_now``; ``held`` stays in the gripper until the reversed path is back at the grasp, and is released
    there."""
    traj = exec_plan.trajectory
    inner = traj.times[(traj.times > w.t_start + 1e-9) & (traj.times < t_now - 1e-9)]
    ts = np.concatenate([[w.t_start], inner, [t_now]])
    q = traj.sample(ts)[::-1]
    back = t_now + STOP_S + (t_now - ts[::-1])
    times = np.concatenate([[t_now], back])
    knots = np.vstack([q_now, q])
    grasps: tuple[GraspEvent, ...] = ()
    if held is not None:
        t_open = t_now + STOP_S + (t_now - w.t_grasp)
        grasps = (GraspEvent(held, w.side, t_now, t_open, w.X_GO),)
    return ExecutionPlan(JointTrajectory(times, knots), grasps, exec_plan.start_state, None,
                         {"recovery": "undo", "step": w.index, "held_at_start": [held] if held else []})


def hold_plan(exec_plan: ExecutionPlan, t_now: float, q_now: np.ndarray, held: str | None,
              w: StepWindow | None) -> ExecutionPlan:
    """The robot holding still at ``q_now`` for ``STOP_S`` (keeping what it holds)."""
    grasps: tuple[GraspEvent, ...] = ()
    if held is not None and w is not None:
        grasps = (GraspEvent(held, w.side, t_now, math.inf, w.X_GO),)
    return ExecutionPlan(JointTrajectory([t_now, t_now + STOP_S], np.vstack([q_now, q_now])), grasps,
                         exec_plan.start_state, None,
                         {"recovery": "hold", "held_at_start": [held] if held else []})


def continued(plan: ExecutionPlan, t0: float, q_now: np.ndarray, continuous: list[int]) -> ExecutionPlan:
    """A new plan (its clock from 0) moved onto the execution's clock at ``t0``, its continuous joints turned
    by whole turns to start where the robot is (the planner reads angles wrapped, the simulation does not)."""
    q = plan.trajectory.q.copy()
    turns = np.round((q_now[continuous] - q[0, continuous]) / (2 * math.pi))
    q[:, continuous] += 2 * math.pi * turns
    dt = t0 - plan.trajectory.start_time
    traj = JointTrajectory(plan.trajectory.times + dt, q, plan.trajectory.interpolation)
    grasps = tuple(GraspEvent(g.object, g.side, g.t_grasp + dt, g.t_release + dt, g.X_GO) for g in plan.grasps)
    return ExecutionPlan(traj, grasps, plan.start_state, plan.expected_final, dict(plan.metadata))
