"""Plan repair: the steps a plan still owes, done again from wherever the world now is.

When execution is disturbed, the plan's own remaining steps usually still say what to do: put the small box
into the box, wherever the box now stands. Each step's goal is kept in its template's frame, carried along
with the template's observed pose, checked lazily and realised in order; when the repaired plan realises
whole and ends in a complete state it is the answer, found in a few realisations instead of a tree
search. Anything less (a goal in collision, a step that does not realise, an end short of the intention)
returns None, and the caller searches as usual.

Only ``TaskProblem`` is called, as by the search; poses are Drake's (outside ``search/``, which imports no Drake).
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass, replace

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.planning.plan import Plan, PlanStep, pose_from_json, pose_to_json
from tai_drake.planning.problem import TaskProblem
from tai_drake.poses import rotation_distance
from tai_drake.state import State


@dataclass(frozen=True)
class RepairStep:
    """A step to do again: move ``action`` relative to ``template`` to ``X_TG``, the goal in the template's
    frame as the plan had it, or in the world frame (``in_world``). The self template's frame is the
    object where the step found it, which does not move with the object: its goal stays in the world
    frame. So does the goal of an object that turns on a joint (a door), whatever its template: that goal
    is an angle about the hinge, and carried along with a moved bowl it would leave the door's arc.
    ``strategy`` and ``carry``: the realisation strategy and the carry that realised the step ("" when its
    motion does not say)."""

    action: str
    template: str
    X_TG: RigidTransform
    strategy: str = ""
    carry: str = ""
    in_world: bool = False  # always True for the self template

    def __post_init__(self):
        if self.template == self.action:
            object.__setattr__(self, "in_world", True)

    @staticmethod
    def of(step: PlanStep, *, in_world: bool = False) -> RepairStep:
        how = (getattr(step.payload, "strategy", ""), getattr(step.payload, "carry", ""))
        if in_world or step.template == step.action:
            return RepairStep(step.action, step.template, step.goal_pose, *how, in_world=True)
        X_T = step.state_before.pose(step.template)
        return RepairStep(step.action, step.template, X_T.inverse() @ step.goal_pose, *how)

    def to_dict(self) -> dict:
        goal = "goal_in_world" if self.in_world else "goal_in_template"
        return {"action": self.action, "template": self.template, goal: pose_to_json(self.X_TG),
                "strategy": self.strategy, "carry": self.carry}

    @staticmethod
    def from_dict(d: dict) -> RepairStep:
        in_world = "goal_in_world" in d  # records from before it: the self template's goal is the world's
        X = pose_from_json(d["goal_in_world" if in_world else "goal_in_template"])
        return RepairStep(str(d["action"]), str(d["template"]), X, str(d.get("strategy", "")),
                          str(d.get("carry", "")), in_world)

    def goal(self, state: State) -> RigidTransform:
        """The goal with the template where ``state`` has it (a goal in the world frame: as it is)."""
        if self.in_world:
            return self.X_TG
        return state.pose(self.template) @ self.X_TG


def steps_to_redo(steps: Sequence[PlanStep], first: int, observed: State, position_m: float,
                  angle_deg: float, world_goals: Collection[str] = ()) -> tuple[RepairStep, ...]:
    """A disturbed plan's steps to do again: every step from ``first`` on, and each earlier one whose object
    ``observed`` no longer has where that step put it (in its template's frame, beyond ``position_m`` or
    ``angle_deg``) and that no later step moves. The objects ``world_goals`` (those that turn on a joint)
    keep their goals in the world frame: a door left open stays done when the bowl its goal was sampled
    beside is moved."""
    redo = []
    for i, step in enumerate(steps):
        r = RepairStep.of(step, in_world=step.action in world_goals)
        if i >= first:
            redo.append(r)
        elif not any(s.action == step.action for s in steps[i + 1:]):
            X, X_goal = observed.pose(step.action), r.goal(observed)
            dp = float(np.linalg.norm(X.translation() - X_goal.translation()))
            da = float(np.degrees(rotation_distance(X.rotation().matrix(), X_goal.rotation().matrix())))
            if dp > position_m or da > angle_deg:
                redo.append(r)
    return tuple(redo)


@dataclass(frozen=True)
class RepairOutcome:
    """What a repair came to: the plan (None when it failed) and, if it failed, at which step and why."""

    plan: Plan | None
    failed_step: int | None = None
    reason: str = ""


def repair(problem: TaskProblem, skeleton: Sequence[RepairStep]) -> RepairOutcome:
    """Check, then realise ``skeleton`` from the problem's start; a complete plan, or why not."""
    state = problem.initial_state
    steps: list[PlanStep] = []
    for r in skeleton:
        X = r.goal(state)
        after = state.with_object(r.action, X)
        verdict = problem.check_goal(state, r.action, r.template, after)
        if not verdict.feasible:
            return RepairOutcome(None, len(steps), verdict.reason or "infeasible goal")
        steps.append(PlanStep(r.action, r.template, X, state, after))
        state = after
    if not steps or not problem.is_complete(state):
        return RepairOutcome(None, None, "the repaired plan does not meet the intention")
    context, realised = None, []
    for i, step in enumerate(steps):
        real = problem.realize_step(context, step)
        if not real.feasible:
            return RepairOutcome(None, i, real.reason or "infeasible trajectory")
        realised.append(replace(step, payload=real.payload))
        context = real.end_context
    psi_start, psi_final = problem.score(problem.initial_state), problem.score(state)
    plan = Plan(tuple(realised), psi_start, psi_final, problem.action_cost * len(realised), True, True,
                {"repaired": len(realised)})
    return RepairOutcome(plan)
