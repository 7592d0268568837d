"""The scenario schema: a tree of dataclasses that ``pydrake.common.yaml.yaml_load_typed`` fills in."""

# No "from __future__ import annotations": Drake's yaml_load_typed needs real (not string) field types.

import dataclasses as dc
import glob
import math
import typing
from pathlib import Path

from pydrake.math import RigidTransform
from pydrake.multibody.parsing import ModelDirective
from pydrake.multibody.plant import MultibodyPlantConfig

from tai_drake.poses import from_xyz_rpy_deg
from tai_drake.state import BasePose, State


@dc.dataclass
class PoseSpec:
    """A pose as written in scenario files: position in metres, roll-pitch-yaw in degrees."""

    xyz: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])

    def transform(self) -> RigidTransform:
        return from_xyz_rpy_deg(self.xyz, self.rpy)


@dc.dataclass
class HingeSpec:
    """How a door hangs in the *simulation* world. The planner never sees it: it treats the door as a 6-DoF pose."""

    parent: str = ""  # the task object (or directive model) that carries the door
    frame: str = "door_hinge"  # frame of the parent where the door's frame sits when closed
    lower_deg: float = 0.0
    upper_deg: float = 120.0
    damping: float = 2.0


@dc.dataclass
class ObjectSpec:
    """A task object: one rigid body whose pose is part of the state."""

    name: str = ""
    model: str = ""  # package:// URL (or a path relative to the scenario file) of a one-body SDFormat model
    fixed: bool = False  # furniture: welded where the initial state puts it, never moved by an action
    hinge: HingeSpec | None = None
    # "z": the body looks the same turned about its own z axis (a bowl): its heading is not part of the task
    symmetry: str = ""


@dc.dataclass
class RobotStateSpec:
    """The robot in a state file: base ``[x (m), y (m), yaw (deg)]`` and torso height (m)."""
    base: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])  # x (m), y (m), yaw (deg)
    torso: float = 0.15  # torso lift (m), 0 ... 0.31


@dc.dataclass
class InitialStateSpec:
    """A start state as written in YAML: the robot and per object ``{xyz, rpy}``."""
    robot: RobotStateSpec = dc.field(default_factory=RobotStateSpec)
    objects: dict[str, PoseSpec] = dc.field(default_factory=dict)


@dc.dataclass
class RangeSpec:
    """Ranges a start state is drawn from. Either absolute ``x``/``y``/``yaw_deg`` intervals, or ``follow``:
    keep the pose relative to another object (a lid on its box)."""

    x: list[float] = dc.field(default_factory=list)
    y: list[float] = dc.field(default_factory=list)
    yaw_deg: list[float] = dc.field(default_factory=list)
    follow: str = ""


@dc.dataclass
class SamplingSpec:
    """Ranges that new start states are drawn from (the evaluation's new settings)."""
    robot: RangeSpec = dc.field(default_factory=RangeSpec)
    objects: dict[str, RangeSpec] = dc.field(default_factory=dict)
    max_attempts: int = 200


@dc.dataclass
class DemonstrationsSpec:
    """Globs (relative to the scenario file) of demonstration files. ``task`` demonstrations give the final
    states for Psi; ``actions`` demonstrations give the actions (default: the task ones, as in Task 1)."""

    task: list[str] = dc.field(default_factory=list)
    actions: list[str] = dc.field(default_factory=list)


@dc.dataclass
class RelationSpec:
    """One checkable relation of the teacher's true intention: ``kind`` names an entry of the registry in
    ``tai_drake.relations`` (inside, beside, near, resting_on, rotated), which says what it means, which of
    these fields it reads and how they are checked.
    """

    kind: str = ""
    object: str = ""
    reference: str = ""
    min_distance: float = 0.0
    max_distance: float = math.inf
    min_angle_deg: float = 0.0
    tolerance: float = 0.02


@dc.dataclass
class TeacherActionSpec:
    """How the simulated teacher moves one object: the goal is ``reference``'s pose times one of ``modes``
    (chosen at random), jittered. ``reference: self`` moves relative to the object's own start pose
    (a door opening); the teacher then follows the hinge arc given in ``objects[...].hinge``."""

    object: str = ""
    reference: str = ""
    modes: list[PoseSpec] = dc.field(default_factory=list)
    jitter_xyz: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    jitter_yaw_deg: float = 0.0
    grasp: str = "top"  # the human's hand approach: top, side, handle


