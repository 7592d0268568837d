"""What the planner hands to execution: a robot joint trajectory, the grasps along it and the start state.

Positions are the PR2 model instance's position vector in ``PlanningWorld`` layout (base x, y, theta, torso,
head, right arm, right fingers, left arm, left fingers; see ``PlanningWorld.base_indices`` etc.). Continuous
joints (theta, forearm and wrist roll) must be *unwrapped* along the trajectory: interpolation is in plain joint
space, so a jump of 2 pi between knots is a full turn of the joint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from pydrake.math import RigidTransform
from pydrake.trajectories import PiecewisePolynomial

from tai_drake.planning.plan import pose_from_json, pose_to_json, state_from_json, state_to_json
from tai_drake.state import State

INTERPOLATIONS = ("cubic", "linear")
TRAJECTORY_FORMAT = "tai_drake.joint_trajectory"
EXECUTION_PLAN_FORMAT = "tai_drake.execution_plan"


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """Knots ``q[i]`` at ``times[i]`` (strictly increasing), interpolated in joint space.

    ``cubic`` is Drake's shape-preserving cubic (C1, no overshoot between knots, zero velocity at both ends):
    the arm never swings past a knot, so a collision-checked dense path stays collision free. ``linear`` is a
    first-order hold (velocity jumps at knots). Outside ``[start_time, end_time]`` the trajectory holds its end
    positions with zero velocity.
    """

    times: np.ndarray  # (N,)
    q: np.ndarray  # (N, n_robot)
    interpolation: str = "cubic"

    def __post_init__(self):
        times = np.array(self.times, dtype=float).reshape(-1)
        q = np.array(self.q, dtype=float)
        if q.ndim == 1:
            q = q.reshape(len(times), -1) if len(times) == 1 else q.reshape(-1, 1)
        if q.ndim != 2 or q.shape[0] != len(times):
            raise ValueError(f"q must be (N, n) with N = len(times) = {len(times)}, got {q.shape}")
        if len(times) == 0:
            raise ValueError("a trajectory needs at least one knot")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(q))):
            raise ValueError("trajectory times and positions must be finite")
        if np.any(np.diff(times) <= 0):
            raise ValueError("trajectory times must be strictly increasing")
        if self.interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got {self.interpolation!r}")
        times.setflags(write=False)
        q.setflags(write=False)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "q", q)

    # ------------------------------------------------------------------ shape

    @property
    def start_time(self) -> float:
        return float(self.times[0])

    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    @property
    def duration(self) -> float:
        return self.end_time - self.start_time

    @property
    def num_positions(self) -> int:
        return int(self.q.shape[1])

    def __len__(self) -> int:
        return len(self.times)

    # ------------------------------------------------------------------ interpolation

    @cached_property
    def polynomial(self) -> PiecewisePolynomial:
        """The Drake trajectory of q over [start_time, end_time] (a single knot becomes a 1 s hold)."""
        times, q = self.times, self.q
        if len(times) == 1:
            times, q = np.array([times[0], times[0] + 1.0]), np.vstack([q, q])
        if self.interpolation == "linear" or len(times) < 3:
            return PiecewisePolynomial.FirstOrderHold(times, q.T)
        return PiecewisePolynomial.CubicShapePreserving(times, q.T, zero_end_point_derivatives=True)

    @cached_property
    def _velocity(self) -> PiecewisePolynomial:
        return self.polynomial.derivative(1)

    def value(self, t: float) -> np.ndarray:
        """Positions at ``t``, held at the end values outside the knot interval."""
        t = min(max(float(t), self.start_time), self.end_time)
        return self.polynomial.value(t).reshape(-1)

    def derivative(self, t: float) -> np.ndarray:
        """Velocities at ``t``; zero outside the knot interval."""
        t = float(t)
        if t < self.start_time or t > self.end_time or len(self.times) == 1:
            return np.zeros(self.num_positions)
        return self._velocity.value(t).reshape(-1)

    def sample(self, times: Sequence[float]) -> np.ndarray:
        """``(M, n)`` positions at the given times."""
        return np.array([self.value(t) for t in times]).reshape(len(times), self.num_positions)

    def max_speed(self) -> np.ndarray:
        """Per-joint largest knot-to-knot speed (a cheap check against the URDF velocity limits)."""
        if len(self.times) < 2:
            return np.zeros(self.num_positions)
        return np.max(np.abs(np.diff(self.q, axis=0)) / np.diff(self.times)[:, None], axis=0)

    # ------------------------------------------------------------------ building

    def shifted(self, dt: float) -> JointTrajectory:
        return JointTrajectory(self.times + dt, self.q, self.interpolation)

    @staticmethod
    def concatenate(parts: Sequence[JointTrajectory], *, gap: float = 0.0) -> JointTrajectory:
        """Parts one after another, each shifted to start where the previous ended (plus ``gap``); a knot that
        repeats the previous part's last knot at the same time is dropped."""
        if not parts:
            raise ValueError("nothing to concatenate")
        times = [parts[0].times]
        q = [parts[0].q]
        t_end = parts[0].end_time
        for p in parts[1:]:
            shift = t_end + gap - p.start_time
            t = p.times + shift
            qq = p.q
            if gap == 0.0:
                t, qq = t[1:], qq[1:]
            times.append(t)
            q.append(qq)
            t_end = t[-1] if len(t) else t_end
        return JointTrajectory(np.concatenate(times), np.vstack(q), parts[0].interpolation)

    # ------------------------------------------------------------------ JSON

    def to_dict(self) -> dict:
        return {
            "format": TRAJECTORY_FORMAT,
            "interpolation": self.interpolation,
            "times": [float(t) for t in self.times],
            "q": [[float(v) for v in row] for row in self.q],
        }

    @staticmethod
    def from_dict(d: dict) -> JointTrajectory:
        if d.get("format", TRAJECTORY_FORMAT) != TRAJECTORY_FORMAT:
            raise ValueError(f"not a joint trajectory (format={d.get('format')!r})")
        return JointTrajectory(np.array(d["times"], float), np.array(d["q"], float),
                               d.get("interpolation", "cubic"))


