"""The teach-and-improvise problem on a real Drake world: the ``TaskProblem`` the search solves.

The learned task model proposes actions, templates and goals and scores states (Psi); the parts of this
package answer the search's geometric questions with Drake:

- ``check_goal`` (lazy, when a leaf is selected for expansion; ``goal_check``): the moved object is
  collision free and every movable object supported in the new state; the robot can reach the object's
  grasp in the parent state and the place pose in the new state (base-free IK, collision free).
- ``realize_step`` (plan retrieval; ``strategies``): retract the arm, drive the base collision free to where
  the skill starts (A* over Drake collision checks; this is what takes the robot through a room's door),
  generate the reach / manipulate / release trajectories with the skill's motion models, and track every
  waypoint with IK on the real robot model (joint limits, collisions, the carried object attached).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.learning.learned import LearnedTask
from tai_drake.learning.templates import NOOP
from tai_drake.planning.base_path_cache import BasePathCache
from tai_drake.planning.drake_problem.arm_posture import ArmPosture
from tai_drake.planning.drake_problem.carry import Carry
from tai_drake.planning.drake_problem.carry_fallbacks import CarryFallbacks
from tai_drake.planning.drake_problem.config import ProblemConfig
from tai_drake.planning.drake_problem.context import ProblemContext, ProblemCounts, position_speed_limits
from tai_drake.planning.drake_problem.goal_check import GoalCheck
from tai_drake.planning.drake_problem.goals import Goals
from tai_drake.planning.drake_problem.reach import DirectReach
from tai_drake.planning.drake_problem.release import Release
from tai_drake.planning.drake_problem.stands import Stands
from tai_drake.planning.drake_problem.strategies import StepRealiser
from tai_drake.planning.drake_problem.tracking import Tracker
from tai_drake.planning.motion_plan import RobotContext
from tai_drake.planning.plan import PlanStep
from tai_drake.planning.problem import FeasibilityVerdict, GoalOption, StepRealization
from tai_drake.planning.time_cap import TimeCap
from tai_drake.state import State
from tai_drake.world import pr2
from tai_drake.world.kinematics import Interrupted, Kinematics
from tai_drake.world.planning_world import PlanningWorld


class DrakeTaskProblem:
    """A learned task + a Drake planning world + a start state: what ``planning.search.solve`` needs."""

    def __init__(self, learned: LearnedTask, world: PlanningWorld, start: State, *,
                 config: ProblemConfig | None = None, side: str | None = None,
                 q_start: np.ndarray | None = None):
        config = config or ProblemConfig()
        side = side or world.arm
        kin = Kinematics(world, side, solver=config.ik,
                         tracking=config.tracking if config.ik == "closed_form" else "newton")
        q_start = world.robot_q(start.base, start.torso) if q_start is None else np.asarray(q_start, float)
        q_tucked = pr2.named_positions(world.plant, "tucked", side_active=side)
        q_tucked = q_tucked[world.robot_position_slice].copy()
        q_tucked[world.torso_index] = q_start[world.torso_index]
        self.ctx = ProblemContext(learned, world, kin, side, config, start, q_start, q_tucked,
                                  position_speed_limits(world), float(q_start[world.torso_index]), BasePathCache(),
                                  ProblemCounts())
        self.learned, self.world, self.side, self.kin, self.q_start = learned, world, side, kin, q_start
        self.counts, self.paths = self.ctx.counts, self.ctx.paths
        self._excluded: set[str] = set()
        self._time_cap: TimeCap | None = None
        self.posture = ArmPosture(self.ctx)
        self.stands = Stands(self.ctx)
        self.tracker = Tracker(self.ctx)
        self.goals = Goals(self.ctx)
        self.goal_check = GoalCheck(self.ctx, self.stands)
        fallbacks = CarryFallbacks(self.ctx, self.tracker, self.stands, self.posture)
        self.realiser = StepRealiser(self.ctx, self.posture, self.stands, self.tracker,
                                     DirectReach(self.ctx, self.tracker, self.posture),
                                     Carry(self.ctx, self.tracker, self.stands, fallbacks),
                                     Release(self.ctx, self.tracker))

    @property
    def config(self) -> ProblemConfig:
        return self.ctx.config

    @config.setter
    def config(self, config: ProblemConfig) -> None:
        self.ctx.config = config

    def report_to(self, status: Callable[[str], None] | None) -> None:
        """Say which step, strategy and phase is being realised (a few seconds each; None: silent)."""
        self.ctx.status = status

    def limit_time(self, cap: TimeCap | None) -> None:
        """Stop realising once ``cap`` runs out (None: no cap), at the next query to the world; the search
        gives the same cap to its own loops."""
        self._time_cap = cap

    # ----------------------------------------------------------------------------- description

    @property
    def initial_state(self) -> State:
        return self.ctx.start

    @property
    def action_cost(self) -> float:
        return self.config.action_cost

    @property
    def noop(self) -> str:
        return NOOP

    def is_complete(self, state: State) -> bool:
        """Psi at least ``complete_fraction`` of the demonstrations' median, and so is every moved object's
        own share of it (``TaskModel.object_scores``): a door opened and the cereal still on its shelf is
        the partial solution "open the cabinet", however much the door relations weigh."""
        task = self.learned.task
        if task.score(state) < self.config.complete_fraction * task.reference_score():
            return False
        return all(v >= self.config.complete_fraction for v in task.object_scores(state).values())

    def intention_match(self, psi: float) -> float:
        """Psi as a share of the demonstrations' own (their leave-one-out median, the completeness
        reference): about 1 is as typical of the teacher's intention as a demonstration; a plan is complete
        from ``config.complete_fraction``. Psi alone has no scale a reader knows."""
        return float(psi / self.learned.task.reference_score())

    def exclude_action(self, name: str) -> None:
        """Make an action unavailable (e.g. an object the robot cannot grasp), for what-if studies."""
        self._excluded.add(name)

    def actions(self, state: State) -> Sequence[str]:
        return [a for a in self.learned.task.actions if a != NOOP and a in self.learned.skills
                and a not in self._excluded]

    def templates(self, action: str) -> Sequence[str]:
        return [t.reference for t in self.learned.task.templates(action)]

    def sample_goals(self, state: State, action: str, template: str, rng: np.random.Generator
                     ) -> Sequence[GoalOption]:
        return self.goals.sample_goals(state, action, template, rng)

    def refine_goal(self, parent_state: State, action: str, template: str, option: GoalOption) -> GoalOption:
        return self.goals.refine_goal(parent_state, action, template, option)

    def settle(self, state: State, action: str, X_goal: RigidTransform) -> RigidTransform:
        return self.goals.settle(state, action, X_goal)

    def score(self, state: State) -> float:
        return float(self.learned.task.score(state))

    def score_many(self, states: Sequence[State]) -> np.ndarray:
        """Psi of several states in one vectorised call."""
        return self.learned.task.score_many(states)

    # ----------------------------------------------------------------------------- lazy check

    def grasp_pose(self, action: str, state: State) -> RigidTransform:
        return self.ctx.grasp_pose(action, state)

    def check_goal(self, parent_state: State, action: str, template: str, child_state: State
                   ) -> FeasibilityVerdict:
        return self.goal_check.check_goal(parent_state, action, template, child_state)

    # ----------------------------------------------------------------------------- realisation

    def realize_step(self, context: RobotContext | None, step: PlanStep) -> StepRealization:
        t0 = time.perf_counter()
        self.counts.realize += 1
        cap = self._time_cap
        self.kin.set_interrupt(None if cap is None else cap.expired)
        try:
            motion, failure = self.realiser.realize(context, step)
        except Interrupted:
            cap.stops("realisation")
            return StepRealization(False, "the time cap ran out while realising")
        finally:
            self.kin.set_interrupt(None)
            self.counts.time_realize_s += time.perf_counter() - t0
        if failure is not None:
            self.counts.count(self.counts.realize_failed, failure.label)
            return StepRealization(False, str(failure), label=failure.label)
        return StepRealization(True, "", motion, RobotContext(motion.q[-1].copy()))
