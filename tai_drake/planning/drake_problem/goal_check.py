"""The lazy goal check: the moved object free and everything supported, the grasp reachable (and drivable
to) in the parent state, the place reachable in the new one; failed places remembered."""

from __future__ import annotations

import time

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.planning.drake_problem.context import ContextPart, ProblemContext
from tai_drake.planning.problem import FeasibilityVerdict
from tai_drake.poses import invert, rotation_distance
from tai_drake.state import State
from tai_drake.world.kinematics import Carried


class GoalCheck(ContextPart):
    """``check_goal`` and what it remembers between calls."""

    def __init__(self, ctx: ProblemContext, stands):
        super().__init__(ctx)
        self.stands = stands
        self.grasp_checks: dict[tuple[str, bytes], tuple[np.ndarray | None, str]] = {}
        # unreachable places by (action, the other objects' poses): the object's pose matrices (n, 4, 4)
        self.place_failures: dict[tuple[str, bytes], list[np.ndarray]] = {}

    def check_goal(self, parent_state: State, action: str, template: str, child_state: State
                   ) -> FeasibilityVerdict:
        t0 = time.perf_counter()
        self.ctx.counts.check_goal += 1
        before = self.world.counts.as_dict()
        verdict = self.check(parent_state, action, child_state)
        after = self.world.counts.as_dict()
        counts = {k: after[k] - before[k] for k in after}
        if not verdict[0]:
            self.ctx.counts.note(self.ctx.counts.goal_infeasible, verdict[1])
        self.ctx.counts.time_check_s += time.perf_counter() - t0
        return FeasibilityVerdict(verdict[0], verdict[1], counts)

    def check(self, parent: State, action: str, child: State) -> tuple[bool, str]:
        w = self.world
        w.set_robot_positions(self.ctx.q_start)
        w.set_state(child, robot_base=False)
        hits = w.object_contacts([action], tolerance=self.config.checks.object_tolerance)
        if hits:
            c = hits[0]
            return False, f"goal in collision ({c.a} - {c.b})"
        for name in w.movable:
            if not w.is_supported(name):
                return False, f"unsupported ({name})"
        X_GO = RigidTransform(invert(self.ctx.learned.skills[action].grasp))
        key = (action, np.round(parent.matrices(), 5).tobytes())
        if key not in self.grasp_checks:  # every goal child of an action node shares its parent's grasp
            self.grasp_checks[key] = self.check_grasp(parent, action)
        grasp_xy, why = self.grasp_checks[key]
        if grasp_xy is None:
            return False, why
        others = (action, np.round(child.matrices([n for n in child.names if n != action]), 5).tobytes())
        X_place = child.pose(action).GetAsMatrix4()
        if self.near_place_failure(others, X_place):
            return False, "place unreachable (near an unreachable place)"
        w.set_state(child, robot_base=False)
        res = self.kin.reachable(self.ctx.grasp_pose(action, child), carried=Carried(action, X_GO),
                                 rng=np.random.default_rng(0), torso=self.ctx.torso, facing_from=grasp_xy)
        if not res.success:
            self.place_failures.setdefault(others, []).append(X_place)
            return False, f"place unreachable ({res.reason})"
        return True, ""

    def near_place_failure(self, others: tuple[str, bytes], X_place: np.ndarray) -> bool:
        failed = self.place_failures.get(others)
        if not failed or self.config.checks.place_failure_radius <= 0:
            return False
        F = np.asarray(failed)
        near = np.linalg.norm(F[:, :3, 3] - X_place[:3, 3], axis=1) <= self.config.checks.place_failure_radius
        turned = rotation_distance(F[:, :3, :3], X_place[:3, :3]) <= self.config.checks.place_failure_angle
        return bool(np.any(near & turned))

    def check_grasp(self, parent: State, action: str) -> tuple[np.ndarray | None, str]:
        """The grasp base (x, y, yaw) in ``parent``, or None and why there is none."""
        w = self.world
        w.set_robot_positions(self.ctx.q_start)
        w.set_state(parent, robot_base=False)
        with w.carrying(action, self.side):
            res = self.kin.reachable(self.ctx.grasp_pose(action, parent), rng=np.random.default_rng(0),
                                     facing_from=self.ctx.start.base.as_array())
        if not res.success:
            return None, f"grasp unreachable ({res.reason})"
        if self.config.checks.check_drive:
            # the grasp base must be reachable by driving from where the robot started, in this state
            # (free space is what a closed room door takes away; IK alone would put the base behind it).
            # The drive ends behind it, as in the realisation: the arm held in front would be in the table.
            pre = self.stands.pre_pose(parent, res.base(w), self.ctx.q_tucked)
            if pre is None:
                return None, "grasp base not drivable (no free base before the grasp)"
            start_base = self.ctx.start.base
            if np.hypot(pre.x - start_base.x, pre.y - start_base.y) > 0.05:
                path = self.ctx.paths.plan(w, parent, start_base, pre, self.ctx.q_tucked)
                if not path.feasible:
                    return None, f"grasp base not drivable ({path.reason})"
        return res.q[w.base_indices].copy(), ""

