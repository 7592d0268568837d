"""The lazy goal check: the moved object free and everything supported, the grasp reachable (and drivable
to) in the parent state, the place reachable in the new one; failed places remembered."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.planning.drake_problem.context import ContextPart, ProblemContext
from tai_drake.planning.problem import FeasibilityVerdict
from tai_drake.poses import invert, rotation_distance
from tai_drake.state import State
from tai_drake.world.failures import Failure
from tai_drake.world.kinematics import Carried

_OBJECT_TOLERANCE = 3e-3  # m: object-object penetration still counted as resting contact
_CHECK_DRIVE = True  # the grasp base can be driven to from the start (2-D A*)
# a place within ``ProblemConfig.place_failure_radius`` and this angle (rad) of one found unreachable is
# unreachable too
_PLACE_FAILURE_ANGLE = float(np.deg2rad(10.0))


@dataclass(frozen=True)
class CheckFailure:
    """Why a goal failed the lazy check: which check (``goal in collision``, ``unsupported``, ``grasp
    unreachable``, ``grasp base not drivable``, ``place unreachable``), the IK failure behind it when there is
    one, else a detail. ``str()`` is the full reason kept on the pruned node; ``label`` drops the numbers so the
    search's prune counts add up equal causes; ``check`` alone is what the problem's own counts group by."""

    check: str
    cause: Failure | None = None
    detail: str = ""
    label_detail: str | None = None  # the detail without numbers, when it has some

    def __str__(self) -> str:
        inner = str(self.cause) if self.cause is not None else self.detail
        return f"{self.check} ({inner})" if inner else self.check

    @property
    def label(self) -> str:
        inner = self.cause.label if self.cause is not None else (
            self.detail if self.label_detail is None else self.label_detail)
        return f"{self.check} ({inner})" if inner else self.check


class GoalCheck(ContextPart):
    """``check_goal`` and what it remembers between calls."""

    def __init__(self, ctx: ProblemContext, stands):
        super().__init__(ctx)
        self.stands = stands
        self.grasp_checks: dict[tuple[str, bytes], tuple[np.ndarray | None, CheckFailure | None]] = {}
        # unreachable places by (action, the other objects' poses): the object's pose matrices (n, 4, 4)
        self.place_failures: dict[tuple[str, bytes], list[np.ndarray]] = {}

    def check_goal(self, parent_state: State, action: str, template: str, child_state: State
                   ) -> FeasibilityVerdict:
        t0 = time.perf_counter()
        self.ctx.counts.check_goal += 1
        before = self.world.counts.as_dict()
        failure = self.check(parent_state, action, child_state)
        after = self.world.counts.as_dict()
        counts = {k: after[k] - before[k] for k in after if not k.endswith("_s")}  # counts, not seconds
        self.ctx.counts.time_check_s += time.perf_counter() - t0
        if failure is None:
            return FeasibilityVerdict(True, "", counts)
        self.ctx.counts.count(self.ctx.counts.goal_infeasible, failure.check)
        return FeasibilityVerdict(False, str(failure), counts, failure.label)

    def check(self, parent: State, action: str, child: State) -> CheckFailure | None:
        """None when the goal passes every check, else the first check it fails."""
        w = self.world
        w.set_robot_positions(self.ctx.q_start)
        w.set_state(child, robot_base=False)
        hits = w.object_contacts([action], tolerance=_OBJECT_TOLERANCE)
        if hits:
            c = hits[0]
            return CheckFailure("goal in collision", detail=f"{c.a} - {c.b}")
        for name in w.movable:
            if not w.is_supported(name):
                return CheckFailure("unsupported", detail=name)
        X_GO = RigidTransform(invert(self.ctx.learned.skills[action].grasp))
        key = (action, np.round(parent.matrices(), 5).tobytes())
        if key not in self.grasp_checks:  # every goal child of an action node shares its parent's grasp
            self.grasp_checks[key] = self.check_grasp(parent, action)
        grasp_xy, why = self.grasp_checks[key]
        if grasp_xy is None:
            return why
        others = (action, np.round(child.matrices([n for n in child.names if n != action]), 5).tobytes())
        X_place = child.pose(action).GetAsMatrix4()
        if self.near_place_failure(others, X_place):
            return CheckFailure("place unreachable", detail="near an unreachable place")
        w.set_state(child, robot_base=False)
        res = self.kin.reachable(self.ctx.grasp_pose(action, child), carried=Carried(action, X_GO),
                                 rng=np.random.default_rng(0), torso=self.ctx.torso, facing_from=grasp_xy)
        if not res.success:
            self.place_failures.setdefault(others, []).append(X_place)
            return CheckFailure("place unreachable", res.failure, res.reason)
        return None

    def near_place_failure(self, others: tuple[str, bytes], X_place: np.ndarray) -> bool:
        failed = self.place_failures.get(others)
        if not failed or self.config.place_failure_radius <= 0:
            return False
        F = np.asarray(failed)
        near = np.linalg.norm(F[:, :3, 3] - X_place[:3, 3], axis=1) <= self.config.place_failure_radius
        turned = rotation_distance(F[:, :3, :3], X_place[:3, :3]) <= _PLACE_FAILURE_ANGLE
        return bool(np.any(near & turned))

    def check_grasp(self, parent: State, action: str) -> tuple[np.ndarray | None, CheckFailure | None]:
        """The grasp base (x, y, yaw) in ``parent``, or None and why there is none."""
        w = self.world
        w.set_robot_positions(self.ctx.q_start)
        w.set_state(parent, robot_base=False)
        with w.carrying(action, self.side):
            res = self.kin.reachable(self.ctx.grasp_pose(action, parent), rng=np.random.default_rng(0),
                                     facing_from=self.ctx.start.base.as_array())
        if not res.success:
            return None, CheckFailure("grasp unreachable", res.failure, res.reason)
        if _CHECK_DRIVE:
            # the grasp base must be reachable by driving from where the robot started, in this state
            # (free space is what a closed room door takes away; IK alone would put the base behind it).
            # The drive ends behind it, as in the realisation: the arm held in front would be in the table.
            pre = self.stands.pre_pose(parent, res.base(w), self.ctx.q_tucked)
            if pre is None:
                return None, CheckFailure("grasp base not drivable", detail="no free base before the grasp")
            start_base = self.stands.drive_origin(parent, self.ctx.start.base, self.ctx.q_tucked)
            if np.hypot(pre.x - start_base.x, pre.y - start_base.y) > 0.05:
                path = self.ctx.paths.plan(w, parent, start_base, pre, self.ctx.q_tucked)
                if not path.feasible:
                    return None, CheckFailure("grasp base not drivable", detail=path.reason, label_detail="")
        return res.q[w.base_indices].copy(), None

