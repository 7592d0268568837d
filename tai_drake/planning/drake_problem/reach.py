"""The direct reach: a joint-space move to a pre-grasp and a straight approach, when the learned reach
scrapes past something."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.planning.drake_problem.context import APPROACH_DISTANCE, ContextPart, ProblemContext
from tai_drake.planning.drake_problem.paths import interpolated, joined, joint_steps
from tai_drake.poses import wrap_angle
from tai_drake.state import BasePose
from tai_drake.world.failures import Failure, FailureKind
from tai_drake.world.kinematics import TrackResult


class DirectReach(ContextPart):
    """The textbook reach from a stand."""

    def __init__(self, ctx: ProblemContext, tracker, posture):
        super().__init__(ctx)
        self.tracker, self.posture = tracker, posture

    def direct_reach(self, q: np.ndarray, stand: BasePose, torso: float, X_grasp: RigidTransform, obj: str
                      ) -> tuple[list[RigidTransform], TrackResult, BasePose]:
        """The reach as a manipulation textbook does it, when the learned one scrapes past something: the
        base moves in while the arm moves in joint space to a pre-grasp ``APPROACH_DISTANCE`` behind the
        grasp (IK, collision free), then the hand comes straight in along its approach axis.

        Bases tried: squarely facing the grasp from where the robot is (the arm straight ahead sweeps
        least past the object's neighbours), backed off 0 / 10 / 20 cm, then ``stand``. Returns the hand
        poses, the joint path and the base it ends at."""
        w, kin = self.world, self.kin
        X_pre = RigidTransform(X_grasp.rotation(), X_grasp.translation()
                               - APPROACH_DISTANCE * X_grasp.rotation().matrix()[:, 0])
        here = q[w.base_indices]
        facing = kin.base_seed(X_grasp, facing_from=here)
        ux, uy = np.cos(facing.yaw), np.sin(facing.yaw)
        bases = [BasePose(facing.x - d * ux, facing.y - d * uy, facing.yaw) for d in (0.0, 0.1, 0.2)] + [stand]
        fail: tuple[list[RigidTransform], TrackResult, BasePose] | None = None
        for base in bases:
            pre = kin.solve(X_pre, base=base, torso=torso, q_seed=q, restarts=1, rng=np.random.default_rng(0))
            if not pre.success:
                if fail is None:
                    fail = ([X_pre], TrackResult(q[None].copy(), np.zeros(1, bool), [replace(pre.failure or Failure(FailureKind.NO_SOLUTION), context="pre-grasp")]),
                            base)
                continue
            q_pre = pre.q.copy()
            q_pre[w.base_indices[2]] = here[2] + wrap_angle(q_pre[w.base_indices[2]] - here[2])
            qs, why = self.joint_path_via(q, q_pre, X_pre, base, torso)
            X_moves = [w.tool_pose(self.side, qi) for qi in qs]
            if why:  # the joint path stops at its first collision
                ok = np.arange(len(qs)) < len(qs) - 1
                fail = (X_moves, TrackResult(qs, ok, [None if o else why for o in ok]), base)
                continue
            moved = TrackResult(qs, np.ones(len(qs), bool), [None] * len(qs))
            n_in = max(2, int(np.ceil(APPROACH_DISTANCE / 0.005)))
            X_in = [interpolated(X_pre, X_grasp, (i + 1) / n_in) for i in range(n_in)]
            w.set_robot_positions(q_pre)
            final = self.tracker.track_with_contact_window(X_in, [base] * n_in, torso, q_pre, obj, at_end=True)
            out = (X_moves + X_in, joined(moved, final), base)
            if final.all_feasible:
                return out
            fail = out
        return fail

    def joint_path_via(self, q: np.ndarray, q_pre: np.ndarray, X_pre: RigidTransform, base: BasePose,
                        torso: float) -> tuple[np.ndarray, Failure | None]:
        """Straight in joint space to ``q_pre``, else through a configuration with the hand above the
        pre-grasp (the straight line swings the upper arm through what stands beside the object)."""
        w = self.world
        for rise in (0.0, 0.12, 0.25):
            via = [q_pre]
            if rise > 0.0:
                X_up = RigidTransform(X_pre.rotation(), X_pre.translation() + [0.0, 0.0, rise])
                up = self.kin.solve(X_up, base=base, torso=torso, q_seed=q_pre, restarts=1,
                                    rng=np.random.default_rng(0))
                if not up.success:
                    continue
                q_up = up.q.copy()
                q_up[w.base_indices] = q_pre[w.base_indices]  # the same base, its yaw unwrapped alike
                via = [q_up, q_pre]
            parts, qa, why = [], q, None
            for qb in via:
                seg, why = self.posture.joint_path(qa, qb, joint_steps(qa, qb, 0.05, at_least=5))
                parts.append(seg)
                if why:
                    break
                qa = qb
            if not why:
                return np.vstack(parts), None
        return np.vstack(parts), why

