"""The teach-and-improvise problem on a real Drake world: the ``TaskProblem`` the search solves.

The learned task model proposes actions, templates and goals and scores states (Psi); this module answers
the search's geometric questions with Drake:

- ``check_goal`` (lazy, when a leaf is selected for expansion): the moved object is collision free and every
  movable object supported in the new state; the robot can reach the object's grasp in the parent state and
  the place pose in the new state (base-free IK, collision free).
- ``realize_step`` (plan retrieval): retract the arm, drive the base collision free to where the skill starts
  (A* over Drake collision checks; this is what takes the robot through the room door in Task 3), generate the
  reach / manipulate / release trajectories with the skill's motion models, and track every waypoint with IK
  on the real robot model (joint limits, collisions, the carried object attached).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation, Slerp

from tai_drake.learning.learned import LearnedTask
from tai_drake.learning.motion import phase_frames
from tai_drake.learning.templates import NOOP
from tai_drake.planning.base_motion import BASE_LINK, BaseMotionConfig
from tai_drake.planning.base_path_cache import BasePathCache
from tai_drake.planning.goal_refinement import GoalRefinement, refine_goals, refine_on_arcs
from tai_drake.planning.joint_rrt import RrtConfig, densify, rrt_connect
from tai_drake.planning.motion_plan import RobotContext, StepMotion
from tai_drake.planning.plan import PlanStep
from tai_drake.planning.problem import FeasibilityVerdict, GoalOption, StepRealization
from tai_drake.planning.time_cap import TimeCap
from tai_drake.poses import (
    invert,
    rotation_angle,
    rotation_distance,
    to_rigid_transform,
    to_rigid_transforms,
    wrap_angle,
)
from tai_drake.state import BasePose, State
from tai_drake.world import pr2
from tai_drake.world.kinematics import Carried, Interrupted, Kinematics, TrackResult
from tai_drake.world.planning_world import PlanningWorld


@dataclass(frozen=True)
class ProblemConfig:
    """Knobs of the geometric checks (documented defaults)."""

    goal_samples: int = 30  # S: relative poses drawn per goal expansion
    action_cost: float = 0.02  # constant cost per action (Psi is in [0, 1])
    # complete plan: Psi(s_T) >= this x the demonstrations' own median Psi, and each moved object's part too
    complete_fraction: float = 0.5
    object_tolerance: float = 3e-3  # m: object-object penetration still counted as resting contact
    # m: carried object vs scenery forgiven while carrying. Doors no longer touch their frames (that pair is
    # filtered, as in the simulator); 8 mm here let a lid be set down pressed into the box rim in planning,
    # which the simulator then refused (the arm pushed off its path by 0.1 rad).
    carried_tolerance: float = 2e-3
    contact_fraction: float = 0.5  # share of reach end / release start where touching the object is the grasp
    dt: float = 0.05  # s between generated waypoints
    drive_dt: float = 0.1  # s between base-path waypoints
    retract_steps: int = 10
    check_drive: bool = True  # lazy check: the grasp base can be driven to from the start (2-D A*)
    # lazy check: a place within this distance (m) and angle (rad) of one found unreachable, with every
    # other object where it was, is unreachable too without asking IK again. A failing place check tries
    # every base seed (~1.3 s); in Task 1 a third of them repeat an earlier failure this closely (a lid set
    # flat on the table with its rim grasp puts the forearm in the table) and none of the feasible goals
    # checked lay this near a failure (4 did at 10 cm / 30 deg). 0 turns it off.
    place_failure_radius: float = 0.02
    place_failure_angle: float = float(np.deg2rad(10.0))
    # learned: the skill's base and hand motion; stand: the base where IK reaches the grasp, the learned hand
    # motion; direct: that base, a joint-space move to a pre-grasp and a straight approach (reach only)
    strategies: tuple[str, ...] = ("learned", "stand", "direct")
    carry_lifts: tuple[float, ...] = (0.0, 0.05, 0.10)  # m: extra height mid-carry tried when the path collides
    # m the carried object keeps from everything in transit (the middle 80 % of a carry): a lid planned to
    # pass the box's rim at 0.04 mm was dragged across it in the simulator (the box pushed 7 mm, 3 deg)
    transit_clearance: float = 0.008
    vertical_tol: float = 0.015  # m: a carried object this near (horizontally) its start or goal is lifted or lowered
    # Away from the object (first part of a reach, end of a retreat) the gripper only has to stay near the
    # learned path; near the grasp it must be on it. Collisions are always checked on the actual joints.
    free_position_tol: float = 0.02
    approach_distance: float = 0.08  # m: the last part of a reach comes straight in along the tool's x axis
    free_angle_tol: float = float(np.deg2rad(6.0))
    withdraw_distances: tuple[float, ...] = (0.15, 0.25, 0.35)  # m the hand backs out with the object first
    withdraw_rise: float = 0.012  # m lifted off the support before sliding out
    # before driving with a withdrawn object: hand raised by one of these (m) and drawn in to this far ahead
    stow_rises: tuple[float, ...] = (0.15, 0.08, 0.25)
    stow_reach: float = 0.45  # m ahead of the base centre
    # driving with a held object: half the free drive's turn rate and accelerations; an arm holding a box
    # out front while the base spun at 1 rad/s was thrown 0.1 rad off its path in the simulator
    # and 2 cm between the box and the furniture; each check then costs a distance query (~5x a collision
    # query), so the search gives up sooner (a carry that needs a long search seldom succeeds anyway); the
    # base keeps 2 cm from the furniture (4 cm when driving free: it turns twice as fast)
    carry_drive: BaseMotionConfig = BaseMotionConfig(max_speed=0.3, max_yaw_rate=0.5, max_accel=0.25,
                                                     max_yaw_accel=0.5, carried_clearance=0.02,
                                                     base_clearance=0.02, max_expansions=5000)
    pre_grasp_backoffs: tuple[float, ...] = (0.3, 0.15, 0.5, 0.0)  # m behind the grasp base the drive ends
    # driving with the object to a base that reaches the place: besides the one IK finds first, bases that
    # face the place from this many headings around it, this far off (m), the nearest few (this many) tried
    place_ring_headings: int = 8
    place_ring_distance: float = 0.7
    place_ring_tries: int = 2
    place_above: float = 0.1  # m: a direct place comes straight down from this high over the place
    idle_arm_step: float = 0.05  # rad per 0.15 s waypoint when the idle arm tucks to pass a doorway, or parks
    # m: a base the swinging door would hit backs off its hinge by one of these while the hand pulls
    door_step_backs: tuple[float, ...] = (0.04, 0.08, 0.12)
    release_dwell: float = 0.5  # s the hand holds still after letting go, before the retreat
    settle_range: float = 0.08  # m: a sampled goal is settled onto a support within this height of it
    speed_fraction: float = 0.5  # waypoints are timed so no joint exceeds this share of its URDF speed limit
    # rad/m: a joint step between waypoints longer than this is cut into eased pieces this long; the turn
    # of the wrist over its stop, executed as one interpolated step, lagged 1.6 rad in the simulator
    max_waypoint_jump: float = 0.5
    jump_piece: float = 0.05
    accel_per_speed: float = 1.0  # 1/s: each joint's acceleration limit is this x its (scaled) speed limit
    max_stretch: float = 4.0  # a generated carry longer than this x the demonstrated one has a flipped reference
    refinement: GoalRefinement = GoalRefinement()  # sampled goals climb Psi (``goal_refinement``)
    arc_turn: float = 0.2  # rad: a door's goal climbs Psi along its arc within ~11 deg of the sampled angle
    # when no guided retract is free: RRT-Connect (``joint_rrt``) for the arm alone (this many tree steps),
    # then for arm and base within these ranges (m, rad) to the carry configuration this far behind (m)
    # a door let go of: the hand slides past its edge (m), round toward the base (m), the base backs off (m)
    clear_out: float = 0.2
    clear_round: tuple[float, ...] = (0.15, 0.0, 0.3)
    clear_back_offs: tuple[float, ...] = (0.0, 0.2, 0.3, 0.4)
    rrt: RrtConfig = RrtConfig(max_iterations=2000)
    rrt_arm_iterations: int = 500
    rrt_base_range: float = 0.4
    rrt_yaw_range: float = 0.6
    rrt_back_off: float = 0.25
    ik: str = "closed_form"  # the IK solver behind every query (``Kinematics``: "closed_form" or "drake")
    # tool paths tracked waypoint by waypoint ("newton") or solved whole in closed form ("closed_form")
    tracking: str = "newton"
    parked_drive_expansions: int = 3000  # A* budget of a drive with the idle arm parked (then tucked: 20000)
    # m the body and upper arm of a stand keep from everything, where one of the first so many collision-free
    # candidates does: the learned hand motion from a stand must not sweep the upper arm into an open door
    stand_clearance: float = 0.03
    stand_clearance_checks: int = 24
    # sampled goals are sharpened (Psi climbed, settled) when the search first selects one, not all at once
    lazy_goals: bool = True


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

    def note(self, table: dict[str, int], reason: str) -> None:
        """Count ``reason`` by kind: each strategy's part ("learned: ...; stand: ...") without its numbers
        in parentheses (depths, the pair's other details)."""
        key = "; ".join(part.split(" (")[0] for part in reason.split("; "))
        table[key] = table.get(key, 0) + 1


class DrakeTaskProblem:
    """A learned task + a Drake planning world + a start state: what ``planning.search.solve`` needs."""

    def __init__(self, learned: LearnedTask, world: PlanningWorld, start: State, *,
                 config: ProblemConfig | None = None, side: str | None = None,
                 q_start: np.ndarray | None = None):
        self.learned = learned
        self.world = world
        self.config = config or ProblemConfig()
        self.side = side or world.arm
        self.kin = Kinematics(world, self.side, solver=self.config.ik,
                              tracking=self.config.tracking if self.config.ik == "closed_form" else "newton")
        self._start = start
        self.q_start = world.robot_q(start.base, start.torso) if q_start is None else np.asarray(q_start, float)
        self.counts = ProblemCounts()
        self._threshold = self.config.complete_fraction * learned.task.reference_score()
        self._excluded: set[str] = set()
        self._retracts: dict[bytes, tuple[np.ndarray, str]] = {}
        self.paths = BasePathCache()  # base paths of the lazy checks and realisations, reused across states
        self._grasp_checks: dict[tuple[str, bytes], tuple[np.ndarray | None, str]] = {}
        # unreachable places by (action, the other objects' poses): the object's pose matrices (n, 4, 4)
        self._place_failures: dict[tuple[str, bytes], list[np.ndarray]] = {}
        q_tucked = pr2.named_positions(world.plant, "tucked", side_active=self.side)
        self._q_tucked = q_tucked[world.robot_position_slice].copy()
        self._q_tucked[world.torso_index] = self.q_start[world.torso_index]
        self._v_max = self.config.speed_fraction * _position_speed_limits(world)
        # the torso stays where it starts (the PR2's lifts at 1.3 cm/s): placing checks hold it there
        self._torso = float(self.q_start[world.torso_index])
        self._time_cap: TimeCap | None = None
        self._status: Callable[[str], None] | None = None

    def report_to(self, status: Callable[[str], None] | None) -> None:
        """Say which step, strategy and phase is being realised (a few seconds each; None: silent)."""
        self._status = status

    def _say(self, message: str) -> None:
        if self._status is not None:
            self._status(message)

    def limit_time(self, cap: TimeCap | None) -> None:
        """Stop realising once ``cap`` runs out (None: no cap), at the next query to the world; the search
        gives the same cap to its own loops."""
        self._time_cap = cap

    # ----------------------------------------------------------------------------- description

    @property
    def initial_state(self) -> State:
        return self._start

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
        if task.score(state) < self._threshold:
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
        """The template's clustered goals. With ``lazy_goals`` they come as sampled and each is sharpened
        (``refine_goal``) only once the search selects it, from a seed of its own drawn here; else all are
        sharpened now."""
        goals = self.learned.task.sample_goals(state, action, template, self.config.goal_samples, rng=rng)
        if self.config.lazy_goals:
            return [GoalOption(state.with_object(action, g.pose), g.probability, g.pose,
                               pending=int(rng.integers(2**63))) for g in goals]
        out: list[GoalOption] = []
        for g, X in zip(goals, self._sharpened(state, action, [g.pose for g in goals], rng), strict=True):
            twin = next((i for i, o in enumerate(out) if _same_place(o.goal_pose, X)), None)
            if twin is None:
                out.append(GoalOption(state.with_object(action, X), g.probability, X))
            else:  # two clusters climbed to one placement: one goal with both probabilities
                out[twin] = replace(out[twin], probability=out[twin].probability + g.probability)
        return out

    def refine_goal(self, parent_state: State, action: str, template: str, option: GoalOption) -> GoalOption:
        """A lazily sampled goal sharpened: Psi climbed near the sampled pose, then settled (``settle``)."""
        if option.pending is None:
            return option
        (X,) = self._sharpened(parent_state, action, [option.goal_pose], np.random.default_rng(option.pending))
        return GoalOption(parent_state.with_object(action, X), option.probability, X)

    def _sharpened(self, state: State, action: str, poses: list[RigidTransform], rng: np.random.Generator
                   ) -> list[RigidTransform]:
        """Sampled goal poses after climbing Psi (``goal_refinement``; a door along its arc) and settling."""
        task = self.learned.task
        skill = self.learned.skills.get(action)
        arc = None if skill is None else skill.motion.articulation
        O_now = state.pose(action).GetAsMatrix4()
        scorer = task.placement_scorer(state, action)

        def score(_state: State, _obj: str, X: np.ndarray) -> np.ndarray:
            return scorer(X)

        if arc is not None:  # a door's goal is an angle on its arc
            refined = refine_on_arcs(state, action, O_now, arc.pivot, arc.axis,
                                     [arc.angle_of(O_now, X.GetAsMatrix4()) for X in poses], score,
                                     self.config.arc_turn)
        else:
            refined = refine_goals(state, action, poses, score, rng, self.config.refinement)
        return [self.settle(state, action, X) for X, _ in refined]

    def settle(self, state: State, action: str, X_goal: RigidTransform) -> RigidTransform:
        """Put a sampled goal where a robot would actually leave the object.

        Goal samples carry kernel noise in every dimension, also in those the demonstrations never varied:
        a door stays on the arc it was demonstrated to turn on (its learned articulation), an upright object
        stays upright (roll and pitch of the sample dropped), and an object put down rests on what is under
        it (its height settled by bisection over collision queries, within ``settle_range``).
        """
        X_now = state.pose(action)
        skill = self.learned.skills.get(action)
        if skill is not None and skill.motion.articulation is not None:  # a door turns on its learned axis
            return to_rigid_transform(skill.motion.on_arc(X_now.GetAsMatrix4(), X_goal.GetAsMatrix4()))
        R_now = X_now.rotation().matrix()
        p = X_goal.translation().copy()
        R = X_goal.rotation().matrix()
        if R_now[2, 2] > np.cos(np.deg2rad(5.0)):  # upright now: keep it upright, keep the heading
            R = RotationMatrix.MakeZRotation(float(np.arctan2(R[1, 0], R[0, 0]))).matrix()
        return self._rest_on_support(state, action, RigidTransform(RotationMatrix(R), p))

    def _rest_on_support(self, state: State, action: str, X: RigidTransform) -> RigidTransform:
        w = self.world
        w.set_state(state, robot_base=False)
        w.set_robot_positions(self.q_start)
        tol = 5e-4

        def penetrates(dz: float) -> bool:
            w.set_object_pose(action, RigidTransform(X.rotation(), X.translation() + [0, 0, dz]))
            return bool(w.object_contacts([action], tolerance=tol))

        lo, hi = -self.config.settle_range, self.config.settle_range
        if penetrates(hi):
            return X  # blocked even when raised: leave it, check_goal will reject it
        if not penetrates(lo):
            return X  # nothing under it within reach of the settle: leave it, check_goal decides
        for _ in range(14):  # 160 mm / 2^14 ~ 0.01 mm
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if penetrates(mid) else (lo, mid)
        return RigidTransform(X.rotation(), X.translation() + [0, 0, hi + 1e-4])

    def score(self, state: State) -> float:
        return float(self.learned.task.score(state))

    def score_many(self, states: Sequence[State]) -> np.ndarray:
        """Psi of several states in one vectorised call."""
        return self.learned.task.score_many(states)

    # ----------------------------------------------------------------------------- lazy check

    def grasp_pose(self, action: str, state: State) -> RigidTransform:
        X_OG = self.learned.skills[action].grasp
        return to_rigid_transform(state.pose(action).GetAsMatrix4() @ X_OG)

    def check_goal(self, parent_state: State, action: str, template: str, child_state: State
                   ) -> FeasibilityVerdict:
        t0 = time.perf_counter()
        self.counts.check_goal += 1
        before = self.world.counts.as_dict()
        verdict = self._check_goal(parent_state, action, child_state)
        after = self.world.counts.as_dict()
        counts = {k: after[k] - before[k] for k in after}
        if not verdict[0]:
            self.counts.note(self.counts.goal_infeasible, verdict[1])
        self.counts.time_check_s += time.perf_counter() - t0
        return FeasibilityVerdict(verdict[0], verdict[1], counts)

    def _check_goal(self, parent: State, action: str, child: State) -> tuple[bool, str]:
        w = self.world
        w.set_robot_positions(self.q_start)
        w.set_state(child, robot_base=False)
        hits = w.object_contacts([action], tolerance=self.config.object_tolerance)
        if hits:
            c = hits[0]
            return False, f"goal in collision ({c.a} - {c.b})"
        for name in w.movable:
            if not w.is_supported(name):
                return False, f"unsupported ({name})"
        X_GO = RigidTransform(invert(self.learned.skills[action].grasp))
        key = (action, np.round(parent.matrices(), 5).tobytes())
        if key not in self._grasp_checks:  # every goal child of an action node shares its parent's grasp
            self._grasp_checks[key] = self._check_grasp(parent, action)
        grasp_xy, why = self._grasp_checks[key]
        if grasp_xy is None:
            return False, why
        others = (action, np.round(child.matrices([n for n in child.names if n != action]), 5).tobytes())
        X_place = child.pose(action).GetAsMatrix4()
        if self._near_place_failure(others, X_place):
            return False, "place unreachable (near an unreachable place)"
        w.set_state(child, robot_base=False)
        res = self.kin.reachable(self.grasp_pose(action, child), carried=Carried(action, X_GO),
                                 rng=np.random.default_rng(0), torso=self._torso, facing_from=grasp_xy)
        if not res.success:
            self._place_failures.setdefault(others, []).append(X_place)
            return False, f"place unreachable ({res.reason})"
        return True, ""

    def _near_place_failure(self, others: tuple[str, bytes], X_place: np.ndarray) -> bool:
        failed = self._place_failures.get(others)
        if not failed or self.config.place_failure_radius <= 0:
            return False
        F = np.asarray(failed)
        near = np.linalg.norm(F[:, :3, 3] - X_place[:3, 3], axis=1) <= self.config.place_failure_radius
        turned = rotation_distance(F[:, :3, :3], X_place[:3, :3]) <= self.config.place_failure_angle
        return bool(np.any(near & turned))

    def _check_grasp(self, parent: State, action: str) -> tuple[np.ndarray | None, str]:
        """The grasp base (x, y, yaw) in ``parent``, or None and why there is none."""
        w = self.world
        w.set_robot_positions(self.q_start)
        w.set_state(parent, robot_base=False)
        with w.carrying(action, self.side):
            res = self.kin.reachable(self.grasp_pose(action, parent), rng=np.random.default_rng(0),
                                     facing_from=self._start.base.as_array())
        if not res.success:
            return None, f"grasp unreachable ({res.reason})"
        if self.config.check_drive:
            # the grasp base must be reachable by driving from where the robot started, in this state
            # (free space is what a closed room door takes away; IK alone would put the base behind it).
            # The drive ends behind it, as in the realisation: the arm held in front would be in the table.
            pre = self._pre_pose(parent, res.base(w), self._q_tucked)
            if pre is None:
                return None, "grasp base not drivable (no free base before the grasp)"
            start_base = self._start.base
            if np.hypot(pre.x - start_base.x, pre.y - start_base.y) > 0.05:
                path = self.paths.plan(w, parent, start_base, pre, self._q_tucked)
                if not path.feasible:
                    return None, f"grasp base not drivable ({path.reason})"
        return res.q[w.base_indices].copy(), ""

    # ----------------------------------------------------------------------------- realisation

    def realize_step(self, context: RobotContext | None, step: PlanStep) -> StepRealization:
        t0 = time.perf_counter()
        self.counts.realize += 1
        cap = self._time_cap
        self.kin.set_interrupt(None if cap is None else cap.expired)
        try:
            ok, reason, motion = self._realize(context, step)
        except Interrupted:
            cap.stops("realisation")
            return StepRealization(False, "the time cap ran out while realising")
        finally:
            self.kin.set_interrupt(None)
            self.counts.time_realize_s += time.perf_counter() - t0
        if not ok:
            self.counts.note(self.counts.realize_failed, reason)
            return StepRealization(False, reason)
        return StepRealization(True, "", motion, RobotContext(motion.q[-1].copy()))

    def _realize(self, context: RobotContext | None, step: PlanStep) -> tuple[bool, str, StepMotion | None]:
        """Try the skill as learned (base and gripper from the motion models), then with the base standing
        where IK says the grasp is reachable ("deviate as necessary"): the first feasible motion wins."""
        reasons = []
        self._retracts = {}  # the retract is the same for every strategy: planned once per step
        for strategy in self.config.strategies:
            self._say(f"realising: move {step.action} relative to {step.template}, {strategy} strategy")
            ok, reason, motion = self._realize_with(context, step, strategy)
            if ok:
                return ok, reason, motion
            reasons.append(f"{strategy}: {reason}")
        return False, "; ".join(reasons), None

    def _stand_base(self, state: State, X_WG: RigidTransform, carried: Carried | None = None, *,
                    hold_torso: bool = False, facing_from: np.ndarray | None = None) -> BasePose | None:
        self.world.set_state(state, robot_base=False)
        res = self.kin.reachable(X_WG, carried=carried, rng=np.random.default_rng(0),
                                 back_offs=(0.0, 0.1, 0.2), torso=self._torso if hold_torso else None,
                                 facing_from=facing_from, clearance=self.config.stand_clearance,
                                 clearance_checks=self.config.stand_clearance_checks)
        return res.base(self.world) if res.success else None

    def _shared_stand(self, before: State, after: State, G_grasp: np.ndarray, G_place: np.ndarray,
                      q_seed: np.ndarray, torso: float) -> BasePose | None:
        """A base pose from which both the grasp and the place are reachable, else one reaching the grasp."""
        X_grasp, X_place = to_rigid_transform(G_grasp), to_rigid_transform(G_place)
        here = q_seed[self.world.base_indices]
        first = self._stand_base(before, X_grasp, facing_from=here)
        candidates = [first, self._stand_base(after, X_place, facing_from=here)]
        for b in candidates:
            if b is None:
                continue
            self.world.set_state(before, robot_base=False)
            ok_grasp = self.kin.solve(X_grasp, base=b, torso=torso, q_seed=q_seed, restarts=1).success
            self.world.set_state(after, robot_base=False)
            ok_place = self.kin.solve(X_place, base=b, torso=torso, q_seed=q_seed, collision_free=False,
                                      restarts=1).success
            if ok_grasp and ok_place:
                return b
        return first

    def _realize_with(self, context: RobotContext | None, step: PlanStep, strategy: str
                      ) -> tuple[bool, str, StepMotion | None]:
        w, cfg = self.world, self.config
        obj = step.action
        skill = self.learned.skills[obj]
        before, after = step.state_before, step.state_after
        q = (self.q_start if context is None else context.q).copy()
        torso = float(q[w.torso_index])
        X_OG = skill.grasp
        X_GO = invert(X_OG)
        O_start = before.pose(obj).GetAsMatrix4()
        O_goal = after.pose(obj).GetAsMatrix4()
        times: list[float] = []
        path: list[np.ndarray] = []
        segments: dict[str, tuple[int, int]] = {}
        pieces: list[tuple[int, str]] = []  # waypoints added between two far-apart ones: checked at the end

        def append(name: str, qs: np.ndarray, dts: np.ndarray) -> None:
            start = len(path)
            t = times[-1] if times else 0.0
            for qi, dti in zip(qs, dts, strict=True):
                steps = [qi]
                if path and np.max(np.abs(qi - path[-1])) > cfg.max_waypoint_jump:
                    # a jump (the wrist turned over, an IK branch switch): eased pieces on the hand's
                    # path, collision checked once the path is assembled (``_check_pieces``)
                    steps = self._jump_pieces(path[-1], qi)
                    dti /= len(steps)
                    pieces.extend((len(path) + k, name) for k in range(len(steps) - 1))
                    jumps = sum(key.startswith(f"{name} jump") for key in segments)
                    segments[f"{name} jump {jumps + 1}"] = (len(path), len(path) + len(steps) - 1)
                for qk in steps:
                    dtk = dti
                    if path:  # slow down where a waypoint asks more than the joints' speed limits allow
                        dtk = max(dti, float(np.max(np.abs(qk - path[-1]) / self._v_max)))
                    t += dtk
                    times.append(t)
                    path.append(qk)
            segments[name] = (start, len(path))

        w.set_state(before, robot_base=False)
        times.append(0.0)
        path.append(q.copy())
        # 1. retract the arm to the nominal carry configuration (joint interpolation, checked)
        q_ready = self._folded(q)
        if np.max(np.abs(q_ready - q)) > 1e-3:
            key = q.tobytes()
            if key not in self._retracts:
                self._retracts[key] = self._retract(q, q_ready)
            qs, reason = self._retracts[key]
            if reason:
                return False, f"retract: {reason}", None
            append("retract", qs, np.full(len(qs), 0.15))
            q_ready = qs[-1].copy()
        # 2. drive to where the skill starts (learned), or to a base from which IK reaches the grasp (stand)
        stand = None
        if strategy in ("stand", "direct"):
            stand = self._shared_stand(before, after, O_start @ X_OG, O_goal @ X_OG, q, torso)
            if stand is None:
                return False, "no stand pose reaches the grasp", None
            target = stand
        else:
            target = self._learned_grasp_base(skill, O_start, O_goal, q_ready)
        pre = self._pre_pose(before, target, q_ready)
        if pre is None:
            return False, "drive: no collision-free base before the grasp", None
        approach = pre.as_array()
        start_base = BasePose.from_array(q_ready[w.base_indices])
        goal_base = BasePose.from_array(approach)
        if (np.hypot(approach[0] - start_base.x, approach[1] - start_base.y) > 0.02
                or abs(wrap_angle(approach[2] - start_base.yaw)) > np.deg2rad(2)):
            idle = w.arm_indices[self._idle_side]
            tucked_already = np.allclose(q_ready[idle], pr2.TUCKED_ARM[self._idle_side])
            # with the tucked arm to fall back on, a drive with the parked arm is given a smaller search: one
            # that needs more (a doorway the parked arm does not pass) is driven tucked instead
            parked = BaseMotionConfig() if tucked_already else replace(BaseMotionConfig(),
                                                                        max_expansions=cfg.parked_drive_expansions)
            bp = self.paths.plan(w, before, start_base, goal_base, q_ready, config=parked)
            q_drive, why = q_ready, ""
            if not bp.feasible:
                q_drive, tuck, why = self._tucked_idle(q_ready, before)
                if q_drive is not q_ready:
                    bp = self.paths.plan(w, before, start_base, goal_base, q_drive)
            if not bp.feasible:
                return False, f"drive: {bp.reason}" + (f" (idle arm not tucked: {why})" if why else
                                                       " (idle arm tucked too)"), None
            if q_drive is not q_ready:
                append("tuck", tuck, np.full(len(tuck), 0.15))
            poses = bp.sample(cfg.drive_dt)
            qs = np.array([w.robot_q(b, torso, template=q_drive) for b in poses[1:]])
            if len(qs):
                append("drive", qs, np.full(len(qs), cfg.drive_dt))
            if q_drive is not q_ready:
                q_end = path[-1].copy()
                q_park = q_end.copy()
                idle = w.arm_indices[self._idle_side]
                q_park[idle] = q_ready[idle]
                park, reason = self._idle_arm_path(q_end, q_park, before)
                if reason:
                    return False, f"drive: the idle arm, tucked to pass, cannot park again ({reason})", None
                append("park", park, np.full(len(park), 0.15))
        q_here = path[-1].copy()
        # 3. generate the action's motion from here
        start_gripper = w.tool_pose(self.side, q_here).GetAsMatrix4()
        orientations = {"reach": "slerp", "release": "hold"}
        phases = skill.motion.generate_action(O_start, O_goal, start_gripper, q_here[w.base_indices], dt=cfg.dt,
                                              orientations=orientations)
        if self._flipped(phases["manipulate"], skill.motion.phases["manipulate"]):
            phases = skill.motion.generate_action(O_start, O_goal, start_gripper, q_here[w.base_indices],
                                                  dt=cfg.dt, orientations={**orientations, "manipulate": "slerp"})
        # keep the base at the stand pose where the place is reachable from it too
        stand_place = self._placeable_from(stand, after, obj, O_goal @ X_OG, torso, q_here)
        carried = Carried(obj, RigidTransform(X_GO))
        t_grasp = t_release = 0.0
        for name in ("reach", "manipulate", "release"):
            self._say(f"realising: move {obj} relative to {step.template}, {strategy} strategy, {name}")
            traj = phases[name]
            also = ""  # why the fall-backs failed too
            X = to_rigid_transforms(traj.gripper[1:])
            here = BasePose.from_array(q_here[w.base_indices])
            if stand is not None and name == "reach":  # in from the pre-grasp base while the arm reaches
                bases = _ease_bases(BasePose.from_array(q_here[w.base_indices]), stand, len(X))
            elif stand is not None and stand_place is not None:
                # the release stands where the carry ended (at the stand, unless a fall-back carry moved it)
                bases = [stand if name == "manipulate" else here] * len(X)
            else:  # the learned base motion, re-anchored to where the base actually is, kept off furniture
                w.set_state(before if name == "reach" else after, robot_base=False)
                bases = self._clear_bases(_reanchored_bases(traj.base, here), q_here)
            if name == "reach" and strategy == "direct":
                w.set_state(before, robot_base=False)
                X, res, base = self._direct_reach(q_here, stand, torso, to_rigid_transform(O_start @ X_OG), obj)
                if res.all_feasible and base is not stand:  # the place is judged from where the reach ended
                    stand = base
                    stand_place = self._placeable_from(stand, after, obj, O_goal @ X_OG, torso, res.q[-1])
            elif name == "reach":
                X = _straight_final_approach(X, to_rigid_transform(O_start @ X_OG), cfg.approach_distance)
                w.set_state(before, robot_base=False)
                res = self._track_with_contact_window(X, bases, torso, q_here, obj, at_end=True)
            elif name == "manipulate":
                # deviate as necessary: carry higher if the object scrapes by; stand still if the learned
                # base motion takes the gripper out of reach
                articulated = skill.motion.articulation is not None
                plans: list = [bases, "follow", [here] * len(X)]
                if articulated:  # the door swings into the base: step back from its hinge while pulling
                    pivot = O_start @ np.append(skill.motion.articulation.pivot, 1.0)
                    plans += [_away_from(plan, pivot[:2], d) for d in cfg.door_step_backs
                              for plan in (bases, [here] * len(X))]
                for base_plan in plans:
                    if isinstance(base_plan, str):
                        base_plan = self._porter_bases(X, here, after, O_goal @ X_OG, obj)
                        if base_plan is None:
                            continue
                    for lift in (0.0,) if articulated else cfg.carry_lifts:  # a door cannot be lifted
                        X_lift = X if lift == 0.0 else _lifted(X, lift)
                        res = self._track_carry(X_lift, base_plan, torso, q_here, carried, exact=articulated)
                        if res.all_feasible:
                            break
                    if res.all_feasible:
                        break
                if not res.all_feasible and not articulated:
                    out = self._withdraw_then_carry(skill, O_start, O_goal, traj.gripper[0], q_here, torso, carried,
                                                    after)
                    if isinstance(out, str):
                        out_drive = self._withdraw_drive_place(skill, O_start, O_goal, traj.gripper[0], q_here,
                                                               torso, carried, before, after)
                        if isinstance(out_drive, str):
                            also = f" (withdraw, carry: {out}; withdraw, drive, place: {out_drive})"
                        out = out_drive
                    if not isinstance(out, str):
                        X, res = out
            else:
                # hold still while the fingers open (their URDF speed takes ~0.4 s): a retreat that starts at
                # once drags the still-closed fingers along a handle and pulls the released door with it
                n_open = int(np.ceil(cfg.release_dwell / cfg.dt))
                if n_open:
                    append("open", np.repeat(q_here[None], n_open, axis=0), np.full(n_open, cfg.dt))
                w.set_state(after, robot_base=False)
                straight = _retreat(to_rigid_transform(traj.gripper[0]), cfg.dt)
                still = [BasePose.from_array(q_here[w.base_indices])] * len(straight)
                # fingers around a door's handle bar leave it only along the approach axis: a door, free on
                # its hinge once let go, would be dragged along by any sideways part of the learned retreat
                options = ([(straight, still), (X, bases), (straight, _backing_bases(straight, still[0]))]
                           if skill.motion.articulation is not None
                           else [(_straight_initial_retreat(X, to_rigid_transform(traj.gripper[0]),
                                                            cfg.approach_distance), bases),
                                 (straight, still), (straight, _backing_bases(straight, still[0]))])
                for X, bases in options:  # deviate as necessary: back straight out along the approach, then up
                    res = self._track_with_contact_window(X, bases, torso, q_here, obj, at_end=False)
                    if res.all_feasible:
                        break
            if not res.all_feasible:
                i = res.first_failure
                return False, f"{name} waypoint {i + 1}/{len(X)}: {res.reasons[i]}{also}", None
            if name == "manipulate":
                t_grasp = times[-1]
            append(name, res.q, np.full(len(res.q), cfg.dt))
            if name == "manipulate":
                t_release = times[-1]
            q_here = res.q[-1].copy()
        if skill.motion.articulation is not None:
            cleared = self._clear_articulated(q_here, after, obj, skill.motion.articulation)
            if cleared is not None:
                append("clear", cleared, np.full(len(cleared), cfg.dt))
                q_here = cleared[-1].copy()
        why = self._check_pieces(path, pieces, before, after, obj, carried)
        if why:
            return False, why, None
        w.set_state(after, robot_base=False)
        qarr = np.array(path)
        times = list(_accel_limited_times(qarr, np.asarray(times), self._v_max * cfg.accel_per_speed))
        m0, m1 = segments["manipulate"]
        t_grasp, t_release = times[m0 - 1], times[m1 - 1]
        grip = np.array([w.tool_pose(self.side, qi).translation() for qi in qarr])
        w.set_robot_positions(qarr[-1])
        motion = StepMotion(obj, self.side, np.asarray(times), qarr, t_grasp, t_release, X_GO, segments,
                            grip, qarr[:, w.base_indices], {})
        return True, "", motion

    def _check_pieces(self, path: list[np.ndarray], pieces: list[tuple[int, str]], before: State, after: State,
                      obj: str, carried: Carried) -> str:
        """Collisions of the in-between configurations of jumps (the tracked waypoints were checked as they
        were tracked): the first one, as a reason, or "" when every piece is free."""
        w = self.world
        for i, name in pieces:
            w.set_state(after if name in ("open", "release", "clear") else before, robot_base=False)
            if name == "manipulate":
                why = self.kin.collision_reason(path[i], carried)
            else:
                why = self.kin.collision_reason(path[i], ignore=(obj,) if name in ("reach", "release") else ())
            if why:
                return f"{name}: turning between waypoints: {why}"
        return ""

    def _jump_pieces(self, q_from: np.ndarray, q_to: np.ndarray) -> list[np.ndarray]:
        """A jump between two waypoints (the wrist turned over, an IK branch switch) as eased pieces at most
        ``jump_piece`` apart, each brought back onto the hand path (the pose interpolated between the two
        ends' hand poses, from the joint-space interpolation as seed): a straight joint line through a
        turn-over swings a held door's hinge 2-7 cm off its axis. Pieces the arm cannot bring onto the path
        stay on the joint line. Ends with ``q_to``."""
        w, kin = self.world, self.kin
        n = _joint_steps(q_from, q_to, self.config.jump_piece)
        X_a, X_b = w.tool_pose(self.side, q_from), w.tool_pose(self.side, q_to)
        out = []
        for k in range(1, n):
            a = float(_smoothstep(k / n))
            q_lin = q_from + a * (q_to - q_from)
            q_k, dp, da = kin.converge(q_lin, _interpolated(X_a, X_b, a))
            near = np.max(np.abs(q_k - q_lin)) < 0.5 and kin.in_limits(q_k)
            out.append(q_k if near and dp < 2e-3 and da < np.deg2rad(1.0) else q_lin)
        return out + [q_to]

    def _placeable_from(self, base: BasePose | None, after: State, obj: str, G_place: np.ndarray, torso: float,
                        q_seed: np.ndarray) -> BasePose | None:
        """``base`` when IK reaches the place from it with the object held (collisions judged later), else None."""
        if base is None:
            return None
        self.world.set_state(after, robot_base=False)
        with self.world.carrying(obj, self.side):
            ok = self.kin.solve(to_rigid_transform(G_place), base=base, torso=torso, q_seed=q_seed, carried=None,
                                collision_free=False, restarts=1).success
        return base if ok else None

    def _flipped(self, carry, model) -> bool:
        """A generated carry far longer than the demonstrated one: the frames' orientation predictions
        disagree by about a half turn (a goal turned far from the demonstrated ones) and their product
        flips, so the reference spins the hand; the caller regenerates it along the geodesic."""
        return carry.duration > self.config.max_stretch * model.duration_

    def _withdraw_then_carry(self, skill, O_start, O_goal, G_grasp, q0, torso, carried: Carried, after: State):
        """Slide the object out the way the hand came in, then carry it as learned from there.

        A box taken from a shelf must leave along the shelf before it may turn toward its goal; the learned
        carry bends toward the goal from the start (the goal frame pulls) and a cabinet with 5 cm of
        headroom leaves no room to lift over its edge. The hand first rises ``withdraw_rise`` and backs out
        along its approach axis, base still; then the manipulation model is regenerated with the object's
        start frame where the withdrawal left it.
        Returns (waypoints, tracking result) of the first variant that is feasible, else why the last failed.
        """
        w, cfg = self.world, self.config
        X0 = to_rigid_transform(G_grasp)
        here = BasePose.from_array(q0[w.base_indices])
        why = "no withdrawal distance"
        for back in cfg.withdraw_distances:
            W = _withdraw(X0, back, cfg.withdraw_rise)
            first = self._track_withdrawal(W, here, torso, q0, carried)
            if not first.all_feasible:
                why = f"withdraw {back:.2f} m: {first.reasons[first.first_failure]}"
                continue
            here_out = BasePose.from_array(first.q[-1][w.base_indices])
            q_mid = first.q[-1].copy()
            O_out = W[-1].GetAsMatrix4() @ invert(skill.grasp)  # the carry starts over from out here
            model = skill.motion.phases["manipulate"]
            args = (W[-1].GetAsMatrix4(), q_mid[w.base_indices], phase_frames("manipulate", O_out, O_goal),
                    O_goal @ skill.grasp)
            rest = model.generate(*args, dt=cfg.dt)
            if self._flipped(rest, model):
                rest = model.generate(*args, dt=cfg.dt, orientation="slerp")
            X_rest = to_rigid_transforms(rest.gripper[1:])
            porter = self._porter_bases(X_rest, here_out, after, O_goal @ skill.grasp, carried.name)
            for bases in (_reanchored_bases(rest.base, here_out), porter, [here_out] * len(X_rest)):
                if bases is None:
                    continue
                second = self._track_carry(X_rest, bases, torso, q_mid, carried)
                if second.all_feasible:
                    return W + X_rest, _joined(first, second)
                why = f"carry after {back:.2f} m: {second.reasons[second.first_failure]}"
        return why

    def _withdraw_drive_place(self, skill, O_start, O_goal, G_grasp, q0, torso, carried: Carried,
                              before: State, after: State):
        """Withdraw the object, drive with it held (2-D A* with the object in the collision model) to a
        base behind one from which IK reaches the place, and set it down from there (an arc over what is
        in between, the base easing in): a carry too long or too cluttered for the learned base motion
        becomes transport plus a short placing motion. The goal itself is still the learned one; the bases
        tried are ``_place_stands``.
        Returns (waypoints, tracking result), else why the last variant failed."""
        w, cfg = self.world, self.config
        X0 = to_rigid_transform(G_grasp)
        here = BasePose.from_array(q0[w.base_indices])
        X_place = O_goal @ skill.grasp
        why = "no base reaches the place"
        withdrawn: dict[float, tuple[list[RigidTransform], TrackResult] | str] = {}
        for place in self._place_stands(after, to_rigid_transform(X_place), carried, here):
            for back in cfg.withdraw_distances:
                if back not in withdrawn:
                    withdrawn[back] = self._withdraw_and_stow(X0, back, here, torso, q0, carried, before)
                if isinstance(withdrawn[back], str):
                    why = withdrawn[back]
                    continue
                W, first = withdrawn[back]
                q_mid = first.q[-1].copy()
                here_out = BasePose.from_array(q_mid[w.base_indices])
                c, s_ = np.cos(place.yaw), np.sin(place.yaw)
                for pre_back in cfg.pre_grasp_backoffs:
                    pre = BasePose(place.x - pre_back * c, place.y - pre_back * s_, place.yaw)
                    bp = self.paths.plan(w, before, here_out, pre, q_mid, carried=carried, config=cfg.carry_drive)
                    if not bp.feasible:
                        why = f"drive: {bp.reason}"
                        continue
                    drive = np.array([w.robot_q(b, torso, template=q_mid) for b in bp.sample(cfg.drive_dt)[1:]])
                    q_pre = drive[-1] if len(drive) else q_mid
                    G_pre = w.tool_pose(self.side, q_pre)
                    X_rest = _placing_path(G_pre, to_rigid_transform(X_place), cfg.dt)
                    w.set_state(after, robot_base=False)
                    second = self._track_carry(X_rest, _ease_bases(pre, place, len(X_rest)), torso, q_pre,
                                               carried)
                    if not second.all_feasible:
                        why = f"placing: {second.reasons[second.first_failure]}"
                        direct = self._direct_place(q_pre, place, to_rigid_transform(X_place), torso, carried)
                        if isinstance(direct, str):
                            why += f" (direct: {direct})"
                            continue
                        X_rest, second = direct
                    n_drive = len(drive)
                    driven = TrackResult(drive.reshape(n_drive, -1), np.ones(n_drive, bool), [""] * n_drive)
                    return W + [G_pre] * n_drive + X_rest, _joined(first, driven, second)
        return why

    def _direct_place(self, q_pre: np.ndarray, place: BasePose, X_place: RigidTransform, torso: float,
                      carried: Carried) -> tuple[list[RigidTransform], TrackResult] | str:
        """Set the object down as a textbook would, when the arc from the stowed hand (``_placing_path``)
        cannot be tracked: the arm moves in joint space, base still behind the place, into the posture that
        holds the object ``place_above`` over the place from ``place``; the base eases in with the arm so
        held; the hand comes straight down. The tracking IK follows the stowed arm's branch: turning a
        side-grasped box 70 deg on the way, it dropped the elbow onto the table's edge.
        Returns (hand poses, joint path), else why not."""
        w, kin, cfg = self.world, self.kin, self.config
        X_above = RigidTransform(X_place.rotation(), X_place.translation() + [0.0, 0.0, cfg.place_above])
        top = kin.solve(X_above, base=place, torso=torso, q_seed=q_pre, carried=carried, restarts=2,
                        rng=np.random.default_rng(0))
        if not top.success:
            return f"over the place: {top.reason}"
        yaw = w.base_indices[2]
        q_top = top.q.copy()
        q_top[yaw] = q_pre[yaw] + wrap_angle(q_top[yaw] - q_pre[yaw])  # no spin between the two
        q_held = q_top.copy()
        q_held[w.base_indices] = q_pre[w.base_indices]
        moves = []
        for qa, qb in ((q_pre, q_held), (q_held, q_top)):
            qs, why = self._joint_path(qa, qb, _joint_steps(qa, qb, 0.02, at_least=5), eased=True,
                                       carried=carried)
            if why:
                return why
            moves.append(qs)
        qs = np.vstack(moves)
        X_moves = [w.tool_pose(self.side, qi) for qi in qs]
        n_down = max(2, int(np.ceil(cfg.place_above / (0.1 * cfg.dt))))
        X_down = [_interpolated(X_above, X_place, float(_smoothstep((i + 1) / n_down))) for i in range(n_down)]
        down = self._track_relaxed(X_down, [place] * n_down, torso, q_top, carried, {})
        if not down.all_feasible:
            return f"down: {down.reasons[down.first_failure]}"
        moved = TrackResult(qs, np.ones(len(qs), bool), [""] * len(qs))
        return X_moves + X_down, _joined(moved, down)

    def _withdraw_and_stow(self, X0: RigidTransform, back: float, here: BasePose, torso: float, q0: np.ndarray,
                           carried: Carried, before: State) -> tuple[list[RigidTransform], TrackResult] | str:
        """The object withdrawn ``back`` m along the approach and stowed for driving (hand poses, joint
        path), else why not."""
        w = self.world
        W = _withdraw(X0, back, self.config.withdraw_rise)
        w.set_state(before, robot_base=False)
        first = self._track_withdrawal(W, here, torso, q0, carried)
        if not first.all_feasible:
            return f"withdraw {back:.2f} m: {first.reasons[first.first_failure]}"
        here_out = BasePose.from_array(first.q[-1][w.base_indices])
        stowed = self._stow(W[-1], here_out, torso, first.q[-1], carried)
        if isinstance(stowed, str):
            return f"stow after {back:.2f} m: {stowed}"
        X_stow, stow = stowed
        return W + X_stow, _joined(first, stow)

    def _place_stands(self, after: State, X_place: RigidTransform, carried: Carried, here: BasePose
                      ) -> Iterator[BasePose]:
        """Bases from which IK reaches the place holding the object (torso held), to drive to, nearest to
        ``here`` first: the one ``_stand_base`` finds, and those found from seeds facing the place from
        ``place_ring_headings`` headings around it (``place_ring_tries`` of these at most).

        The base IK finds first may lie where a drive with the object gets to only the long way round, or not
        at all: in Task 2 a side-grasped box to be set down turned toward the table's far end was reached first
        from beyond that end, past the 0.8 m gap between table and cabinet, though it is reached from the
        table's near end as well."""
        w, cfg = self.world, self.config
        first = self._stand_base(after, X_place, carried, hold_torso=True, facing_from=here.as_array())
        p = X_place.translation()
        found: list[BasePose] = []
        w.set_state(after, robot_base=False)
        for k in range(cfg.place_ring_headings):
            yaw = 2.0 * np.pi * k / cfg.place_ring_headings
            seed = self.q_start.copy()
            seed[w.base_indices] = [p[0] - cfg.place_ring_distance * np.cos(yaw),
                                    p[1] - cfg.place_ring_distance * np.sin(yaw), yaw]
            res = self.kin.solve(X_place, q_seed=seed, carried=carried, torso=self._torso, restarts=1,
                                 rng=np.random.default_rng(k))
            if not res.success:
                continue
            b = res.base(w)
            if all(np.hypot(b.x - o.x, b.y - o.y) > 0.05 or abs(wrap_angle(b.yaw - o.yaw)) > 0.2
                   for o in found + ([first] if first is not None else [])):
                found.append(b)
        found.sort(key=lambda b: np.hypot(b.x - here.x, b.y - here.y))
        stands = ([first] if first is not None else []) + found[:cfg.place_ring_tries]
        yield from sorted(stands, key=lambda b: np.hypot(b.x - here.x, b.y - here.y))

    def _stow(self, X_from: RigidTransform, base: BasePose, torso: float, q0: np.ndarray, carried: Carried
              ) -> tuple[list[RigidTransform], TrackResult] | str:
        """Raise the withdrawn object and draw it in toward the body before driving with it.

        Straight out of a shelf the hand is at arm's length and the object only a few centimetres above the
        shelf, which is about as high as the table it is carried to: the arm held so would sweep through the
        table at the placing base (and the drive would need a wide corridor). The hand rises ``stow_rises``
        and comes in to at most ``stow_reach`` ahead of the base centre, orientation held, base still; where
        drawing it in swings the elbow into the open door beside it, the hand only rises.
        """
        cfg = self.config
        X_BW = base.transform().inverse()
        p_B = (X_BW @ X_from).translation()
        why = "no stow height"
        for reach, rise in [(cfg.stow_reach, r) for r in cfg.stow_rises] + [(np.inf, r) for r in cfg.stow_rises]:
            target_B = np.array([min(p_B[0], reach), p_B[1], p_B[2] + rise])
            X_to = RigidTransform(X_from.rotation(), base.transform() @ target_B)
            n = max(5, int(np.ceil(np.linalg.norm(X_to.translation() - X_from.translation()) / (0.1 * cfg.dt))))
            X = [_interpolated(X_from, X_to, float(_smoothstep(k / n))) for k in range(1, n + 1)]
            res = self._track_relaxed(X, [base] * n, torso, q0, carried, {})
            if res.all_feasible:
                return X, res
            why = f"{rise:.2f} m up{'' if np.isinf(reach) else ', drawn in'}: {res.reasons[res.first_failure]}"
        return why

    def _track_withdrawal(self, W: list[RigidTransform], here: BasePose, torso: float, q0: np.ndarray,
                          carried: Carried) -> TrackResult:
        """Withdraw the held object along ``W`` with the base still, else with the base backing up under
        the hand (the arm then keeps its shape: a box pulled out of a shelf from a base close to it, which
        the arm alone cannot reach back far enough for, or which swings the elbow into the open door)."""
        still = self._track_relaxed(W, [here] * len(W), torso, q0, carried, {})
        if still.all_feasible:
            return still
        moved = self._track_relaxed(W, _backing_bases(W, here), torso, q0, carried, {})
        return moved if moved.all_feasible else still

    def _porter_bases(self, X, here: BasePose, after: State, G_place: np.ndarray, obj: str
                      ) -> list[BasePose] | None:
        """Carry with the base walking along under the hand (``_following_bases``), easing over the last
        half into a base from which IK reaches the place (None when there is none)."""
        place = self._stand_base(after, to_rigid_transform(G_place), Carried(obj, RigidTransform(
            invert(self.learned.skills[obj].grasp))), hold_torso=True, facing_from=here.as_array())
        if place is None:
            return None
        follow = _following_bases(X, here)
        n = len(follow)
        out = []
        for i, b in enumerate(follow):
            a = _smoothstep((i / max(1, n - 1) - 0.5) / 0.35)
            dyaw = wrap_angle(place.yaw - b.yaw)
            out.append(BasePose(b.x + a * (place.x - b.x), b.y + a * (place.y - b.y), float(wrap_angle(b.yaw + a * dyaw))))
        return out

    def _clear_bases(self, bases: list[BasePose], q: np.ndarray, max_back: float = 0.1, step: float = 0.01
                     ) -> list[BasePose]:
        """A learned base path backed off along its heading where the base itself would touch the furniture
        (a re-anchored demonstration brushes a table edge by millimetres): the arm reaches the little extra.
        Offsets are spread over their neighbours so the base path stays smooth."""
        w = self.world
        back = np.zeros(len(bases))
        for i in sorted(set(range(0, len(bases), 5)) | {len(bases) - 1}):  # the spread covers the rest
            b = bases[i]
            ux, uy = np.cos(b.yaw), np.sin(b.yaw)
            back[i] = max_back
            for k in range(int(round(max_back / step)) + 1):
                w.set_robot_positions(w.robot_q(BasePose(b.x - k * step * ux, b.y - k * step * uy, b.yaw),
                                                float(q[w.torso_index]), template=q))
                if not any(BASE_LINK in (hit.a, hit.b) for hit in w.robot_contacts()):
                    back[i] = k * step
                    break
        if not back.any():
            return bases
        n = len(back)
        # a max over +-10 then a mean over +-5 waypoints: every checked waypoint's offset holds for its
        # unchecked neighbours, and the base eases into and out of it
        wide = np.array([back[max(0, i - 10):i + 11].max() for i in range(n)])
        smooth = np.array([wide[max(0, i - 5):i + 6].mean() for i in range(n)])
        return [BasePose(b.x - d * np.cos(b.yaw), b.y - d * np.sin(b.yaw), b.yaw) for b, d in zip(bases, smooth,
                                                                                                   strict=True)]

    def _learned_grasp_base(self, skill, O_start: np.ndarray, O_goal: np.ndarray, q: np.ndarray) -> BasePose:
        """Where the learned reach brings the base, relative to the object (the reach ends at the grasp)."""
        w = self.world
        reach = skill.motion.phases["reach"].generate(
            w.tool_pose(self.side, q).GetAsMatrix4(), q[w.base_indices], phase_frames("reach", O_start, O_goal),
            O_start @ skill.grasp, dt=0.1, orientation="slerp")
        return BasePose.from_array(reach.base[-1])

    def _pre_pose(self, state: State, target: BasePose, q_ready: np.ndarray) -> BasePose | None:
        """A base pose ``pre_grasp_backoffs`` behind ``target`` (along its heading) that is free with the arm
        in its carry configuration: the drive ends there and the reach brings the base in. Driving right up
        to the grasp base with the arm held out in front would push the hand into a cabinet or a table."""
        w = self.world
        w.set_state(state, robot_base=False)
        c, s_ = np.cos(target.yaw), np.sin(target.yaw)
        for back in self.config.pre_grasp_backoffs:
            pre = BasePose(target.x - back * c, target.y - back * s_, target.yaw)
            w.set_robot_positions(w.robot_q(pre, float(q_ready[w.torso_index]), template=q_ready))
            if not w.robot_contacts():
                return pre
        return None

    def _joint_path(self, qa: np.ndarray, qb: np.ndarray, steps: int, *, eased: bool = False,
                    carried: Carried | None = None) -> tuple[np.ndarray, str]:
        """``steps`` configurations from ``qa`` (excluded) to ``qb``, straight in joint space, each collision
        checked (with ``carried`` in the hand): the waypoints (up to the first collision) and that collision
        ("" when free). ``eased``
        spaces them by a smoothstep, so a path timed at uniform steps starts and stops gently (a fold that
        sets off at full joint speed leaves the simulated arm 0.1 rad behind)."""
        s = np.linspace(0, 1, steps + 1)[1:]
        if eased:
            s = _smoothstep(s)
        qs = qa[None] + s[:, None] * (qb - qa)[None]
        for i, qi in enumerate(qs):
            reason = self.kin.collision_reason(qi, carried)
            if reason:
                return qs[:i + 1], reason
        return qs, ""

    def _direct_reach(self, q: np.ndarray, stand: BasePose, torso: float, X_grasp: RigidTransform, obj: str
                      ) -> tuple[list[RigidTransform], TrackResult, BasePose]:
        """The reach as a manipulation textbook does it, when the learned one scrapes past something: the
        base moves in while the arm moves in joint space to a pre-grasp ``approach_distance`` behind the
        grasp (IK, collision free), then the hand comes straight in along its approach axis.

        Bases tried: squarely facing the grasp from where the robot is (the arm straight ahead sweeps
        least past the object's neighbours), backed off 0 / 10 / 20 cm, then ``stand``. Returns the hand
        poses, the joint path and the base it ends at."""
        w, kin, cfg = self.world, self.kin, self.config
        X_pre = RigidTransform(X_grasp.rotation(), X_grasp.translation()
                               - cfg.approach_distance * X_grasp.rotation().matrix()[:, 0])
        here = q[w.base_indices]
        facing = kin.base_seed(X_grasp, facing_from=here)
        ux, uy = np.cos(facing.yaw), np.sin(facing.yaw)
        bases = [BasePose(facing.x - d * ux, facing.y - d * uy, facing.yaw) for d in (0.0, 0.1, 0.2)] + [stand]
        fail: tuple[list[RigidTransform], TrackResult, BasePose] | None = None
        for base in bases:
            pre = kin.solve(X_pre, base=base, torso=torso, q_seed=q, restarts=1, rng=np.random.default_rng(0))
            if not pre.success:
                if fail is None:
                    fail = ([X_pre], TrackResult(q[None].copy(), np.zeros(1, bool), [f"pre-grasp: {pre.reason}"]),
                            base)
                continue
            q_pre = pre.q.copy()
            q_pre[w.base_indices[2]] = here[2] + wrap_angle(q_pre[w.base_indices[2]] - here[2])
            qs, why = self._joint_path_via(q, q_pre, X_pre, base, torso)
            X_moves = [w.tool_pose(self.side, qi) for qi in qs]
            if why:  # the joint path stops at its first collision
                ok = np.arange(len(qs)) < len(qs) - 1
                fail = (X_moves, TrackResult(qs, ok, ["" if o else why for o in ok]), base)
                continue
            moved = TrackResult(qs, np.ones(len(qs), bool), [""] * len(qs))
            n_in = max(2, int(np.ceil(cfg.approach_distance / 0.005)))
            X_in = [_interpolated(X_pre, X_grasp, (i + 1) / n_in) for i in range(n_in)]
            w.set_robot_positions(q_pre)
            final = self._track_with_contact_window(X_in, [base] * n_in, torso, q_pre, obj, at_end=True)
            out = (X_moves + X_in, _joined(moved, final), base)
            if final.all_feasible:
                return out
            fail = out
        return fail

    def _joint_path_via(self, q: np.ndarray, q_pre: np.ndarray, X_pre: RigidTransform, base: BasePose,
                        torso: float) -> tuple[np.ndarray, str]:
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
            parts, qa, why = [], q, ""
            for qb in via:
                seg, why = self._joint_path(qa, qb, _joint_steps(qa, qb, 0.05, at_least=5))
                parts.append(seg)
                if why:
                    break
                qa = qb
            if not why:
                return np.vstack(parts), ""
        return np.vstack(parts), why

    def _retract(self, q: np.ndarray, q_ready: np.ndarray) -> tuple[np.ndarray, str]:
        """Joint-space path from ``q`` to the carry configuration, every configuration collision checked.

        Straight in joint space when that is free; else first away from what the hand is next to (the door
        it just let go of swings toward the robot): the gripper backs out along its approach axis, or the
        base backs up, or both, and the arm folds from there. Returns the waypoints, or the first collision.
        """
        w, kin, cfg = self.world, self.kin, self.config
        qs, first = self._joint_path(q, q_ready, cfg.retract_steps)
        if not first:
            return qs, ""
        X0 = w.tool_pose(self.side, q)
        here = BasePose.from_array(q[w.base_indices])
        for back_hand, back_base in ((0.1, 0.0), (0.0, 0.25), (0.1, 0.25)):
            path, qa = [], q.copy()
            if back_hand > 0.0:
                X = _retreat(X0, cfg.dt, back=back_hand, up=0.0, n=10)
                res = kin.track(X, [here] * len(X), float(q[w.torso_index]), qa)
                if not res.all_feasible:
                    continue
                path.append(res.q)
                qa = res.q[-1].copy()
            if back_base > 0.0:
                qb = qa.copy()
                qb[w.base_indices[:2]] -= back_base * np.array([np.cos(here.yaw), np.sin(here.yaw)])
                seg, reason = self._joint_path(qa, qb, 5)
                if reason:
                    continue
                path.append(seg)
                qa = qb
            target = q_ready.copy()
            target[w.base_indices] = qa[w.base_indices]
            seg, reason = self._joint_path(qa, target, cfg.retract_steps)
            if not reason:
                return np.vstack(path + [seg]), ""
        sampled = self._sampled_retract(q, q_ready)
        if sampled is not None:
            return sampled, ""
        return qs, first

    @property
    def _idle_side(self) -> str:
        return "l" if self.side == "r" else "r"

    def _tucked_idle(self, q: np.ndarray, state: State) -> tuple[np.ndarray, np.ndarray, str]:
        """The idle arm tucked (ROS's tuck, over the base: |y| < 0.33 m) for driving where the parked arm,
        turned out 0.49 m to the side, does not pass (a doorway with its door at 85 deg leaves 0.81 m): the
        tucked configuration, the collision-checked joint path to it and "" -- or ``q`` itself, no path and
        why not ("" when it is tucked already)."""
        idle = self.world.arm_indices[self._idle_side]
        q_tuck = q.copy()
        q_tuck[idle] = pr2.TUCKED_ARM[self._idle_side]
        if np.allclose(q_tuck[idle], q[idle]):
            return q, np.zeros((0, len(q))), ""
        qs, reason = self._idle_arm_path(q, q_tuck, state)
        return (q, qs, reason) if reason else (q_tuck, qs, "")

    def _idle_arm_path(self, qa: np.ndarray, qb: np.ndarray, state: State) -> tuple[np.ndarray, str]:
        """Joint path of the idle arm from ``qa`` to ``qb`` (nothing else moves), collision checked in
        ``state``: straight, else the elbow first or last (straight from parked to tucked, the idle hand
        passes through the working arm's upper arm), at most ``idle_arm_step`` rad per 0.15 s waypoint
        (the tuck turns the forearm 1.7 rad; in 1.5 s its coupling threw the simulated wrist 0.11 rad off)."""
        w = self.world
        idle = np.asarray(w.arm_indices[self._idle_side])
        w.set_state(state, robot_base=False)
        first = ""
        for moved_first in ((), (3,), (0, 1, 2, 4, 5, 6)):  # arm joint 3 is the elbow flex
            via = [qb]
            if moved_first:
                mid = qa.copy()
                mid[idle[list(moved_first)]] = qb[idle[list(moved_first)]]
                via = [mid, qb]
            parts, q_from, why = [], qa, ""
            for q_to in via:
                steps = _joint_steps(q_from, q_to, self.config.idle_arm_step, at_least=self.config.retract_steps)
                part, why = self._joint_path(q_from, q_to, steps, eased=True)
                if why:
                    break
                parts.append(part)
                q_from = q_to
            if not why:
                return np.vstack(parts), ""
            first = first or why
        return np.zeros((0, len(qa))), first

    def _folded(self, q: np.ndarray) -> np.ndarray:
        """``q`` with the active arm in its carry configuration (base, torso and the other arm kept)."""
        arm = self.world.arm_indices[self.side]
        out = q.copy()
        out[arm] = self.world.q_nominal[arm]
        return out

    def _clear_articulated(self, q: np.ndarray, after: State, obj: str, articulation) -> np.ndarray | None:
        """After letting go of a door, the hand off past its free edge and the arm folded, when folding
        straight from where it let go would hit the door (None when it would not, or nothing is found).

        A door pulled open toward the robot turns its handle away: the arm ends wrapped round the free edge
        and every fold swings it through the slab. As a person would, the hand slides out along the door,
        past its edge (``clear_out`` m, radially from the hinge), comes round toward the base
        (``clear_round`` m), the base backs off (``clear_back_offs``), and then the arm folds."""
        w, kin, cfg = self.world, self.kin, self.config
        q_fold = self._folded(q)
        w.set_state(after, robot_base=False)
        if not self._joint_path(q, q_fold, cfg.retract_steps)[1]:
            return None
        X0 = w.tool_pose(self.side, q)
        p0 = X0.translation()
        pivot = after.pose(obj).multiply(np.asarray(articulation.pivot, float))
        radial = p0[:2] - pivot[:2]
        if np.linalg.norm(radial) < 1e-3:
            return None
        radial /= np.linalg.norm(radial)
        toward = q[w.base_indices[:2]] - p0[:2]
        round_ = np.array([-radial[1], radial[0]])
        round_ = round_ if round_ @ toward > 0 else -round_
        here = BasePose.from_array(q[w.base_indices])
        heading = np.array([np.cos(here.yaw), np.sin(here.yaw)])
        for side in cfg.clear_round:
            path, qa = [], q.copy()
            for shift in (cfg.clear_out * radial, cfg.clear_out * radial + side * round_):
                X_via = RigidTransform(X0.rotation(), p0 + np.append(shift, 0.0))
                # the configuration nearest the one before (the hand slides, the arm keeps its shape): a global
                # answer on another branch would swing the arm through the slab on the way there
                q_via, dp, da = kin.converge(qa, X_via, iters=40)
                if dp > 1e-3 or da > np.deg2rad(1.0) or not kin.in_limits(q_via) or kin.collision_reason(q_via):
                    sol = kin.solve(X_via, base=here, torso=float(q[w.torso_index]), q_seed=qa, restarts=1,
                                    rng=np.random.default_rng(0))
                    if not sol.success:
                        break
                    q_via = sol.q
                q_via = q_via.copy()
                q_via[w.base_indices] = q[w.base_indices]
                seg, why = self._joint_path(qa, q_via, _joint_steps(qa, q_via, 0.02, at_least=5),
                                            eased=True)
                if why:
                    break
                path.append(seg)
                qa = q_via
            else:
                for back in cfg.clear_back_offs:
                    qb = qa.copy()
                    qb[w.base_indices[:2]] -= back * heading
                    moves = [self._joint_path(qa, qb, max(5, int(np.ceil(back / 0.01))), eased=True)] if back else []
                    target = q_fold.copy()
                    target[w.base_indices] = qb[w.base_indices]
                    steps = _joint_steps(qb, target, 0.02, at_least=cfg.retract_steps)
                    moves.append(self._joint_path(qb, target, steps, eased=True))
                    if not any(why for _, why in moves):
                        return np.vstack(path + [m for m, _ in moves])
        return None

    def _sampled_retract(self, q: np.ndarray, q_ready: np.ndarray) -> np.ndarray | None:
        """A sampled path (RRT-Connect) to the carry configuration: the way out for an arm wrapped round
        what it let go of (a door's free edge), when no guided retract is free. First the arm alone, then
        arm and base together, to the carry configuration where the base stands or ``rrt_back_off``
        behind it. None when none is found."""
        w, cfg = self.world, self.config
        arm = w.arm_indices[self.side]
        base = w.base_indices
        # continuous joints have no limits: sample them within a turn of where they are
        lower = np.maximum(w.q_lower[arm], np.minimum(q[arm], q_ready[arm]) - np.pi)
        upper = np.minimum(w.q_upper[arm], np.maximum(q[arm], q_ready[arm]) + np.pi)
        yaw = float(q[base[2]])
        reach = np.array([cfg.rrt_base_range, cfg.rrt_base_range, cfg.rrt_yaw_range])
        both = np.concatenate([base, arm])
        attempts = [(arm, q_ready, lower, upper, cfg.rrt_arm_iterations)]
        for back in (0.0, cfg.rrt_back_off):  # the base may move on the way, and end where it was or behind
            goal = q_ready.copy()
            goal[base] = q[base]
            goal[base[:2]] -= back * np.array([np.cos(yaw), np.sin(yaw)])
            attempts.append((both, goal, np.concatenate([q[base] - reach, lower]),
                             np.concatenate([q[base] + reach, upper]), cfg.rrt.max_iterations))
        for idx, goal, lo, hi, iterations in attempts:
            full = q.copy()

            def is_free(v: np.ndarray, idx=idx, full=full) -> bool:
                full[idx] = v
                return not self.kin.collision_reason(full)

            if not is_free(goal[idx]):
                continue
            res = rrt_connect(is_free, q[idx], goal[idx], lo, hi, np.random.default_rng(0),
                              replace(cfg.rrt, max_iterations=iterations))
            self.counts.note(self.counts.sampled_retract, "found" if res.path is not None else "failed")
            if res.path is not None:
                moves = densify(res.path, 0.05)
                qs = np.repeat(q[None], len(moves), axis=0)
                qs[:, idx] = moves
                return qs
        return None

    def _track_with_contact_window(self, X, bases, torso, q0, obj, *, at_end: bool):
        """Track, letting the gripper touch its own object near the grasp (reach end / release start).

        If the free part of a reach cannot be tracked (a joint limit or a local minimum of the tracking IK),
        the arm instead moves in joint space to an IK solution at the start of the final approach (every
        interpolated configuration collision checked), and the final approach is tracked as learned.
        """
        res = self._track_window(X, bases, torso, q0, obj, at_end=at_end)
        if res.all_feasible or not at_end:
            return res
        n = len(X)
        split = n - max(1, int(round(self.config.contact_fraction * n)))
        if res.first_failure >= split:
            return res  # the final approach itself fails: nothing to gain
        kin = self.kin
        pre = kin.solve(X[split], base=bases[split], torso=torso, q_seed=q0, rng=np.random.default_rng(1),
                        restarts=2)
        if not pre.success:
            return res
        steps = max(2, split)
        qs = q0[None] + np.linspace(0, 1, steps + 1)[1:, None] * (pre.q - q0)[None]
        for qi in qs:
            if kin.collision_reason(qi):
                return res
        final = kin.track(X[split:], bases[split:], torso, pre.q, ignore_collisions_with=(obj,))
        final.q = np.vstack([qs, final.q])
        final.feasible = np.concatenate([np.ones(len(qs), bool), final.feasible])
        final.reasons = [""] * len(qs) + final.reasons
        return final

    def _track_window(self, X, bases, torso, q0, obj, *, at_end: bool):
        n = len(X)
        k = max(1, int(round(self.config.contact_fraction * n)))
        split = n - k if at_end else k
        free_tol = {"position_tol": self.config.free_position_tol, "angle_tol": self.config.free_angle_tol}
        first = self.kin.track(X[:split], bases[:split], torso, q0,
                               ignore_collisions_with=() if at_end else (obj,), **(free_tol if at_end else {}))
        if not first.all_feasible or split == n:
            return first
        q_mid = first.q[-1] if split > 0 else q0
        second = self.kin.track(X[split:], bases[split:], torso, q_mid,
                                ignore_collisions_with=(obj,) if at_end else (), **({} if at_end else free_tol))
        return _joined(first, second)

    def _track_carry(self, X, bases, torso, q0, carried: Carried, *, exact: bool = False):
        """Carry loosely on the learned path in the middle, exactly over the last 20 % (the placing); a door
        (``exact``) is held on its arc all the way: off the arc the gripper would pull against the hinge."""
        if exact:
            return self._track_relaxed(X, bases, torso, q0, carried, {})
        return self._clear_in_transit(self._track_carry_free(X, bases, torso, q0, carried), carried)

    def _clear_in_transit(self, res, carried: Carried):
        """Between lifting off and setting down (the middle 80 % of a carry) the object must not touch anything
        at all: a resting-contact allowance there lets a lid slide across the box rim in planning, which the
        simulator's compliant contact turns into tens of newtons pushing the arm off its path. A path that
        grazes (closer than ``transit_clearance``) fails here, and the caller's higher carries (``carry_lifts``)
        get their turn. Straight above where it was lifted from or is set down (within ``vertical_tol``
        horizontally) the object may come nearer: a box lowered into a box passes its walls by millimetres."""
        w = self.world
        n = len(res.q)
        margin = self.config.transit_clearance

        def object_at(q):
            w.set_robot_positions(q)
            return self.kin.tool.CalcPoseInWorld(w.plant_context) @ carried.X_GO

        ends = [object_at(res.q[0]).translation()[:2], object_at(res.q[-1]).translation()[:2]]
        for i in range(int(0.1 * n), int(0.9 * n)):
            if not res.feasible[i]:
                break
            X = object_at(res.q[i])
            if min(np.linalg.norm(X.translation()[:2] - e) for e in ends) < self.config.vertical_tol:
                continue
            w.set_object_pose(carried.name, X)
            d, what = w.object_clearance(carried.name, margin)
            if d < margin:
                res.feasible[i:] = False
                res.reasons[i] = f"carried {carried.name} grazes {what} ({1e3 * d:.1f} mm)"
                for k in range(i + 1, n):
                    res.reasons[k] = "not reached"
                break
        return res

    def _track_carry_free(self, X, bases, torso, q0, carried: Carried):
        n = len(X)
        split = int(round(0.8 * n))
        loose = {"position_tol": self.config.free_position_tol, "angle_tol": self.config.free_angle_tol}
        first = self._track_relaxed(X[:split], bases[:split], torso, q0, carried, loose)
        if not first.all_feasible or split == n:
            return first
        q_mid = first.q[-1] if split > 0 else q0
        second = self._track_relaxed(X[split:], bases[split:], torso, q_mid, carried, {})
        return _joined(first, second)

    def _track_relaxed(self, X, bases, torso, q0, carried: Carried, tol: dict):
        """Track while carrying; a forgiven shallow touch of the carried object does not end the tracking."""
        start, q = 0, q0
        parts = []
        while True:
            res = self._relax_carried(self.kin.track(X[start:], bases[start:], torso, q, carried=carried, **tol),
                                      X[start:], carried)
            k = res.first_failure
            if k > 0 and res.reasons[k] == "not reached":  # waypoint k-1 was forgiven: carry on from it
                res.q, res.feasible, res.reasons = res.q[:k], res.feasible[:k], res.reasons[:k]
                parts.append(res)
                start, q = start + k, res.q[-1]
                continue
            parts.append(res)
            break
        out = parts[0]
        if len(parts) > 1:
            out.q = np.vstack([p.q for p in parts])
            out.feasible = np.concatenate([p.feasible for p in parts])
            out.reasons = [r for p in parts for r in p.reasons]
        return out

    def _relax_carried(self, res, X, carried: Carried):
        """Forgive carried-object touches shallower than ``carried_tolerance`` (resting contact as it is set down)."""
        w = self.world
        tol = self.config.carried_tolerance
        for i, ok in enumerate(res.feasible):
            if ok or not res.reasons[i].startswith("collision"):
                continue
            w.set_robot_positions(res.q[i])
            w.set_object_pose(carried.name, self.kin.tool.CalcPoseInWorld(w.plant_context) @ carried.X_GO)
            with w.carrying(carried.name, self.side):
                robot_bad = w.robot_contacts()
                obj_bad = w.object_contacts([carried.name], tolerance=tol)
            if not robot_bad and not obj_bad:
                res.feasible[i] = True
                res.reasons[i] = ""
        return res


def _same_place(X_a: RigidTransform, X_b: RigidTransform, tol: float = 0.005, angle: float = 0.05) -> bool:
    d = np.linalg.norm(X_a.translation() - X_b.translation())
    return bool(d <= tol and rotation_angle((X_a.rotation().inverse() @ X_b.rotation()).matrix()) <= angle)


def _accel_limited_times(q: np.ndarray, times: np.ndarray, a_max: np.ndarray, passes: int = 3) -> np.ndarray:
    """Waypoint times stretched so no joint's velocity changes between consecutive pieces by more than
    ``a_max`` x the piece's duration: a forward pass stretches a piece faster than the one before it, a
    backward pass one faster than the one after. The speed limits alone let an arm at its elbow stop go
    from 0.5 to 1.6 rad/s in one 50 ms piece, and the simulated arm fell 0.1 rad behind. Times only grow,
    so every speed limit still holds."""
    dq = np.diff(q, axis=0)
    dt = np.diff(times)
    a = np.where(np.isfinite(a_max) & (a_max > 0), a_max, np.inf)
    finite = np.isfinite(a)
    if not finite.any():
        return np.asarray(times, float)
    dq, a = dq[:, finite], a[finite]
    for _ in range(passes):
        for i, j in [(i, i - 1) for i in range(1, len(dt))] + [(i, i + 1) for i in range(len(dt) - 2, -1, -1)]:
            v_n = dq[j] / dt[j]
            d = np.abs(dq[i])
            # |dq_i / dt_i - v_n| <= a dt_i: the smallest dt_i, on the same heading and on a reversal
            same = np.sign(dq[i]) * np.sign(v_n) >= 0
            u = np.abs(v_n)
            need = np.where(same, -u, u) + np.sqrt(u * u + 4.0 * a * d)
            dt[i] = max(dt[i], float(np.max(need / (2.0 * a))))
    return np.concatenate([[times[0]], times[0] + np.cumsum(dt)])


def _joint_steps(qa: np.ndarray, qb: np.ndarray, per_step: float, *, at_least: int = 1) -> int:
    """Waypoints for a joint-space move from ``qa`` to ``qb`` with no joint moving more than ``per_step``
    (rad or m) between two of them, and at least ``at_least``."""
    return max(at_least, int(np.ceil(np.max(np.abs(qb - qa)) / per_step)))


def _smoothstep(x):
    """3x^2 - 2x^3 of ``x`` clipped to [0, 1]: starts and ends with zero slope."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _interpolated(X_a: RigidTransform, X_b: RigidTransform, a: float) -> RigidTransform:
    """The pose ``a`` of the way from ``X_a`` to ``X_b`` (straight line, same orientation as ``X_b``)."""
    return RigidTransform(X_b.rotation(), (1.0 - a) * X_a.translation() + a * X_b.translation())


def _joined(*parts: TrackResult) -> TrackResult:
    """Consecutive tracked segments as one result (empty segments add nothing)."""
    parts = tuple(p for p in parts if len(p.q))
    return TrackResult(np.vstack([p.q for p in parts]), np.concatenate([p.feasible for p in parts]),
                       [r for p in parts for r in p.reasons])


def _lifted(X: list[RigidTransform], height: float) -> list[RigidTransform]:
    """The same carry path raised by ``height`` in the middle: smooth ramps over the first and last 30 %."""
    n = len(X)
    s = np.linspace(0.0, 1.0, n)
    bump = height * _smoothstep(np.minimum(s, 1.0 - s) / 0.3)  # starts and ends with zero slope
    return [RigidTransform(Xi.rotation(), Xi.translation() + [0.0, 0.0, b]) for Xi, b in zip(X, bump, strict=True)]


def _retreat(X_grasp: RigidTransform, dt: float, back: float = 0.12, up: float = 0.08, n: int = 30
             ) -> list[RigidTransform]:
    """Back out along the tool's approach axis, then rise: the release when the learned retreat collides."""
    p0 = X_grasp.translation()
    x = X_grasp.rotation().matrix()[:, 0]
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    w = _smoothstep(s)
    a = np.clip(2.0 * w, 0.0, 1.0)
    b = np.clip(2.0 * w - 1.0, 0.0, 1.0)
    return [RigidTransform(X_grasp.rotation(), p0 - back * ai * x + [0.0, 0.0, up * bi]) for ai, bi in zip(a, b, strict=True)]


def _placing_path(X_from: RigidTransform, X_to: RigidTransform, dt: float, speed: float = 0.1,
                  arc: float = 0.08) -> list[RigidTransform]:
    """From ``X_from`` to ``X_to`` at about ``speed`` m/s, the orientation turned along the geodesic: up by
    ``arc`` m over the first 30 %, across by 70 %, then straight down onto the place. Coming in sideways at
    the final height dragged a cereal box's bottom edge over the rim of the bowl it was to stand beside."""
    p0, p1 = X_from.translation(), X_to.translation()
    n = max(10, int(np.ceil((np.linalg.norm(p1 - p0) + 2.0 * arc) / (speed * dt))))
    R = Rotation.from_matrix(np.stack([X_from.rotation().matrix(), X_to.rotation().matrix()]))
    slerp = Slerp([0.0, 1.0], R)
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    a = _smoothstep(s / 0.7)  # across while up
    rise = arc * np.where(s <= 0.7, _smoothstep(s / 0.3), 1.0 - _smoothstep((s - 0.7) / 0.3))
    Rs = slerp(a).as_matrix()
    return [RigidTransform(RotationMatrix(Ri), (1 - ai) * p0 + ai * p1 + [0.0, 0.0, ri])
            for Ri, ai, ri in zip(Rs, a, rise, strict=True)]


def _withdraw(X_grasp: RigidTransform, back: float, rise: float, step: float = 0.005) -> list[RigidTransform]:
    """Up by ``rise``, then straight back ``back`` along the tool's approach (x) axis, orientation held."""
    p0 = X_grasp.translation()
    x = X_grasp.rotation().matrix()[:, 0]
    n_up = max(2, int(np.ceil(rise / 0.002)))
    n_back = max(2, int(np.ceil(back / step)))
    s_up = np.linspace(0.0, 1.0, n_up + 1)[1:]
    s_back = np.linspace(0.0, 1.0, n_back + 1)[1:]
    s_back = _smoothstep(s_back)
    up = [p0 + [0.0, 0.0, rise * a] for a in s_up]
    out = [p0 + [0.0, 0.0, rise] - back * a * x for a in s_back]
    return [RigidTransform(X_grasp.rotation(), p) for p in up + out]


def _backing_bases(X: list[RigidTransform], here: BasePose) -> list[BasePose]:
    """The base translated with the hand's horizontal motion from ``here`` (heading held): the arm keeps
    its shape where it cannot reach back by itself (a box pulled off a shelf, a hand leaving a far place)."""
    p0 = X[0].translation()
    return [BasePose(here.x + Xi.translation()[0] - p0[0], here.y + Xi.translation()[1] - p0[1], here.yaw)
            for Xi in X]


def _heading(X: RigidTransform) -> float:
    """Heading of a tool pose in the floor plane: of its x (approach) axis, or of its y axis if x is vertical."""
    R = X.rotation().matrix()
    axis = R[:, 0] if np.hypot(R[0, 0], R[1, 0]) > 0.3 else R[:, 1]
    return float(np.arctan2(axis[1], axis[0]))


def _following_bases(X: list[RigidTransform], start: BasePose) -> list[BasePose]:
    """Base poses that keep the base where it is relative to the hand (in the floor plane) along a path:
    the arm stays folded as at the grasp and the base carries the object -- a porter's walk, for carries
    longer than the learned base motion re-anchored to the robot's own start reaches."""
    if not X:
        return []
    h0 = _heading(X[0])
    p0 = X[0].translation()
    c, s = np.cos(-h0), np.sin(-h0)
    dx, dy = start.x - p0[0], start.y - p0[1]
    off = np.array([c * dx - s * dy, s * dx + c * dy])  # base position in the hand's planar frame
    dyaw = wrap_angle(start.yaw - h0)
    out = []
    for Xi in X:
        h = _heading(Xi)
        p = Xi.translation()
        ch, sh = np.cos(h), np.sin(h)
        out.append(BasePose(p[0] + ch * off[0] - sh * off[1], p[1] + sh * off[0] + ch * off[1],
                            float(wrap_angle(h + dyaw))))
    return out


def _reanchored_bases(base: np.ndarray, start: BasePose) -> list[BasePose]:
    """A learned base path (x, y, yaw rows; first row its start) moved rigidly to begin at ``start``."""
    b0 = base[0]
    dyaw = start.yaw - b0[2]
    c, s = np.cos(dyaw), np.sin(dyaw)
    out = []
    for b in base[1:]:
        dx, dy = b[0] - b0[0], b[1] - b0[1]
        out.append(BasePose(start.x + c * dx - s * dy, start.y + s * dx + c * dy, float(wrap_angle(b[2] + dyaw))))
    return out


def _turned_toward(R_from: RotationMatrix, R_to: RotationMatrix, a: float) -> RotationMatrix:
    """``R_from`` turned the share ``a`` of the way to ``R_to`` (about their relative rotation's axis)."""
    dR = RotationMatrix(R_from.matrix().T @ R_to.matrix()).ToAngleAxis()
    return R_from @ RotationMatrix(type(dR)(a * dR.angle(), dR.axis()))


def _straight_initial_retreat(X: list[RigidTransform], X_release: RigidTransform, back: float
                              ) -> list[RigidTransform]:
    """The release's first quarter straight back out along the approach axis (``back`` m) with the
    release orientation; the rest is the learned retreat's own motion from there (its positions moved to
    start where the straight part ends, its orientation blended in by half-way). Open fingers still round
    a lid's handle drag it along with any sideways part of the learned retreat: in the simulator a lid so
    released slid 16 mm and turned 5 deg, and the next grasp of it pulled the arm 0.12 rad off its path."""
    n = len(X)
    if n < 8:
        return X
    R_r = X_release.rotation()
    x = R_r.matrix()[:, 0]
    p_r = X_release.translation()
    i_out, i_blend = int(0.25 * n), int(0.5 * n)
    out = [RigidTransform(R_r, p_r - _smoothstep((j + 1) / i_out) * back * x) for j in range(i_out)]
    shift = out[-1].translation() - X[i_out - 1].translation()
    for i in range(i_out, n):
        a = _smoothstep((i - i_out + 1) / (i_blend - i_out))
        out.append(RigidTransform(_turned_toward(R_r, X[i].rotation(), a), X[i].translation() + shift))
    return out


def _straight_final_approach(X: list[RigidTransform], X_grasp: RigidTransform, back: float
                             ) -> list[RigidTransform]:
    """The reach's last quarter straight in along the approach axis, with the grasp orientation.

    A parallel gripper closes on a part only if it arrives along its approach axis; the learned reach
    converges to the grasp but may arrive obliquely. Between 50 % and 75 % of the reach the learned pose is
    blended into the pre-grasp pose (``back`` m out along the approach axis), then the gripper moves in.
    """
    n = len(X)
    if n < 8:
        return X
    R_g = X_grasp.rotation()
    p_g = X_grasp.translation()
    x = R_g.matrix()[:, 0]
    pre = RigidTransform(R_g, p_g - back * x)
    i_blend, i_in = int(0.5 * n), int(0.75 * n)
    out = list(X[:i_blend])
    for i in range(i_blend, i_in):
        a = _smoothstep((i - i_blend + 1) / (i_in - i_blend))
        Xi = X[i]
        out.append(RigidTransform(_turned_toward(Xi.rotation(), R_g, a),
                                  (1 - a) * Xi.translation() + a * pre.translation()))
    m = n - i_in
    for j in range(1, m + 1):
        a = _smoothstep(j / m)
        out.append(RigidTransform(R_g, pre.translation() + a * back * x))
    return out


def _position_speed_limits(world: PlanningWorld) -> np.ndarray:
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


def _away_from(bases: list[BasePose], pivot: np.ndarray, distance: float, share: float = 0.5) -> list[BasePose]:
    """``bases`` moved radially away from ``pivot`` (x, y) by up to ``distance``, eased in over the first
    ``share`` of the path (the hand holds a handle from the first pose: the base cannot jump there)."""
    s = distance * _smoothstep(np.arange(1, len(bases) + 1) / max(1.0, share * len(bases)))
    out = []
    for b, si in zip(bases, s, strict=True):
        u = np.array([b.x, b.y]) - pivot
        u = u / max(float(np.linalg.norm(u)), 1e-9)
        out.append(BasePose(b.x + si * u[0], b.y + si * u[1], b.yaw))
    return out


def _ease_bases(start: BasePose, end: BasePose, n: int, share: float = 0.6) -> list[BasePose]:
    """``n`` base poses from ``start`` to ``end`` (smoothstep over the first ``share``, then at ``end``)."""
    s = _smoothstep(np.arange(1, n + 1) / max(1.0, share * n))
    dyaw = wrap_angle(end.yaw - start.yaw)
    return [BasePose(start.x + si * (end.x - start.x), start.y + si * (end.y - start.y),
                     float(wrap_angle(start.yaw + si * dyaw))) for si in s]
