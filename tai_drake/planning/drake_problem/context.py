"""What every part of the Drake task problem shares: the world, the kinematics, the configuration, the
learned task, the start and the counters (``ProblemContext``), and the base class of those parts."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.learning.learned import LearnedTask
from tai_drake.planning.base_path_cache import BasePathCache
from tai_drake.planning.drake_problem.config import ProblemConfig
from tai_drake.poses import to_rigid_transform
from tai_drake.state import State
from tai_drake.world.kinematics import Kinematics
from tai_drake.world.planning_world import PlanningWorld

DT = 0.05  # s between generated waypoints
DRIVE_DT = 0.1  # s between base-path waypoints
APPROACH_DISTANCE = 0.08  # m: the last part of a reach comes straight in along the tool's x axis
MAX_STRETCH = 4.0  # a generated carry longer than this x the demonstrated one has a flipped reference
PRE_GRASP_BACKOFFS = (0.3, 0.15, 0.5, 0.0)  # m behind the grasp base the drive ends


@dataclass
class ProblemCounts:
    """How often and why goals and steps were judged infeasible, and the time spent on them."""
    check_goal: int = 0
    goal_infeasible: dict[str, int] = field(default_factory=dict)
    realize: int = 0
    realize_failed: dict[str, int] = field(default_factory=dict)
    sampled_retract: dict[str, int] = field(default_factory=dict)  # RRT-Connect retracts: found / failed
    time_check_s: float = 0.0
    time_realize_s: float = 0.0

    @staticmethod
    def count(table: dict[str, int], key: str) -> None:
        """One more under ``key`` (a failure's label: no numbers, so equal causes add up)."""
        table[key] = table.get(key, 0) + 1


@dataclass
class ProblemContext:
    """The problem's shared state. ``config`` may be replaced (``DrakeTaskProblem.config = ...``): every
    part reads it from here."""

    learned: LearnedTask
    world: PlanningWorld
    kin: Kinematics
    side: str
    config: ProblemConfig
    start: State
    q_start: np.ndarray
    q_tucked: np.ndarray  # the robot tucked, the torso where it starts
    speed_limits: np.ndarray  # the URDF speed limit of every robot position
    torso: float  # the torso stays where it starts (the PR2's lifts slowly): placing checks hold it there
    paths: BasePathCache = field(default_factory=BasePathCache)  # base paths, reused across states
    counts: ProblemCounts = field(default_factory=ProblemCounts)
    status: Callable[[str], None] | None = None

    def say(self, message: str) -> None:
        if self.status is not None:
            self.status(message)

    @property
    def v_max(self) -> np.ndarray:
        """The speed limit a plan may use per robot position (the configured share of the URDF's)."""
        return self.config.speed_fraction * self.speed_limits

    @property
    def idle_side(self) -> str:
        return "l" if self.side == "r" else "r"

    def grasp_pose(self, action: str, state: State) -> RigidTransform:
        X_OG = self.learned.skills[action].grasp
        return to_rigid_transform(state.pose(action).GetAsMatrix4() @ X_OG)


class ContextPart:
    """A part of the problem: reads the world, kinematics, side and configuration from the context."""

    def __init__(self, ctx: ProblemContext):
        self.ctx = ctx

    @property
    def world(self) -> PlanningWorld:
        return self.ctx.world

    @property
    def kin(self) -> Kinematics:
        return self.ctx.kin

    @property
    def side(self) -> str:
        return self.ctx.side

    @property
    def config(self) -> ProblemConfig:
        return self.ctx.config


def position_speed_limits(world: PlanningWorld) -> np.ndarray:
    """URDF speed limit of every robot position (rad/s or m/s; the PR2's joints are all 1-DoF)."""
    plant = world.plant
    v_max = np.full(len(world.q_nominal), np.inf)
    for j in plant.GetJointIndices(world.robot):
        joint = plant.get_joint(j)
        for k in range(joint.num_positions()):
            limit = joint.velocity_upper_limits()[k] if joint.num_velocities() > k else np.inf
            i = joint.position_start() + k - world.robot_position_slice.start
            if 0 <= i < len(v_max) and np.isfinite(limit) and limit > 0:
                v_max[i] = limit
    return v_max