@dc.dataclass
class TeacherSpec:
    """The simulated human teacher (demonstration generator). Learner and planner never read it."""

    actions: list[TeacherActionSpec] = dc.field(default_factory=list)
    orders: list[list[str]] = dc.field(default_factory=list)  # allowed action orders; [] = the list order
    separate_actions: bool = False  # record each action separately from the final-state demonstrations (Task 2)
    start_robot_distance: float = 1.2


REALISATION_STRATEGIES = ("learned", "stand", "direct")


@dc.dataclass
class SearchSpec:
    """``planner.search``: how the tree search explores (``SearchConfig``). Unset (null): the search's default.
    The Boltzmann temperature at a node visited N times is ``max(tau_min, tau0 / (1 + tau_decay N))``."""
    tau0: float | None = None
    tau_decay: float | None = None
    tau_min: float | None = None
    repeat_actions: bool | None = None  # may an action move the object the previous action moved?


@dc.dataclass
class GoalsSpec:
    """``planner.goals``: when a plan counts as complete and how sampled goals are judged (``ProblemConfig``).
    Unset (null): the planner's default."""
    # complete: Psi at least this share of the demonstrations' own median Psi, for the whole and each object
    complete_fraction: float | None = None
    settle_range: float | None = None  # m: a sampled goal this near above a support is set down on it
    lazy_goals: bool | None = None  # check goals when selected (the paper's lazy check) rather than when sampled


@dc.dataclass
class MotionSpec:
    """``planner.motion``: how the robot's plan moves (``ProblemConfig``). Unset (null): the planner's default."""
    speed_fraction: float | None = None  # share of each joint's URDF speed limit a plan may use
    release_dwell: float | None = None  # s the hand holds still after letting go, before it retreats
    # realisation strategies tried in turn: "learned" (the motion models), "stand" (a base stand for the
    # whole step), "direct" (a straight reach and place)
    strategies: list[str] | None = None


@dc.dataclass
class PlannerSpec:
    """The search's budgets and knobs for this task (``SearchConfig``, ``ProblemConfig``)."""
    iterations: int = 300
    # a closed-loop re-plan's search iterations per round (None: ``iterations``). A re-plan starts from a
    # world the plan had mostly solved, so its tree rarely needs the first plan's budget
    replan_iterations: int | None = None
    # retrieval attempts (recommend + realise the best path): after ``retrieve_attempts`` a proven prefix
    # that completes the task is taken; after ``retrieve_attempts_max`` the best proven prefix (SearchConfig)
    retrieve_attempts: int = 15
    retrieve_attempts_max: int = 40
    # an explicit wall-clock cap on the whole planning in s (None: none). With a cap the plan depends on
    # the machine's speed; without one it is a function of the seed alone.
    time_budget_s: float | None = None
    seed: int = 0
    action_cost: float = 0.02
    goal_samples: int = 30
    arm: str = "r"
    max_depth: int = 6
    # rounds of more search on the same tree while the retrieved plan is incomplete (SearchConfig)
    regrow_rounds: int = 1
    # inverse kinematics: "closed_form" (the PR2 arm's closed form, inverse reachability for the base) or
    # "drake" (InverseKinematics programs solved by SNOPT from several seeds, the reference)
    ik: str = "closed_form"
    search: SearchSpec = dc.field(default_factory=SearchSpec)
    goals: GoalsSpec = dc.field(default_factory=GoalsSpec)
    motion: MotionSpec = dc.field(default_factory=MotionSpec)


