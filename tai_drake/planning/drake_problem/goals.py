"""Goals of the search: the template's sampled goals, sharpened (Psi climbed near the sample) and settled
where a robot would actually leave the object."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from tai_drake.planning.drake_problem.context import ContextPart
from tai_drake.planning.drake_problem.paths import same_place
from tai_drake.planning.goal_refinement import GoalRefinement, refine_goals, refine_on_arcs
from tai_drake.planning.problem import GoalOption
from tai_drake.poses import to_rigid_transform
from tai_drake.state import State

_REFINEMENT = GoalRefinement()  # sampled goals climb Psi (``goal_refinement``)
_ARC_TURN = 0.2  # rad: a door's goal climbs Psi along its arc within ~11 deg of the sampled angle


class Goals(ContextPart):
    """Goal sampling, sharpening and settling onto supports."""

    def sample_goals(self, state: State, action: str, template: str, rng: np.random.Generator
                     ) -> Sequence[GoalOption]:
        """The template's clustered goals. With ``lazy_goals`` they come as sampled and each is sharpened
        (``refine_goal``) only once the search selects it, from a seed of its own drawn here; else all are
        sharpened now."""
        goals = self.ctx.learned.task.sample_goals(state, action, template, self.config.goals.goal_samples, rng=rng)
        if self.config.goals.lazy_goals:
            return [GoalOption(state.with_object(action, g.pose), g.probability, g.pose,
                               pending=int(rng.integers(2**63))) for g in goals]
        out: list[GoalOption] = []
        for g, X in zip(goals, self.sharpened(state, action, [g.pose for g in goals], rng), strict=True):
            twin = next((i for i, o in enumerate(out) if same_place(o.goal_pose, X)), None)
            if twin is None:
                out.append(GoalOption(state.with_object(action, X), g.probability, X))
            else:  # two clusters climbed to one placement: one goal with both probabilities
                out[twin] = replace(out[twin], probability=out[twin].probability + g.probability)
        return out

    def refine_goal(self, parent_state: State, action: str, template: str, option: GoalOption) -> GoalOption:
        """A lazily sampled goal sharpened: Psi climbed near the sampled pose, then settled (``settle``)."""
        if option.pending is None:
            return option
        (X,) = self.sharpened(parent_state, action, [option.goal_pose], np.random.default_rng(option.pending))
        return GoalOption(parent_state.with_object(action, X), option.probability, X)

    def sharpened(self, state: State, action: str, poses: list[RigidTransform], rng: np.random.Generator
                   ) -> list[RigidTransform]:
        """Sampled goal poses after climbing Psi (``goal_refinement``; a door along its arc) and settling."""
        task = self.ctx.learned.task
        skill = self.ctx.learned.skills.get(action)
        arc = None if skill is None else skill.motion.articulation
        O_now = state.pose(action).GetAsMatrix4()
        scorer = task.placement_scorer(state, action)

        def score(_state: State, _obj: str, X: np.ndarray) -> np.ndarray:
            return scorer(X)

        if arc is not None:  # a door's goal is an angle on its arc
            refined = refine_on_arcs(state, action, O_now, arc.pivot, arc.axis,
                                     [arc.angle_of(O_now, X.GetAsMatrix4()) for X in poses], score,
                                     _ARC_TURN)
        else:
            refined = refine_goals(state, action, poses, score, rng, _REFINEMENT)
        return [self.settle(state, action, X) for X, _ in refined]

    def settle(self, state: State, action: str, X_goal: RigidTransform) -> RigidTransform:
        """Put a sampled goal where a robot would actually leave the object.

        Goal samples carry kernel noise in every dimension, also in those the demonstrations never varied:
        a door stays on the arc it was demonstrated to turn on (its learned articulation), an upright object
        stays upright (roll and pitch of the sample dropped), and an object put down rests on what is under
        it (its height settled by bisection over collision queries, within ``settle_range``).
        """
        X_now = state.pose(action)
        skill = self.ctx.learned.skills.get(action)
        if skill is not None and skill.motion.articulation is not None:  # a door turns on its learned axis
            return to_rigid_transform(skill.motion.on_arc(X_now.GetAsMatrix4(), X_goal.GetAsMatrix4()))
        R_now = X_now.rotation().matrix()
        p = X_goal.translation().copy()
        R = X_goal.rotation().matrix()
        if R_now[2, 2] > np.cos(np.deg2rad(5.0)):  # upright now: keep it upright, keep the heading
            R = RotationMatrix.MakeZRotation(float(np.arctan2(R[1, 0], R[0, 0]))).matrix()
        return self.rest_on_support(state, action, RigidTransform(RotationMatrix(R), p))

    def rest_on_support(self, state: State, action: str, X: RigidTransform) -> RigidTransform:
        w = self.world
        w.set_state(state, robot_base=False)
        w.set_robot_positions(self.ctx.q_start)
        tol = 5e-4

        def penetrates(dz: float) -> bool:
            w.set_object_pose(action, RigidTransform(X.rotation(), X.translation() + [0, 0, dz]))
            return bool(w.object_contacts([action], tolerance=tol))

        lo, hi = -self.config.goals.settle_range, self.config.goals.settle_range
        if penetrates(hi):
            return X  # blocked even when raised: leave it, check_goal will reject it
        if not penetrates(lo):
            return X  # nothing under it within reach of the settle: leave it, check_goal decides
        for _ in range(14):  # 160 mm / 2^14 ~ 0.01 mm
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if penetrates(mid) else (lo, mid)
        return RigidTransform(X.rotation(), X.translation() + [0, 0, hi + 1e-4])

