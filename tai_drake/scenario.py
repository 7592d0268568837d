"""Scenario files: a typed schema loaded the Drake way, and the checks that turn bad input into one clear message.

A scenario YAML file describes one task: the robot and static scenery as Drake model directives, the task
objects, the start state, the ranges new start states are drawn from, where the demonstrations live, the
teacher's true intention (``success``, read only by evaluation and by the simulated teacher), and the
planner's knobs. The schema is a tree of dataclasses loaded with ``pydrake.common.yaml.yaml_load_typed``;
before that, the raw YAML is walked against the same dataclasses so an error can name the exact field.
"""

# No "from __future__ import annotations": Drake's yaml_load_typed needs real (not string) field types.

import dataclasses as dc
import glob
import math
import re
import types
import typing
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import ModelDirective, PackageMap
from pydrake.multibody.plant import MultibodyPlantConfig

from tai_drake.model_paths import add_tai_drake_package
from tai_drake.poses import from_xyz_rpy_deg
from tai_drake.state import BasePose, State


class ScenarioError(ValueError):
    """A user error in a scenario (or initial-state) file; the message names the file and the field."""

    def __init__(self, file: str | Path, field: str, problem: str):
        self.file = str(file)
        self.field = field
        self.problem = problem
        where = f"{self.file}: {field}: " if field else f"{self.file}: "
        super().__init__(where + problem)


# ----------------------------------------------------------------------------------------------- schema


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
    """One checkable relation of the teacher's true intention.

    kinds: ``inside`` (object's centre within ``reference``'s interior footprint and below its rim),
    ``beside`` (on the same support as ``reference``, horizontal centre distance in [min_distance, max_distance],
    no overlap), ``near`` (the same with a different reading in reports), ``resting_on`` (resting on ``reference``'s top),
    ``rotated`` (object turned about the vertical by at least ``min_angle_deg`` from its start pose).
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


@dc.dataclass
class PlannerSpec:
    """The search's budgets and knobs for this task (``SearchConfig``, ``ProblemConfig``)."""
    iterations: int = 300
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


# ------------------------------------------------------------------------------ raw-YAML field checking

KNOWN_KINDS = ("inside", "beside", "near", "resting_on", "rotated")
TORSO_RANGE = (0.0, 0.31)


class _TolerantLoader(yaml.SafeLoader):
    """Reads Drake's YAML tags (``!Rpy``, ``!AngleAxis``, ...) as plain mappings for field checking, numbers
    as YAML 1.2 (and Drake) read them (``1e300`` is a number, not a string), and refuses a key given twice
    in one mapping (YAML would keep the last silently)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first on line {seen[key] + 1})", key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


# YAML 1.1 (PyYAML) wants a dot in a float ("1.0e300"); YAML 1.2 and Drake's parser do not
_TolerantLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def _tagged(loader, suffix, node):
    if isinstance(node, yaml.MappingNode):
        return loader.construct_mapping(node, deep=True)
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=True)
    return loader.construct_scalar(node)


_TolerantLoader.add_multi_constructor("!", _tagged)


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


_DIRECTIVE_NAMES = {"name", "file", "parent", "child", "model_namespace", "base_frame"}  # strings in directives


def _check_raw(raw, tp, path: str, file: str) -> None:
    """Walk raw YAML data against a schema type; raise ScenarioError naming the first offending field."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if raw is None and type(None) in args:
            return
        inner = [a for a in args if a is not type(None)]
        _check_raw(raw, inner[0], path, file)
        return
    if dc.is_dataclass(tp):
        if not isinstance(raw, dict):
            raise ScenarioError(file, path, f"expected a mapping for {_type_name(tp)}, got {raw!r}")
        hints = typing.get_type_hints(tp)
        fields = {f.name: f for f in dc.fields(tp) if not f.metadata.get("internal")}
        for key, value in raw.items():
            sub = f"{path}.{key}" if path else str(key)
            if key not in fields:
                raise ScenarioError(file, sub, f"unknown field (known: {', '.join(fields)})")
            _check_raw(value, hints[key], sub, file)
        return
    if tp is ModelDirective or tp is MultibodyPlantConfig:
        if not isinstance(raw, dict):
            raise ScenarioError(file, path, f"expected a mapping, got {raw!r}")
        if tp is ModelDirective:
            for key, value in raw.items():
                if not isinstance(value, dict):
                    raise ScenarioError(file, f"{path}.{key}", f"expected a mapping, got {value!r:.60}")
                for name, v in value.items():
                    if name in _DIRECTIVE_NAMES and not isinstance(v, str):
                        raise ScenarioError(file, f"{path}.{key}.{name}", f"expected a string, got {v!r:.60}")
        return  # Drake's own loader checks the rest and its message is precise enough below
    if origin is list:
        if not isinstance(raw, list):
            raise ScenarioError(file, path, f"expected a list, got {raw!r}")
        for i, item in enumerate(raw):
            _check_raw(item, args[0], f"{path}[{i}]", file)
        return
    if origin is dict:
        if not isinstance(raw, dict):
            raise ScenarioError(file, path, f"expected a mapping, got {raw!r}")
        for key, value in raw.items():
            _check_raw(value, args[1], f"{path}.{key}", file)
        return
    if tp is float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise ScenarioError(file, path, f"expected a number, got {raw!r}")
        if not math.isfinite(raw) and not (raw == math.inf and path.endswith("max_distance")):
            raise ScenarioError(file, path, f"must be a finite number, got {raw!r}")
        return
    if tp is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ScenarioError(file, path, f"expected an integer, got {raw!r}")
        return
    if tp is bool:
        if not isinstance(raw, bool):
            raise ScenarioError(file, path, f"expected true or false, got {raw!r}")
        return
    if tp is str:
        if not isinstance(raw, str):
            raise ScenarioError(file, path, f"expected a string, got {raw!r}")
        return