@dc.dataclass
class AdaptationSpec:
    """``learning.adaptation``: the graph optimisation that adapts the demonstrations to the PR2
    (``AdaptationConfig``). Unset (null): the learner's default. Setting any value learns another model."""
    node_spacing: float | None = None  # s between the graph's nodes
    # weights: per m^2 of gripper off the mapped hand, per m^2 / rad^2 of base off its nominal, per
    # (m/s^2)^2 s of gripper / base acceleration, per m^2 of torso off its nominal
    w_follow: float | None = None
    w_base: float | None = None
    w_yaw: float | None = None
    w_smooth_gripper: float | None = None
    w_smooth_base: float | None = None
    w_torso: float | None = None
    torso_nominal: float | None = None  # m: the torso lift an action is adapted at
    fix_torso: bool | None = None  # hold the torso at torso_nominal (false: free, w_torso toward it)
    footprint_margin: float | None = None  # m kept between the robot's base and furniture footprints
    k_grasps: int | None = None  # grasp candidates nearest to the human's whose programs are solved
    rounds: int | None = None  # re-solves after failed node checks
    repair: bool | None = None  # repair failing nodes by IK on the robot model
    deviate: bool | None = None  # a free node the repair cannot solve may deviate from the mapped hand ...
    deviate_position: float | None = None  # ... by at most this much (m, per axis) ...
    deviate_angle: float | None = None  # ... and this angle (rad)
    max_turn: float | None = None  # rad a release node may turn from the release orientation
    max_turn_reach: float | None = None  # rad a side grasp's reach node may turn from the grasp orientation
    solver: str | None = None  # "scp" (convex steps), "snopt" or "ipopt" (the full nonlinear program)


@dc.dataclass
class LearningSpec:
    """How the task is learned from its demonstrations."""
    adaptation: AdaptationSpec = dc.field(default_factory=AdaptationSpec)


ADAPTATION_SOLVERS = ("scp", "snopt", "ipopt")


@dc.dataclass
class SimulationSpec:
    """Drake's plant configuration for execution, how often the run is checked, how long objects settle."""
    plant_config: MultibodyPlantConfig = dc.field(
        default_factory=lambda: MultibodyPlantConfig(time_step=0.002, discrete_contact_approximation="sap")
    )
    settle_time_s: float = 0.5
    # how often the run is checked for tracking error and contacts (a contact shorter than this can be missed);
    # it does not change the physics: the plant steps at its time step regardless
    monitor_period_s: float = 0.01


@dc.dataclass
class Scenario:
    """One task: its world (model directives, objects), start states, demonstrations, success and budgets."""
    name: str = ""
    description: str = ""
    directives: list[ModelDirective] = dc.field(default_factory=list)
    objects: list[ObjectSpec] = dc.field(default_factory=list)
    initial_state: InitialStateSpec = dc.field(default_factory=InitialStateSpec)
    sampling: SamplingSpec = dc.field(default_factory=SamplingSpec)
    demonstrations: DemonstrationsSpec = dc.field(default_factory=DemonstrationsSpec)
    success: list[RelationSpec] = dc.field(default_factory=list)
    teacher: TeacherSpec = dc.field(default_factory=TeacherSpec)
    planner: PlannerSpec = dc.field(default_factory=PlannerSpec)
    learning: LearningSpec = dc.field(default_factory=LearningSpec)
    simulation: SimulationSpec = dc.field(default_factory=SimulationSpec)
    # Not part of the YAML: where the file was loaded from (relative paths resolve against it).
    source: str = dc.field(default="", metadata={"internal": True})

    # ---- derived views -------------------------------------------------------------------------

    @property
    def object_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)

    def object(self, name: str) -> ObjectSpec:
        for o in self.objects:
            if o.name == name:
                return o
        raise KeyError(name)

    @property
    def movable_objects(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects if not o.fixed)

    @property
    def directory(self) -> Path:
        return Path(self.source).resolve().parent if self.source else Path.cwd()

    def initial(self) -> State:
        return state_from_spec(self.initial_state, self.object_names)

    def demonstration_files(self, which: str = "task") -> list[Path]:
        patterns = self.demonstrations.task if which == "task" else (
            self.demonstrations.actions or self.demonstrations.task)
        files: list[Path] = []
        for pattern in patterns:
            # the directory is the scenario's own, not a pattern: "g[1]/" must not match "g1/"
            hits = sorted(glob.glob(str(Path(glob.escape(str(self.directory))) / pattern)))
            files.extend(Path(h) for h in hits)
        return files


def state_from_spec(spec: InitialStateSpec, names: typing.Iterable[str]) -> State:
    """The state an ``initial_state``-shaped spec describes (poses of ``names`` and the robot)."""
    x, y, yaw_deg = spec.robot.base
    objects = {n: spec.objects[n].transform() for n in names}
    return State(objects, BasePose(float(x), float(y), math.radians(yaw_deg)), float(spec.robot.torso))

