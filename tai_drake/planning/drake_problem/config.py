"""The knobs of the Drake task problem, grouped by the job that reads them (documented defaults)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tai_drake.planning.base_path import BaseMotionConfig
from tai_drake.planning.goal_refinement import GoalRefinement
from tai_drake.planning.joint_rrt import RrtConfig


@dataclass(frozen=True)
class GoalConfig:
    """Sampling goals and sharpening them (``goals``)."""

    goal_samples: int = 30  # S: relative poses drawn per goal expansion
    # sampled goals are sharpened (Psi climbed, settled) when the search first selects one, not all at once
    lazy_goals: bool = True
    settle_range: float = 0.08  # m: a sampled goal is settled onto a support within this height of it
    refinement: GoalRefinement = GoalRefinement()  # sampled goals climb Psi (``goal_refinement``)
    arc_turn: float = 0.2  # rad: a door's goal climbs Psi along its arc within ~11 deg of the sampled angle


@dataclass(frozen=True)
class CheckConfig:
    """The lazy goal check (``goal_check``)."""

    object_tolerance: float = 3e-3  # m: object-object penetration still counted as resting contact
    check_drive: bool = True  # the grasp base can be driven to from the start (2-D A*)
    # a place within this distance (m) and angle (rad) of one found unreachable, with every other object
    # where it was, is unreachable too without asking IK again: a failing place check tries every base
    # seed, and near repeats of a failure are common. 0 turns it off.
    place_failure_radius: float = 0.02
    place_failure_angle: float = float(np.deg2rad(10.0))


@dataclass(frozen=True)
class ToleranceConfig:
    """How closely tool paths are tracked, and which touches are forgiven (``tracking``)."""

    # m: carried object vs scenery forgiven while carrying; more lets an object be set down pressed into
    # what it rests on in planning, which the simulator then refuses
    carried_tolerance: float = 2e-3
    contact_fraction: float = 0.5  # share of reach end / release start where touching the object is the grasp
    # Away from the object (first part of a reach, end of a retreat) the gripper only has to stay near the
    # learned path; near the grasp it must be on it. Collisions are always checked on the actual joints.
    free_position_tol: float = 0.02
    free_angle_tol: float = float(np.deg2rad(6.0))
    approach_distance: float = 0.08  # m: the last part of a reach comes straight in along the tool's x axis


@dataclass(frozen=True)
class CarryConfig:
    """Carrying the object and the carry's fall-backs (``carry``, ``carry_fallbacks``)."""

    carry_lifts: tuple[float, ...] = (0.0, 0.05, 0.10)  # m: extra height mid-carry tried when the path collides
    # m the carried object keeps from everything in transit (the middle 80 % of a carry): a grazing
    # contact in planning becomes a drag in the simulator
    transit_clearance: float = 0.008
    vertical_tol: float = 0.015  # m: a carried object this near (horizontally) its start or goal is lifted or lowered
    max_stretch: float = 4.0  # a generated carry longer than this x the demonstrated one has a flipped reference
    # m: a base the swinging door would hit backs off its hinge by one of these while the hand pulls
    door_step_backs: tuple[float, ...] = (0.04, 0.08, 0.12)
    withdraw_distances: tuple[float, ...] = (0.15, 0.25, 0.35)  # m the hand backs out with the object first
    withdraw_rise: float = 0.012  # m lifted off the support before sliding out
    # before driving with a withdrawn object: hand raised by one of these (m) and drawn in to this far ahead
    stow_rises: tuple[float, ...] = (0.15, 0.08, 0.25)
    stow_reach: float = 0.45  # m ahead of the base centre
    # driving with a held object: slower turns and accelerations than a free drive (an arm holding an object
    # out front is thrown off its path by a fast turn), a clearance between the object and the furniture
    # (each check then costs a distance query, so the search gives up sooner) and a smaller one for the base
    carry_drive: BaseMotionConfig = BaseMotionConfig(max_speed=0.3, max_yaw_rate=0.5, max_accel=0.25,
                                                     max_yaw_accel=0.5, carried_clearance=0.02,
                                                     base_clearance=0.02, max_expansions=5000)
    place_above: float = 0.1  # m: a direct place comes straight down from this high over the place