def _read_yaml(path: Path, what: str):
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(path, "", f"{what} file not found") from None
    except IsADirectoryError:
        raise ScenarioError(path, "", f"is a directory, not a {what} file") from None
    except UnicodeDecodeError as e:
        raise ScenarioError(path, "", f"not UTF-8 text (byte 0x{e.object[e.start]:02x} at offset {e.start}); "
                            f"save the {what} file as UTF-8") from None
    except OSError as e:
        raise ScenarioError(path, "", f"cannot read {what} file ({e.strerror})") from None
    try:
        raw = yaml.load(text, Loader=_TolerantLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else ""
        raise ScenarioError(path, where, f"not valid YAML ({getattr(e, 'problem', e)})") from None
    except RecursionError:
        raise ScenarioError(path, "", "not valid YAML (nested too deeply)") from None
    return text, raw


def _package_map() -> PackageMap:
    pm = PackageMap.MakeEmpty()
    add_tai_drake_package(pm)
    return pm


def resolve_model_url(url: str, base_dir: Path, package_map: PackageMap | None = None) -> Path:
    """Absolute file path of a ``package://`` URL or a path relative to the scenario file."""
    if url.startswith("package://"):
        pm = package_map or _package_map()
        package, _, rest = url[len("package://"):].partition("/")
        if not pm.Contains(package):
            raise FileNotFoundError(f"unknown package {package!r}")
        return Path(pm.GetPath(package)) / rest
    if url.startswith("file://"):
        return Path(url[len("file://"):])
    p = Path(url)
    return p if p.is_absolute() else base_dir / p


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file; raises ScenarioError with the file and field on bad input."""
    path = Path(path)
    text, raw = _read_yaml(path, "scenario")
    if not isinstance(raw, dict):
        raise ScenarioError(path, "", "expected a mapping of scenario sections at the top level")
    _check_raw(raw, Scenario, "", str(path))
    for section in ("objects", "initial_state", "sampling", "demonstrations", "success", "planner", "directives"):
        if section not in raw:
            raise ScenarioError(path, section, "required section is missing")
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except (RuntimeError, ValueError, TypeError, AssertionError, KeyError) as e:
        raise ScenarioError(path, "", f"does not match the scenario schema ({type(e).__name__}: {e})") from None
    scenario.source = str(path)
    validate_scenario(scenario, raw)
    return scenario


MAX_DISTANCE_M = 100.0  # positions farther from the world origin than this are typos, not scenes
MAX_ANGLE_DEG = 360.0  # angles are written in degrees; one beyond a full turn is a typo (or radians x 57)


def _check_position(values, field: str, file: str) -> None:
    if any(abs(v) > MAX_DISTANCE_M for v in values):
        raise ScenarioError(file, field, f"[{', '.join(f'{v:g}' for v in values)}]: positions are in m and must lie within "
                            f"{MAX_DISTANCE_M:g} m of the origin")


def _check_angles(values, field: str, file: str) -> None:
    if any(abs(v) > MAX_ANGLE_DEG for v in values):
        raise ScenarioError(file, field, f"[{', '.join(f'{v:g}' for v in values)}]: angles are in degrees and must lie within "
                            f"[-{MAX_ANGLE_DEG:g}, {MAX_ANGLE_DEG:g}]")


def _check_pose(spec: PoseSpec, field: str, file: str) -> None:
    if len(spec.xyz) != 3:
        raise ScenarioError(file, f"{field}.xyz", f"expected 3 numbers, got {len(spec.xyz)}")
    if len(spec.rpy) != 3:
        raise ScenarioError(file, f"{field}.rpy", f"expected 3 numbers (degrees), got {len(spec.rpy)}")
    _check_position(spec.xyz, f"{field}.xyz", file)
    _check_angles(spec.rpy, f"{field}.rpy", file)


def _check_interval(values: list[float], field: str, file: str) -> None:
    if values and (len(values) != 2 or values[0] > values[1]):
        raise ScenarioError(file, field, f"expected [low, high] with low <= high, got {values}")


def validate_robot_state(robot: RobotStateSpec, field: str, file: str) -> None:
    """Check a robot spec (base triple, torso within its range), naming ``field`` of ``file`` on failure."""
    if len(robot.base) != 3:
        raise ScenarioError(file, f"{field}.base", "expected [x (m), y (m), yaw (deg)]")
    _check_position(robot.base[:2], f"{field}.base", file)
    _check_angles(robot.base[2:], f"{field}.base", file)
    if not TORSO_RANGE[0] <= robot.torso <= TORSO_RANGE[1]:
        raise ScenarioError(file, f"{field}.torso", f"must lie in {list(TORSO_RANGE)} m, got {robot.torso}")


def validate_initial_state(spec: InitialStateSpec, names: tuple[str, ...], field: str, file: str) -> None:
    """Check an initial state against the scenario's objects, naming ``field`` of ``file`` on failure."""
    validate_robot_state(spec.robot, f"{field}.robot", file)
    for name in spec.objects:
        if name not in names:
            raise ScenarioError(file, f"{field}.objects.{name}", f"unknown object (objects: {', '.join(names)})")
    for name in names:
        if name not in spec.objects:
            raise ScenarioError(file, f"{field}.objects", f"object {name!r} has no pose")
        _check_pose(spec.objects[name], f"{field}.objects.{name}", file)


DIRECTIVE_KINDS = ("add_model", "add_model_instance", "add_frame", "add_weld", "add_collision_filter_group",
                   "add_directives")


def validate_directives(s: Scenario) -> None:
    """Each directive one complete instruction, its files found: Drake's parser takes an empty or half
    directive without a word and fails later (or crashes), far from the line at fault."""
    f = s.source
    for i, d in enumerate(s.directives):
        field = f"directives[{i}]"
        kinds = [k for k in DIRECTIVE_KINDS if getattr(d, k) is not None]
        if len(kinds) != 1:
            raise ScenarioError(f, field, f"expected exactly one of {', '.join(DIRECTIVE_KINDS)}, got "
                                f"{', '.join(kinds) or 'none'}")
        kind, v = kinds[0], getattr(d, kinds[0])
        needed = {"add_model": ("name", "file"), "add_model_instance": ("name",), "add_frame": ("name",),
                  "add_weld": ("parent", "child"), "add_directives": ("file",)}.get(kind, ())
        for name in needed:
            if not getattr(v, name):
                raise ScenarioError(f, f"{field}.{kind}.{name}", "missing")
        if kind in ("add_model", "add_directives"):
            try:
                path = resolve_model_url(v.file, s.directory)
            except FileNotFoundError as e:
                raise ScenarioError(f, f"{field}.{kind}.file", f"cannot resolve {v.file!r}: {e}") from None
            if not path.is_file():
                raise ScenarioError(f, f"{field}.{kind}.file", f"model file not readable: {v.file!r} ({path})")


def validate_scenario(s: Scenario, raw: dict | None = None) -> None:
    """Semantic checks the schema cannot express: names, references, files, ranges."""
    f = s.source
    validate_directives(s)
    if not s.objects:
        raise ScenarioError(f, "objects", "at least one task object is required")
    names = s.object_names
    seen: set[str] = set()
    for i, o in enumerate(s.objects):
        if not o.name:
            raise ScenarioError(f, f"objects[{i}].name", "missing")
        if o.name in seen:
            raise ScenarioError(f, f"objects[{i}].name", f"duplicate object name {o.name!r}")
        seen.add(o.name)
        try:
            model = resolve_model_url(o.model, s.directory)
        except FileNotFoundError as e:
            raise ScenarioError(f, f"objects[{i}].model", f"cannot resolve {o.model!r}: {e}") from None
        if not o.model or not model.is_file():
            raise ScenarioError(f, f"objects[{i}].model", f"model file not readable: {o.model!r} ({model})")
        if o.hinge is not None and o.hinge.parent not in names:
            raise ScenarioError(f, f"objects[{i}].hinge.parent", f"unknown object {o.hinge.parent!r}")
        if o.symmetry not in ("", "z"):
            raise ScenarioError(f, f"objects[{i}].symmetry", f"{o.symmetry!r}: expected 'z' or nothing")
    validate_initial_state(s.initial_state, names, "initial_state", f)

    for name, rng in s.sampling.objects.items():
        field = f"sampling.objects.{name}"
        if name not in names:
            raise ScenarioError(f, field, "unknown object")
        if s.object(name).fixed:
            raise ScenarioError(f, field, "fixed objects are not resampled")
        if rng.follow and rng.follow not in names:
            raise ScenarioError(f, f"{field}.follow", f"unknown object {rng.follow!r}")
        for key in ("x", "y", "yaw_deg"):
            _check_interval(getattr(rng, key), f"{field}.{key}", f)
        _check_position(rng.x + rng.y, f"{field}", f)
        _check_angles(rng.yaw_deg, f"{field}.yaw_deg", f)
    for key in ("x", "y", "yaw_deg"):
        _check_interval(getattr(s.sampling.robot, key), f"sampling.robot.{key}", f)
    _check_position(s.sampling.robot.x + s.sampling.robot.y, "sampling.robot", f)
    _check_angles(s.sampling.robot.yaw_deg, "sampling.robot.yaw_deg", f)

    for i, rel in enumerate(s.success):
        field = f"success[{i}]"
        if rel.kind not in KNOWN_KINDS:
            raise ScenarioError(f, f"{field}.kind", f"unknown relation {rel.kind!r} (known: {', '.join(KNOWN_KINDS)})")
        if rel.object not in names:
            raise ScenarioError(f, f"{field}.object", f"unknown object {rel.object!r}")
        if rel.kind != "rotated" and rel.reference not in names:
            raise ScenarioError(f, f"{field}.reference", f"unknown object {rel.reference!r}")
    for i, act in enumerate(s.teacher.actions):
        field = f"teacher.actions[{i}]"
        if act.object not in names:
            raise ScenarioError(f, f"{field}.object", f"unknown object {act.object!r}")
        if act.reference != "self" and act.reference not in names:
            raise ScenarioError(f, f"{field}.reference", f"unknown object {act.reference!r}")
        for j, m in enumerate(act.modes):
            _check_pose(m, f"{field}.modes[{j}]", f)
    acting = {a.object for a in s.teacher.actions}
    for i, order in enumerate(s.teacher.orders):
        for name in order:
            if name not in acting:
                raise ScenarioError(f, f"teacher.orders[{i}]", f"{name!r} is not one of the teacher's actions")
    p = s.planner
    if p.iterations < 1:
        raise ScenarioError(f, "planner.iterations", "must be at least 1")
    if p.time_budget_s is not None and not (math.isfinite(p.time_budget_s) and p.time_budget_s > 0):
        raise ScenarioError(f, "planner.time_budget_s", "must be positive (or null: no wall-clock cap)")
    if p.retrieve_attempts < 1:
        raise ScenarioError(f, "planner.retrieve_attempts", "must be at least 1")
    if p.retrieve_attempts_max < p.retrieve_attempts:
        raise ScenarioError(f, "planner.retrieve_attempts_max", "must be at least planner.retrieve_attempts")
    if p.seed < 0:
        raise ScenarioError(f, "planner.seed", f"must be at least 0, got {p.seed}")
    if p.max_depth < 1:
        raise ScenarioError(f, "planner.max_depth", "must be at least 1 (the number of actions a plan may take)")
    if p.arm not in ("r", "l"):
        raise ScenarioError(f, "planner.arm", "must be 'r' or 'l'")
    if p.regrow_rounds < 0:
        raise ScenarioError(f, "planner.regrow_rounds", "must be at least 0")
    if p.ik not in ("closed_form", "drake"):
        raise ScenarioError(f, "planner.ik", f"must be 'closed_form' or 'drake', got {p.ik!r}")
    if p.goal_samples < 1:
        raise ScenarioError(f, "planner.goal_samples", "must be at least 1")
    if not 0 <= p.action_cost <= 1:  # Psi lies in [0, 1]: a dearer action is never worth taking
        raise ScenarioError(f, "planner.action_cost", f"must lie in [0, 1] (Psi's range), got {p.action_cost:g}")
    validate_simulation(s.simulation, f)


CONTACT_APPROXIMATIONS = ("", "tamsi", "sap", "similar", "lagged")


def validate_simulation(sim: SimulationSpec, f: str) -> None:
    """The plant configuration checked when the scenario loads, not when a simulation first steps."""
    cfg = sim.plant_config
    if not (math.isfinite(cfg.time_step) and cfg.time_step > 0):
        raise ScenarioError(f, "simulation.plant_config.time_step",
                            f"must be a positive step in s (the simulation is discrete), got {cfg.time_step}")
    if cfg.time_step > 0.05:
        raise ScenarioError(f, "simulation.plant_config.time_step",
                            f"{cfg.time_step} s is too coarse for contact (at most 0.05 s; the tasks use 0.002)")
    if cfg.discrete_contact_approximation not in CONTACT_APPROXIMATIONS:
        raise ScenarioError(f, "simulation.plant_config.discrete_contact_approximation",
                            f"{cfg.discrete_contact_approximation!r}: expected one of "
                            f"{', '.join(repr(a) for a in CONTACT_APPROXIMATIONS[1:])}")
    if not (math.isfinite(sim.monitor_period_s) and cfg.time_step <= sim.monitor_period_s <= 1.0):
        raise ScenarioError(f, "simulation.monitor_period_s",
                            f"must be between the time step ({cfg.time_step} s) and 1 s, got {sim.monitor_period_s}")
    if not (math.isfinite(sim.settle_time_s) and sim.settle_time_s >= 0):
        raise ScenarioError(f, "simulation.settle_time_s", f"must be >= 0 s, got {sim.settle_time_s}")


def load_initial_state(path: str | Path, scenario: Scenario) -> State:
    """An ``--initial-state`` file: the same shape as a scenario's ``initial_state`` section.

    Objects it leaves out keep the scenario's pose; fixed objects cannot be moved by it.
    """
    path = Path(path)
    _, raw = _read_yaml(path, "initial-state")
    if isinstance(raw, dict) and "initial_state" in raw and len(raw) == 1:
        raw = raw["initial_state"]
        prefix = "initial_state"
    else:
        prefix = ""
    if not isinstance(raw, dict):
        raise ScenarioError(path, prefix, "expected a mapping with 'robot' and/or 'objects'")
    _check_raw(raw, InitialStateSpec, prefix, str(path))
    try:
        spec = yaml_load_typed(schema=InitialStateSpec, data=yaml.safe_dump(raw))
    except (RuntimeError, ValueError, TypeError, AssertionError, KeyError) as e:
        raise ScenarioError(path, prefix, f"does not match the initial-state schema ({type(e).__name__}: {e})"
                            ) from None
    merged = dc.replace(scenario.initial_state, objects=dict(scenario.initial_state.objects))
    if "robot" in raw:
        merged.robot = spec.robot
    names = scenario.object_names
    join = (lambda k: f"{prefix}.{k}") if prefix else (lambda k: k)
    for name, pose in spec.objects.items():
        if name not in names:
            raise ScenarioError(path, join(f"objects.{name}"), f"unknown object (objects: {', '.join(names)})")
        if scenario.object(name).fixed:
            raise ScenarioError(path, join(f"objects.{name}"), "is fixed furniture; it cannot be moved")
        merged.objects[name] = pose
    validate_initial_state(merged, names, prefix or "initial_state", str(path))
    return state_from_spec(merged, names)
