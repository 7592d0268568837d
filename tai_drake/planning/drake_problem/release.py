"""The release phase: the hand holds still while the fingers open, then retreats (the learned retreat with
a straight start, else straight back out and up, the base still or backing under the hand)."""

from __future__ import annotations

import numpy as np

from tai_drake.planning.drake_problem.context import APPROACH_DISTANCE, DT, ContextPart, ProblemContext
from tai_drake.planning.drake_problem.paths import backing_bases, retreat, straight_initial_retreat
from tai_drake.planning.drake_problem.step_builder import StepInProgress
from tai_drake.planning.drake_problem.tracking import Tracker
from tai_drake.poses import to_rigid_transform
from tai_drake.state import BasePose
from tai_drake.world.kinematics import TrackResult


class Release(ContextPart):
    """Letting go and retreating."""

    def __init__(self, ctx: ProblemContext, tracker: Tracker):
        super().__init__(ctx)
        self.tracker = tracker

    def release(self, s: StepInProgress, traj, X: list, bases: list[BasePose], q_here: np.ndarray
                ) -> tuple[list, TrackResult]:
        """The retreat's hand poses and tracking result (the first option that is feasible, else the last)."""
        w, cfg = self.world, self.config
        # hold still while the fingers open (their URDF speed takes ~0.4 s): a retreat that starts at
        # once drags the still-closed fingers along a handle and pulls the released door with it
        n_open = int(np.ceil(cfg.release_dwell / DT))
        if n_open:
            s.builder.append("open", np.repeat(q_here[None], n_open, axis=0), np.full(n_open, DT))
        w.set_state(s.after, robot_base=False)
        straight = retreat(to_rigid_transform(traj.gripper[0]), DT)
        still = [BasePose.from_array(q_here[w.base_indices])] * len(straight)
        # fingers around a door's handle bar leave it only along the approach axis: a door, free on
        # its hinge once let go, would be dragged along by any sideways part of the learned retreat
        options = ([(straight, still), (X, bases), (straight, backing_bases(straight, still[0]))]
                   if s.skill.motion.articulation is not None
                   else [(straight_initial_retreat(X, to_rigid_transform(traj.gripper[0]),
                                                   APPROACH_DISTANCE), bases),
                         (straight, still), (straight, backing_bases(straight, still[0]))])
        for X, bases in options:  # deviate as necessary: back straight out along the approach, then up
            res = self.tracker.track_with_contact_window(X, bases, s.torso, q_here, s.obj, at_end=False)
            if res.all_feasible:
                break
        return X, res
