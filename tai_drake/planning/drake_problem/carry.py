"""The manipulate phase: the learned carry, deviating as necessary (carried higher where the object scrapes
by, the base following the hand or standing still, stepping back from a door's hinge), then the carry's
fall-backs (``carry_fallbacks``)."""

from __future__ import annotations

import numpy as np

from tai_drake.planning.drake_problem.carry_fallbacks import CarryFallbacks
from tai_drake.planning.drake_problem.context import ContextPart, ProblemContext
from tai_drake.planning.drake_problem.paths import away_from, lifted
from tai_drake.planning.drake_problem.stands import Stands
from tai_drake.planning.drake_problem.step_builder import StepInProgress
from tai_drake.planning.drake_problem.tracking import Tracker
from tai_drake.state import BasePose
from tai_drake.world.kinematics import TrackResult

_CARRY_LIFTS = (0.0, 0.05, 0.10)  # m: extra height mid-carry tried when the path collides
# m: a base the swinging door would hit backs off its hinge by one of these while the hand pulls
_DOOR_STEP_BACKS = (0.04, 0.08, 0.12)


class Carry(ContextPart):
    """The learned carry and its variants."""

    def __init__(self, ctx: ProblemContext, tracker: Tracker, stands: Stands, fallbacks: CarryFallbacks):
        super().__init__(ctx)
        self.tracker, self.stands, self.fallbacks = tracker, stands, fallbacks

    def carry(self, s: StepInProgress, traj, X: list, bases: list[BasePose], here: BasePose, q_here: np.ndarray
              ) -> tuple[list, TrackResult, str]:
        """The carry's hand poses, its tracking result and why the fall-backs failed too ("" if not tried)."""
        skill, torso, carried = s.skill, s.torso, s.carried
        also = ""
        # deviate as necessary: carry higher if the object scrapes by; stand still if the learned
        # base motion takes the gripper out of reach
        articulated = skill.motion.articulation is not None
        plans: list = [bases, "follow", [here] * len(X)]
        if articulated:  # the door swings into the base: step back from its hinge while pulling
            pivot = s.O_start @ np.append(skill.motion.articulation.pivot, 1.0)
            plans += [away_from(plan, pivot[:2], d) for d in _DOOR_STEP_BACKS
                      for plan in (bases, [here] * len(X))]
        for base_plan in plans:
            if isinstance(base_plan, str):
                base_plan = self.stands.porter_bases(X, here, s.after, s.O_goal @ s.X_OG, s.obj)
                if base_plan is None:
                    continue
            for lift in (0.0,) if articulated else _CARRY_LIFTS:  # a door cannot be lifted
                X_lift = X if lift == 0.0 else lifted(X, lift)
                res = self.tracker.track_carry(X_lift, base_plan, torso, q_here, carried, exact=articulated)
                if res.all_feasible:
                    break
            if res.all_feasible:
                break
        if not res.all_feasible and not articulated:
            out = self.fallbacks.withdraw_then_carry(skill, s.O_start, s.O_goal, traj.gripper[0], q_here, torso,
                                                     carried, s.after)
            if isinstance(out, str):
                out_drive = self.fallbacks.withdraw_drive_place(skill, s.O_start, s.O_goal, traj.gripper[0], q_here,
                                                                torso, carried, s.before, s.after)
                if isinstance(out_drive, str):
                    also = f" (withdraw, carry: {out}; withdraw, drive, place: {out_drive})"
                out = out_drive
            if not isinstance(out, str):
                X, res = out
        return X, res, also
