"""The semantic checks a scenario's schema cannot express: names, references, files, ranges. Each bad
value raises one ScenarioError naming the file and the field."""

import math

from tai_drake.relations import RELATIONS
from tai_drake.scenario.error import ScenarioError
from tai_drake.scenario.model_urls import resolve_model_url
from tai_drake.scenario.schema import (
    ADAPTATION_SOLVERS,
    REALISATION_STRATEGIES,
    AdaptationSpec,
    InitialStateSpec,
    PoseSpec,
    RobotStateSpec,
    Scenario,
    SimulationSpec,
)

TORSO_RANGE = (0.0, 0.31)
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
    validate_directives(s)
    _validate_objects(s)
    validate_initial_state(s.initial_state, s.object_names, "initial_state", s.source)
    _validate_sampling(s)
    _validate_success(s)
    _validate_teacher(s)
    _validate_planner(s)
    validate_adaptation(s.learning.adaptation, s.source)
    validate_simulation(s.simulation, s.source)


def _validate_objects(s: Scenario) -> None:
    f = s.source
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


def _validate_sampling(s: Scenario) -> None:
    f, names = s.source, s.object_names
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


def _validate_success(s: Scenario) -> None:
    """Each relation of a registered kind, checked by its registry entry (``tai_drake.relations``)."""
    for i, rel in enumerate(s.success):
        field = f"success[{i}]"
        if rel.kind not in RELATIONS:
            raise ScenarioError(s.source, f"{field}.kind",
                                f"unknown relation {rel.kind!r} (known: {', '.join(RELATIONS)})")
        problem = RELATIONS[rel.kind].problem(rel, s.object_names)
        if problem:
            raise ScenarioError(s.source, f"{field}.{problem[0]}", problem[1])


def _validate_teacher(s: Scenario) -> None:
    f, names = s.source, s.object_names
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


def _validate_planner(s: Scenario) -> None:
    f, p = s.source, s.planner
    if p.iterations < 1:
        raise ScenarioError(f, "planner.iterations", "must be at least 1")
    if p.replan_iterations is not None and p.replan_iterations < 1:
        raise ScenarioError(f, "planner.replan_iterations", "must be at least 1 (or null: planner.iterations)")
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
    _validate_planner_sections(f, p)


def _positive(f: str, field: str, value: float | None, *, zero: bool = False) -> None:
    if value is not None and not (math.isfinite(value) and (value >= 0 if zero else value > 0)):
        raise ScenarioError(f, field, f"must be {'at least 0' if zero else 'positive'}, got {value:g}")


def _validate_planner_sections(f: str, p) -> None:
    _positive(f, "planner.search.tau0", p.search.tau0)
    _positive(f, "planner.search.tau_decay", p.search.tau_decay, zero=True)
    _positive(f, "planner.search.tau_min", p.search.tau_min)
    c = p.goals.complete_fraction
    if c is not None and not (math.isfinite(c) and 0 < c <= 1):
        raise ScenarioError(f, "planner.goals.complete_fraction", f"must lie in (0, 1], got {c:g}")
    _positive(f, "planner.goals.settle_range", p.goals.settle_range, zero=True)
    v = p.motion.speed_fraction
    if v is not None and not (math.isfinite(v) and 0 < v <= 1):
        raise ScenarioError(f, "planner.motion.speed_fraction", f"must lie in (0, 1] (of the URDF limits), got {v:g}")
    _positive(f, "planner.motion.release_dwell", p.motion.release_dwell, zero=True)
    st = p.motion.strategies
    if st is not None:
        unknown = [x for x in st if x not in REALISATION_STRATEGIES]
        if not st or unknown or len(set(st)) != len(st):
            raise ScenarioError(f, "planner.motion.strategies", f"must be distinct entries of "
                                f"{', '.join(REALISATION_STRATEGIES)}, got {st}")


def validate_adaptation(a: AdaptationSpec, f: str) -> None:
    """``learning.adaptation``: each set value within what the adaptation can use."""
    field = "learning.adaptation"
    _positive(f, f"{field}.node_spacing", a.node_spacing)
    for name in ("w_follow", "w_base", "w_yaw", "w_smooth_gripper", "w_smooth_base", "w_torso",
                 "footprint_margin", "deviate_position"):
        _positive(f, f"{field}.{name}", getattr(a, name), zero=True)
    for name in ("deviate_angle", "max_turn", "max_turn_reach"):
        v = getattr(a, name)
        if v is not None and not (math.isfinite(v) and 0 <= v <= math.pi):
            raise ScenarioError(f, f"{field}.{name}", f"must lie in [0, pi] (an angle in rad), got {v:g}")
    t = a.torso_nominal
    if t is not None and not (math.isfinite(t) and TORSO_RANGE[0] <= t <= TORSO_RANGE[1]):
        raise ScenarioError(f, f"{field}.torso_nominal", f"must lie in {list(TORSO_RANGE)} m, got {t:g}")
    if a.k_grasps is not None and a.k_grasps < 1:
        raise ScenarioError(f, f"{field}.k_grasps", f"must be at least 1, got {a.k_grasps}")
    if a.rounds is not None and a.rounds < 0:
        raise ScenarioError(f, f"{field}.rounds", f"must be at least 0, got {a.rounds}")
    if a.solver is not None and a.solver not in ADAPTATION_SOLVERS:
        raise ScenarioError(f, f"{field}.solver", f"must be one of {', '.join(ADAPTATION_SOLVERS)}, got {a.solver!r}")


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
