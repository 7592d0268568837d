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
# how a carry can be realised, in the order tried: as learned (with its deviations), then the fall-backs
CARRIES = ("learned", "withdraw_then_carry", "withdraw_drive_place")


class Carry(ContextPart):
    """The learned carry and its variants."""

    def __init__(self, ctx: ProblemContext, tracker: Tracker, stands: Stands, fallbacks: CarryFallbacks):
        super().__init__(ctx)
        self.tracker, self.stands, self.fallbacks = tracker, stands, fallbacks

    def order(self, obj: str) -> tuple[str, ...]:
        """The carries in the order tried for ``obj``: ``CARRIES``, with the one named for this object
        (``first_carries``) moved ahead."""
        first = dict(self.config.first_carries).get(obj)
        if first not in CARRIES:
            return CARRIES
        return (first,) + tuple(c for c in CARRIES if c != first)

    def carry(self, s: StepInProgress, traj, X: list, bases: list[BasePose], here: BasePose, q_here: np.ndarray
              ) -> tuple[list, TrackResult, str]:
        """The carry's hand poses and tracking result (``s.carry`` names the carry that gave them), and why
        the fall-backs failed too ("" if not tried). A door is only carried as learned."""
        if s.skill.motion.articulation is not None:
            X, res = self.learned(s, X, bases, here, q_here)
            s.carry = "learned" if res.all_feasible else ""
            return X, res, ""
        learned, why = None, {}
        for kind in self.order(s.obj):
            if kind == "learned":
                learned = self.learned(s, X, bases, here, q_here)
                if learned[1].all_feasible:
                    s.carry = kind
                    return (*learned, "")
                continue
            out = self.fallback(kind, s, traj, q_here)
            if not isinstance(out, str):
                s.carry = kind
                return (*out, "")
            why[kind] = out
        X, res = learned
        also = (f" (withdraw, carry: {why['withdraw_then_carry']}; "
                f"withdraw, drive, place: {why['withdraw_drive_place']})")
        return X, res, also

    def learned(self, s: StepInProgress, X: list, bases: list[BasePose], here: BasePose, q_here: np.ndarray
                ) -> tuple[list, TrackResult]:
        """The learned carry, deviating as necessary: carried higher if the object scrapes by, the base
        following the hand or standing still if the learned base motion takes the gripper out of reach, a
        door's base stepping back from its hinge. The first feasible variant, else the last one tried."""
        skill, torso, carried = s.skill, s.torso, s.carried
        articulated = skill.motion.articulation is not None
        plans: list = [bases, "follow", [here] * len(X)]
        if articulated:  # the door swings into the base: step back from its hinge while pulling
            pivot = s.O_start @ np.append(skill.motion.articulation.pivot, 1.0)
            plans += [away_from(plan, pivot[:2], d) for d in _DOOR_STEP_BACKS
                      for plan in (bases, [here] * len(X))]
        tried: dict[tuple[bytes, float], TrackResult] = {}
        for base_plan in plans:
            if isinstance(base_plan, str):
                base_plan = self.stands.porter_bases(X, here, s.after, s.O_goal @ s.X_OG, s.obj)
                if base_plan is None:
                    continue
            key = np.array([b.as_array() for b in base_plan]).tobytes()
            for lift in (0.0,) if articulated else _CARRY_LIFTS:  # a door cannot be lifted
                if (key, lift) in tried:  # a base plan equal to one tried (a learned base standing still)
                    res = tried[key, lift]
                    continue
                X_lift = X if lift == 0.0 else lifted(X, lift)
                res = self.tracker.track_carry(X_lift, base_plan, torso, q_here, carried, exact=articulated)
                if res.all_feasible:
                    return X, res
                tried[key, lift] = res
        return X, res

    def fallback(self, kind: str, s: StepInProgress, traj, q_here: np.ndarray):
        """Fall-back carry ``kind``: (hand poses, tracking result), else why it failed."""
        skill, G0 = s.skill, traj.gripper[0]
        if kind == "withdraw_then_carry":
            return self.fallbacks.withdraw_then_carry(skill, s.O_start, s.O_goal, G0, q_here, s.torso, s.carried,
                                                      s.after)
        return self.fallbacks.withdraw_drive_place(skill, s.O_start, s.O_goal, G0, q_here, s.torso, s.carried,
                                                   s.before, s.after)