@dataclass(frozen=True)
class StandConfig:
    """Base poses to drive to and stand at (``stands``)."""

    pre_grasp_backoffs: tuple[float, ...] = (0.3, 0.15, 0.5, 0.0)  # m behind the grasp base the drive ends
    # driving with the object to a base that reaches the place: besides the one IK finds first, bases that
    # face the place from this many headings around it, this far off (m), the nearest few (this many) tried
    place_ring_headings: int = 8
    place_ring_distance: float = 0.7
    place_ring_tries: int = 2
    # m the body and upper arm of a stand keep from everything, where one of the first so many collision-free
    # candidates does: the learned hand motion from a stand must not sweep the upper arm into an open door
    stand_clearance: float = 0.03
    stand_clearance_checks: int = 24


@dataclass(frozen=True)
class ReleaseConfig:
    """Letting go and clearing a door let go of (``release``, ``arm_posture``)."""

    release_dwell: float = 0.5  # s the hand holds still after letting go, before the retreat
    # a door let go of: the hand slides past its edge (m), round toward the base (m), the base backs off (m)
    clear_out: float = 0.2
    clear_round: tuple[float, ...] = (0.15, 0.0, 0.3)
    clear_back_offs: tuple[float, ...] = (0.0, 0.2, 0.3, 0.4)


@dataclass(frozen=True)
class ArmConfig:
    """Retracting the working arm and moving the idle one (``arm_posture``)."""

    retract_steps: int = 10
    idle_arm_step: float = 0.05  # rad per 0.15 s waypoint when the idle arm tucks to pass a doorway, or parks
    parked_drive_expansions: int = 3000  # A* budget of a drive with the idle arm parked (then tucked: the default)
    # when no guided retract is free: RRT-Connect (``joint_rrt``) for the arm alone (this many tree steps),
    # then for arm and base within these ranges (m, rad) to the carry configuration this far behind (m)
    rrt: RrtConfig = RrtConfig(max_iterations=2000)
    rrt_arm_iterations: int = 500
    rrt_base_range: float = 0.4
    rrt_yaw_range: float = 0.6
    rrt_back_off: float = 0.25


@dataclass(frozen=True)
class TimingConfig:
    """Spacing and timing of the waypoints (``step_builder``)."""

    dt: float = 0.05  # s between generated waypoints
    drive_dt: float = 0.1  # s between base-path waypoints
    speed_fraction: float = 0.5  # waypoints are timed so no joint exceeds this share of its URDF speed limit
    # rad/m: a joint step between waypoints longer than this is cut into eased pieces this long; a large
    # step executed as one interpolated step lags far behind in the simulator
    max_waypoint_jump: float = 0.5
    jump_piece: float = 0.05
    accel_per_speed: float = 1.0  # 1/s: each joint's acceleration limit is this x its (scaled) speed limit


@dataclass(frozen=True)
class ProblemConfig:
    """Knobs of the geometric checks and the realisation, one group per job."""

    action_cost: float = 0.02  # constant cost per action (Psi is in [0, 1])
    # complete plan: Psi(s_T) >= this x the demonstrations' own median Psi, and each moved object's part too
    complete_fraction: float = 0.5
    # learned: the skill's base and hand motion; stand: the base where IK reaches the grasp, the learned hand
    # motion; direct: that base, a joint-space move to a pre-grasp and a straight approach (reach only)
    strategies: tuple[str, ...] = ("learned", "stand", "direct")
    ik: str = "closed_form"  # the IK solver behind every query (``Kinematics``: "closed_form" or "drake")
    # tool paths tracked waypoint by waypoint ("newton") or solved whole in closed form ("closed_form")
    tracking: str = "newton"
    goals: GoalConfig = field(default_factory=GoalConfig)
    checks: CheckConfig = field(default_factory=CheckConfig)
    tolerances: ToleranceConfig = field(default_factory=ToleranceConfig)
    carry: CarryConfig = field(default_factory=CarryConfig)
    stands: StandConfig = field(default_factory=StandConfig)
    release: ReleaseConfig = field(default_factory=ReleaseConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
