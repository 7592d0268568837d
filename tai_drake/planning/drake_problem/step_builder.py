"""One step's joint path as it is assembled: each part timed within the joints' speed limits, jumps between
waypoints cut into eased pieces on the hand's path (collision checked once the path is whole), every part
recorded as a segment; at the end the times are acceleration limited and the ``StepMotion`` made."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tai_drake.planning.drake_problem.context import ContextPart, ProblemContext
from tai_drake.planning.drake_problem.paths import accel_limited_times, interpolated, joint_steps, smoothstep
from tai_drake.planning.drake_problem.step_failure import StepFailure
from tai_drake.planning.motion_plan import StepMotion
from tai_drake.planning.plan import PlanStep
from tai_drake.state import BasePose, State
from tai_drake.world.kinematics import Carried

# rad/m: a joint step between waypoints longer than this is cut into eased pieces this long; a large
# step executed as one interpolated step lags far behind in the simulator
_MAX_WAYPOINT_JUMP = 0.5
_JUMP_PIECE = 0.05
_ACCEL_PER_SPEED = 1.0  # 1/s: each joint's acceleration limit is this x its (scaled) speed limit


class StepBuilder(ContextPart):
    """The waypoints, their times, the named segments and the jump pieces still to be checked."""

    def __init__(self, ctx: ProblemContext, q0: np.ndarray):
        super().__init__(ctx)
        self.times: list[float] = [0.0]
        self.path: list[np.ndarray] = [q0.copy()]
        self.segments: dict[str, tuple[int, int]] = {}
        self.pieces: list[tuple[int, str]] = []  # waypoints added between two far-apart ones: checked at the end

    def append(self, name: str, qs: np.ndarray, dts: np.ndarray) -> None:
        """The waypoints ``qs`` as segment ``name``, each ``dts`` after the one before (or slower, where a
        joint would exceed its speed limit)."""
        times, path, segments, pieces = self.times, self.path, self.segments, self.pieces
        start = len(path)
        t = times[-1] if times else 0.0
        for qi, dti in zip(qs, dts, strict=True):
            steps = [qi]
            if path and np.max(np.abs(qi - path[-1])) > _MAX_WAYPOINT_JUMP:
                # a jump (the wrist turned over, an IK branch switch): eased pieces on the hand's
                # path, collision checked once the path is assembled (``check_pieces``)
                steps = self.jump_pieces(path[-1], qi)
                dti /= len(steps)
                pieces.extend((len(path) + k, name) for k in range(len(steps) - 1))
                jumps = sum(key.startswith(f"{name} jump") for key in segments)
                segments[f"{name} jump {jumps + 1}"] = (len(path), len(path) + len(steps) - 1)
            for qk in steps:
                dtk = dti
                if path:  # slow down where a waypoint asks more than the joints' speed limits allow
                    dtk = max(dti, float(np.max(np.abs(qk - path[-1]) / self.ctx.v_max)))
                t += dtk
                times.append(t)
                path.append(qk)
        segments[name] = (start, len(path))

    def finish(self, after: State, obj: str, X_GO: np.ndarray, strategy: str, carry: str = "") -> StepMotion:
        """The assembled path as a motion, its times acceleration limited, the robot left at its end."""
        w = self.world
        w.set_state(after, robot_base=False)
        qarr = np.array(self.path)
        times = list(accel_limited_times(qarr, np.asarray(self.times),
                                         self.ctx.v_max * _ACCEL_PER_SPEED))
        m0, m1 = self.segments["manipulate"]
        t_grasp, t_release = times[m0 - 1], times[m1 - 1]
        grip = np.array([w.tool_pose(self.side, qi).translation() for qi in qarr])
        w.set_robot_positions(qarr[-1])
        return StepMotion(obj, self.side, np.asarray(times), qarr, t_grasp, t_release, X_GO, self.segments,
                          grip, qarr[:, w.base_indices], {}, strategy, carry)

    def check_pieces(self, before: State, after: State, obj: str, carried: Carried) -> StepFailure | None:
        """Collisions of the in-between configurations of jumps (the tracked waypoints were checked as they
        were tracked): the first one, or None when every piece is free."""
        w, path = self.world, self.path
        for i, name in self.pieces:
            w.set_state(after if name in ("open", "release", "clear") else before, robot_base=False)
            if name == "manipulate":
                hit = self.kin.collision_failure(path[i], carried)
            else:
                hit = self.kin.collision_failure(path[i], ignore=(obj,) if name in ("reach", "release") else ())
            if hit is not None:
                return StepFailure(f"{name}: turning between waypoints", hit)
        return None

    def jump_pieces(self, q_from: np.ndarray, q_to: np.ndarray) -> list[np.ndarray]:
        """A jump between two waypoints (the wrist turned over, an IK branch switch) as eased pieces at most
        ``_JUMP_PIECE`` apart, each brought back onto the hand path (the pose interpolated between the two
        ends' hand poses, from the joint-space interpolation as seed): a straight joint line through a
        turn-over swings a held door's hinge off its axis. Pieces the arm cannot bring onto the path
        stay on the joint line. Ends with ``q_to``."""
        w, kin = self.world, self.kin
        n = joint_steps(q_from, q_to, _JUMP_PIECE)
        X_a, X_b = w.tool_pose(self.side, q_from), w.tool_pose(self.side, q_to)
        out = []
        for k in range(1, n):
            a = float(smoothstep(k / n))
            q_lin = q_from + a * (q_to - q_from)
            q_k, dp, da = kin.converge(q_lin, interpolated(X_a, X_b, a))
            near = np.max(np.abs(q_k - q_lin)) < 0.5 and kin.in_limits(q_k)
            out.append(q_k if near and dp < 2e-3 and da < np.deg2rad(1.0) else q_lin)
        return out + [q_to]


@dataclass
class StepInProgress:
    """What the phases of one step's realisation share: the step, the strategy, the object's frames, the
    stand (when the strategy has one) and the path being built."""

    step: PlanStep
    strategy: str
    skill: object  # the learned skill of the moved object
    torso: float
    X_OG: np.ndarray
    X_GO: np.ndarray
    O_start: np.ndarray
    O_goal: np.ndarray
    builder: StepBuilder
    stand: BasePose | None = None
    stand_place: BasePose | None = None  # the stand, when the place is reachable from it too
    carried: Carried | None = None
    carry: str = ""  # the carry that realised the manipulate phase (``carry.CARRIES``)

    @property
    def obj(self) -> str:
        return self.step.action

    @property
    def before(self) -> State:
        return self.step.state_before

    @property
    def after(self) -> State:
        return self.step.state_after