@dataclass(frozen=True)
class GraspEvent:
    """``object`` is held by the ``side`` gripper from ``t_grasp`` to ``t_release`` (``inf``: never released).

    ``X_GO`` is the object's pose in the tool frame (``<side>_gripper_tool_frame``) while held; the simulation
    welds it there, so it must be the pose the planner had at ``t_grasp`` (the object is snapped to it).
    """

    object: str
    side: str
    t_grasp: float
    t_release: float
    X_GO: RigidTransform

    def __post_init__(self):
        if self.side not in ("r", "l"):
            raise ValueError(f"side must be 'r' or 'l', got {self.side!r}")
        if not self.t_release > self.t_grasp:
            raise ValueError(f"t_release ({self.t_release}) must come after t_grasp ({self.t_grasp})")

    def holds(self, t: float) -> bool:
        return self.t_grasp <= t < self.t_release

    def to_dict(self) -> dict:
        return {"object": self.object, "side": self.side, "t_grasp": float(self.t_grasp),
                "t_release": None if math.isinf(self.t_release) else float(self.t_release),
                "X_GO": pose_to_json(self.X_GO)}

    @staticmethod
    def from_dict(d: dict) -> GraspEvent:
        t_release = math.inf if d.get("t_release") is None else float(d["t_release"])
        return GraspEvent(str(d["object"]), str(d["side"]), float(d["t_grasp"]), t_release,
                          pose_from_json(d["X_GO"]))


@dataclass(frozen=True, eq=False)
class ExecutionPlan:
    """Everything the simulation needs: the joint trajectory, the grasps along it and the start state.

    ``start_state`` gives the object poses (doors too: their hinge angle is read from the pose); the robot
    starts at ``trajectory.value(start_time)``, whose base and torso should agree with ``start_state``.
    ``expected_final`` (optional) is the planned outcome the simulated one is compared with.
    """

    trajectory: JointTrajectory
    grasps: tuple[GraspEvent, ...]
    start_state: State
    expected_final: State | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "grasps", tuple(sorted(self.grasps, key=lambda g: g.t_grasp)))
        for side in ("r", "l"):
            mine = [g for g in self.grasps if g.side == side]
            for a, b in zip(mine, mine[1:], strict=False):
                if b.t_grasp < a.t_release:
                    raise ValueError(f"gripper {side!r} grasps {b.object!r} before releasing {a.object!r}")

    @property
    def end_time(self) -> float:
        return self.trajectory.end_time

    def to_dict(self) -> dict:
        return {
            "format": EXECUTION_PLAN_FORMAT,
            "trajectory": self.trajectory.to_dict(),
            "grasps": [g.to_dict() for g in self.grasps],
            "start_state": state_to_json(self.start_state),
            "expected_final": None if self.expected_final is None else state_to_json(self.expected_final),
            "metadata": self.metadata,
        }

    @staticmethod
    def from_dict(d: dict) -> ExecutionPlan:
        if d.get("format") != EXECUTION_PLAN_FORMAT:
            raise ValueError(f"not an execution plan (format={d.get('format')!r})")
        expected = d.get("expected_final")
        return ExecutionPlan(
            JointTrajectory.from_dict(d["trajectory"]),
            tuple(GraspEvent.from_dict(g) for g in d["grasps"]),
            state_from_json(d["start_state"]),
            None if expected is None else state_from_json(expected),
            dict(d.get("metadata", {})),
        )
