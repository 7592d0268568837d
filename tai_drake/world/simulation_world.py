"""The simulation world: the scenario as a discrete (SAP) MultibodyPlant the PR2 drives with PD actuators.

Unlike the planning world, doors hang on revolute hinges, task objects are free bodies under gravity and
contact, and grasps are SAP weld constraints (declared before ``Finalize``, one per planned grasp, switched
on and off at run time). The robot's 22 actuators are PD controllers inside the plant (implicit in SAP, so
high gains stay stable at a 2 ms step) fed by trajectory sources:

    q_d(t), v_d(t) (robot layout) --+
                                    +--> Multiplexer --> selector matrix --> plant desired state (actuator order)
    finger_d(t), finger_v(t) -------+
    gravity feed-forward tau(t) ----------------------> plant applied generalized force

The PR2's arms are spring counterbalanced and its motors cannot hold the arm alone (the right shoulder lift needs
~39 N m against gravity at the ready pose; its URDF effort limit is 30 N m, and the plant clamps PD output there).
The counterbalance is modelled as the robot's own gravity torques along the *planned* path, applied as
generalized forces (not clamped); the PD actuators then only handle dynamics, tracking error and payloads.
This module knows nothing of plans: ``tai_drake.execution.simulate`` builds the command trajectories.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddRigidHydroelasticProperties,
    Box,
    Capsule,
    Cylinder,
    Ellipsoid,
    Meshcat,
    ProximityProperties,
    RoleAssign,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import BodyIndex, JointActuatorIndex, MultibodyConstraintId, PdControllerGains
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from tai_drake.scenario import Scenario
from tai_drake.state import BasePose, State
from tai_drake.world import pr2
from tai_drake.world.assembly import ScenarioModels, add_scenario_models

SIDES = ("r", "l")
HYDRO_MODULUS = 1e7  # Pa, hydroelastic modulus of the task objects (stiff plastic / cardboard-ish)
HYDRO_RESOLUTION = 0.01  # m, mesh resolution hint for curved compliant shapes
SQUEEZE = 0.003  # m per finger: the closing target sits this far inside the object's faces


@dataclass(frozen=True)
class PdGains:
    """Proportional (N/m or N m/rad) and derivative (N s/m or N m s/rad) gains of one PD actuator."""

    p: float
    d: float


# Chosen for ~critical damping against each joint's reflected inertia (base 255 kg, theta ~25 kg m^2, torso
# ~120 kg, shoulder ~1.5 kg m^2, wrist ~0.01 kg m^2), stiff enough that a 0.3 kg payload at arm's length bends
# the arm by ~1 mrad. SAP treats PD actuators implicitly, so these are stable at a 2 ms step.
DEFAULT_GAINS: dict[str, PdGains] = {
    "x": PdGains(2e5, 2e4),
    "y": PdGains(2e5, 2e4),
    "theta": PdGains(5e4, 5e3),
    pr2.TORSO_JOINT: PdGains(1e6, 3e4),
    "head_pan_joint": PdGains(50.0, 5.0),
    "head_tilt_joint": PdGains(200.0, 10.0),
    "shoulder_pan_joint": PdGains(3000.0, 150.0),
    "shoulder_lift_joint": PdGains(3000.0, 150.0),
    "upper_arm_roll_joint": PdGains(2000.0, 60.0),
    "elbow_flex_joint": PdGains(2000.0, 60.0),
    "forearm_roll_joint": PdGains(800.0, 15.0),
    "wrist_flex_joint": PdGains(800.0, 10.0),
    "wrist_roll_joint": PdGains(500.0, 5.0),
    "gripper_l_finger_joint": PdGains(2000.0, 30.0),
}


def gains_for(joint_name: str, gains: dict[str, PdGains] = DEFAULT_GAINS) -> PdGains:
    """Gains by full joint name, else by the side-less suffix (``r_elbow_flex_joint`` -> ``elbow_flex_joint``)."""
    if joint_name in gains:
        return gains[joint_name]
    suffix = joint_name[2:] if joint_name[:2] in ("r_", "l_") else joint_name
    if suffix in gains:
        return gains[suffix]
    raise KeyError(f"no PD gains for joint {joint_name!r}")


class GraspLike(Protocol):
    """What the world needs of a planned grasp (``tai_drake.execution.GraspEvent`` is one)."""

    object: str
    side: str
    X_GO: RigidTransform


@dataclass(frozen=True)
class Weld:
    """The weld constraint of one planned grasp: ``object`` held by the ``side`` palm, inactive until switched on."""

    object: str
    side: str
    constraint: MultibodyConstraintId
    finger_target: float  # finger position (m) that closes the pads onto the object, with a small squeeze


@dataclass(frozen=True, eq=False)
class RobotLayout:
    """Index maps between the robot-instance vectors (PlanningWorld layout), actuators and the full plant."""

    q_global: np.ndarray  # (n_robot,) plant position index of each robot-instance position
    v_global: np.ndarray  # (n_robot_v,)
    act_q: np.ndarray  # (n_act,) robot-instance position index of each actuator's joint, actuator order
    act_v: np.ndarray  # (n_act,)
    act_names: tuple[str, ...]  # joint name per actuator
    finger_act: dict[str, int]  # side -> row (actuator order) of the actuated finger
    base_indices: np.ndarray
    torso_index: int
    arm_indices: dict[str, np.ndarray]
    gripper_indices: dict[str, np.ndarray]
    continuous: np.ndarray  # (n_act,) bool: joint without position limits (compare angles wrapped)


@dataclass(frozen=True, eq=False)
class SimulationWorld:
    """A built simulation diagram and the handles ``execute`` needs. Make contexts with ``new_context``."""

    scenario: Scenario
    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    models: ScenarioModels
    layout: RobotLayout
    welds: tuple[Weld, ...]
    start_state: State
    meshcat: Meshcat | None
    visualizer: object | None  # MeshcatVisualizer when a Meshcat was given
    _q_source: TrajectorySource
    _finger_source: TrajectorySource
    _ff_source: TrajectorySource

    @property
    def robot(self):
        return self.models.robot

    @property
    def object_names(self) -> tuple[str, ...]:
        return self.scenario.object_names

    # ------------------------------------------------------------------ command

    def set_command(self, q: PiecewisePolynomial, fingers: PiecewisePolynomial) -> None:
        """Desired robot positions ``q(t)`` (robot layout; velocities are its derivative) and finger positions
        ``fingers(t)`` (rows r, l) that override the planned finger values. Both must hold still at their end:
        Drake evaluates a polynomial past its last break with the last segment's slope."""
        if q.rows() != len(self.layout.q_global) or fingers.rows() != 2:
            raise ValueError(f"command sizes {q.rows()}, {fingers.rows()}; expected {len(self.layout.q_global)}, 2")
        self._q_source.UpdateTrajectory(q)
        self._finger_source.UpdateTrajectory(fingers)
        self._ff_source.UpdateTrajectory(self._gravity_feedforward(q))

    def _gravity_feedforward(self, q: PiecewisePolynomial) -> PiecewisePolynomial:
        """Counterbalance: minus the robot's gravity generalized forces along the commanded path (20 Hz + knots)."""
        plant, lay = self.plant, self.layout
        ctx = plant.CreateDefaultContext()
        t0, t1 = q.start_time(), q.end_time()
        times = np.union1d(np.array(q.get_segment_times()), np.arange(t0, t1, 0.05))
        times = times[np.concatenate([[True], np.diff(times) > 1e-6])]  # knots from both lists can nearly coincide
        times = times[(times >= t0) & (times <= t1)]
        if len(times) < 2:
            times = np.array([t0, t0 + 1.0])
        tau = np.zeros((plant.num_velocities(), len(times)))
        for i, t in enumerate(times):
            plant.SetPositions(ctx, self.robot, q.value(t).reshape(-1))
            g = plant.CalcGravityGeneralizedForces(ctx)
            tau[lay.v_global, i] = -g[lay.v_global]
        return PiecewisePolynomial.FirstOrderHold(times, tau)

    # ------------------------------------------------------------------ contexts and state

    def new_context(self, q0: np.ndarray, start_state: State | None = None) -> Context:
        """A diagram context with the robot at rest at ``q0`` and the objects where ``start_state`` puts them."""
        plant = self.plant
        context = self.diagram.CreateDefaultContext()
        pc = plant.GetMyMutableContextFromRoot(context)
        plant.SetPositions(pc, self.robot, np.asarray(q0, float))
        plant.SetVelocities(pc, self.robot, np.zeros(plant.num_velocities(self.robot)))
        state = start_state or self.start_state
        hinged = self.models.hinges
        for o in self.scenario.objects:
            if o.fixed or o.name in hinged:
                continue
            plant.SetFreeBodyPose(pc, self.models.object_bodies[o.name], state.pose(o.name))
        for name, joint in hinged.items():  # after the carriers are placed
            X_WF = joint.frame_on_parent().CalcPoseInWorld(pc)
            R = (X_WF.inverse() @ state.pose(name)).rotation().matrix()
            angle = math.atan2(R[1, 0], R[0, 0])
            joint.set_angle(pc, float(np.clip(angle, joint.position_lower_limit(), joint.position_upper_limit())))
        for w in self.welds:
            plant.SetConstraintActiveStatus(pc, w.constraint, False)
        return context

    def context_from(self, other: SimulationWorld, other_context: Context) -> Context:
        """A context of this world in the state ``other_context`` holds in ``other``, a world of the same
        scenario (built for other grasps): positions, velocities and time carry over, every weld is off."""
        context = self.diagram.CreateDefaultContext()
        x = other.plant.GetPositionsAndVelocities(other.plant_context(other_context))
        self.plant.SetPositionsAndVelocities(self.plant_context(context), x)
        for w in self.welds:
            self.plant.SetConstraintActiveStatus(self.plant_context(context), w.constraint, False)
        context.SetTime(other_context.get_time())
        return context

    def plant_context(self, context: Context) -> Context:
        return self.plant.GetMyMutableContextFromRoot(context)

    def robot_positions(self, context: Context) -> np.ndarray:
        return self.plant.GetPositions(self.plant_context(context), self.robot).copy()

    def object_pose(self, context: Context, name: str) -> RigidTransform:
        return self.plant.EvalBodyPoseInWorld(self.plant_context(context), self.models.object_bodies[name])

    def state(self, context: Context) -> State:
        """Object poses (doors as the 6-DoF poses of their bodies) and the robot's base and torso, as simulated."""
        q = self.robot_positions(context)
        objects = {n: self.object_pose(context, n) for n in self.object_names}
        return State(objects, BasePose.from_array(q[self.layout.base_indices]), float(q[self.layout.torso_index]))

    def set_object_pose(self, context: Context, name: str, X_WO: RigidTransform) -> None:
        """Put a free task object at ``X_WO``, at rest (a disturbance: someone moved it)."""
        pc, body = self.plant_context(context), self.models.object_bodies[name]
        self.plant.SetFreeBodyPose(pc, body, X_WO)
        self.plant.SetFreeBodySpatialVelocity(pc, body, SpatialVelocity(np.zeros(6)))

    def hinge_axes(self, context: Context) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each door's hinge as a line in the world: a point on it and its unit axis."""
        pc, out = self.plant_context(context), {}
        for name, joint in self.models.hinges.items():
            X_WF = joint.frame_on_parent().CalcPoseInWorld(pc)
            out[name] = (X_WF.translation().copy(), X_WF.rotation().matrix() @ joint.revolute_axis())
        return out

    def hinge_angle(self, context: Context, name: str) -> float:
        return float(self.models.hinges[name].get_angle(self.plant_context(context)))

    def set_hinge_angle(self, context: Context, name: str, angle: float) -> None:
        """Put a door at ``angle`` rad about its hinge (within its limits), at rest."""
        joint, pc = self.models.hinges[name], self.plant_context(context)
        joint.set_angle(pc, float(np.clip(angle, joint.position_lower_limit(), joint.position_upper_limit())))
        joint.set_angular_rate(pc, 0.0)

    def turn_hinge(self, context: Context, name: str, delta: float) -> None:
        """Swing a door by ``delta`` rad about its hinge (within its limits), at rest."""
        self.set_hinge_angle(context, name, self.hinge_angle(context, name) + delta)

    def weld_gap(self, context: Context, index: int, X_GO: RigidTransform) -> float:
        """How far (m) the weld ``index`` would pull its object: from where it is to ``X_GO`` in the tool frame
        of its gripper (a grasp closes on an object that is there, not on one moved away)."""
        weld = self.welds[index]
        X_target = self.tool_pose(context, weld.side) @ X_GO
        return float(np.linalg.norm(self.object_pose(context, weld.object).translation() - X_target.translation()))

    def held(self, context: Context) -> set[str]:
        """The objects a switched-on weld holds in a gripper now."""
        pc = self.plant_context(context)
        return {w.object for w in self.welds if self.plant.GetConstraintActiveStatus(pc, w.constraint)}

    def tool_pose(self, context: Context, side: str) -> RigidTransform:
        """The ``side`` gripper's tool frame in the world, as simulated."""
        return self.plant.GetFrameByName(f"{side}_gripper_tool_frame", self.robot).CalcPoseInWorld(
            self.plant_context(context))

    def set_weld(self, context: Context, index: int, active: bool) -> None:
        self.plant.SetConstraintActiveStatus(self.plant_context(context), self.welds[index].constraint, active)

    def desired_actuated(self, context: Context) -> np.ndarray:
        """The commanded positions at the context's time, actuator order (what the PD actuators track)."""
        pc = self.plant_context(context)
        x_d = self.plant.get_desired_state_input_port(self.robot).Eval(pc)
        return np.asarray(x_d[: len(self.layout.act_q)])

    def simulator(self, context: Context) -> Simulator:
        sim = Simulator(self.diagram, context)
        sim.Initialize()
        return sim


# ---------------------------------------------------------------------------------------------- build


def build_simulation(scenario: Scenario, start_state: State | None, grasps: Sequence[GraspLike], *,
                     meshcat: Meshcat | None = None, gains: dict[str, PdGains] | None = None,
                     plant_config: MultibodyPlantConfig | None = None) -> SimulationWorld:
    """A discrete SAP plant of ``scenario`` with one (inactive) weld per grasp and PD-driven robot joints.

    The robot holds still at the plant's default positions until ``SimulationWorld.set_command`` is called.
    """
    config = plant_config or scenario.simulation.plant_config
    if config.time_step <= 0:
        raise ValueError("the simulation needs a discrete plant (plant_config.time_step > 0)")
    if config.discrete_contact_approximation not in ("sap", "lagged", "similar"):
        raise ValueError("weld constraints, coupler (mimic) constraints and PD actuators need a SAP plant "
                         f"(discrete_contact_approximation sap/lagged/similar), got "
                         f"{config.discrete_contact_approximation!r}")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(config, builder)
    models = add_scenario_models(plant, scenario, hinged=True)
    _hydroelastic_contact(plant, scene_graph, models, scenario)
    robot = models.robot
    gains = gains or DEFAULT_GAINS
    for i in range(plant.num_actuators()):  # GetJointActuatorIndices(instance) is empty before Finalize
        actuator = plant.get_mutable_joint_actuator(JointActuatorIndex(i))
        if actuator.model_instance() != robot:
            continue
        g = gains_for(actuator.joint().name(), gains)
        actuator.set_controller_gains(PdControllerGains(p=g.p, d=g.d))

    welds = []
    for g in grasps:
        if g.object not in models.object_bodies:
            raise ValueError(f"grasp of unknown object {g.object!r}")
        if scenario.object(g.object).fixed:
            raise ValueError(f"grasp of fixed object {g.object!r}")
        # the tool frame is a massless link welded to the palm; weld the object to that body
        tool = plant.GetFrameByName(pr2.tool_frame(g.side), robot)
        body = models.object_bodies[g.object]
        cid = plant.AddWeldConstraint(tool.body(), tool.GetFixedPoseInBodyFrame() @ g.X_GO, body, RigidTransform())
        welds.append((g, cid))
    plant.Finalize()

    layout = _robot_layout(plant, robot)
    n_robot = len(layout.q_global)
    q_source = builder.AddSystem(TrajectorySource(_hold(np.zeros(n_robot)), output_derivative_order=1))
    finger_source = builder.AddSystem(TrajectorySource(_hold(np.zeros(2)), output_derivative_order=1))
    ff_source = builder.AddSystem(TrajectorySource(_hold(np.zeros(plant.num_velocities()))))
    mux = builder.AddSystem(Multiplexer([2 * n_robot, 4]))
    selector = builder.AddSystem(MatrixGain(_selector(layout, n_robot)))
    builder.Connect(q_source.get_output_port(), mux.get_input_port(0))
    builder.Connect(finger_source.get_output_port(), mux.get_input_port(1))
    builder.Connect(mux.get_output_port(), selector.get_input_port())
    builder.Connect(selector.get_output_port(), plant.get_desired_state_input_port(robot))
    builder.Connect(ff_source.get_output_port(), plant.get_applied_generalized_force_input_port())
    visualizer = None
    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams())
    diagram = builder.Build()
    diagram.set_name(f"simulation:{scenario.name}")

    inspector = scene_graph.model_inspector()
    weld_handles = tuple(
        Weld(g.object, g.side, cid, _finger_target(plant, inspector, models.object_bodies[g.object], g.X_GO))
        for g, cid in welds)
    world = SimulationWorld(scenario, diagram, plant, scene_graph, models, layout, weld_handles,
                            start_state or scenario.initial(), meshcat, visualizer,
                            q_source, finger_source, ff_source)
    q_default = plant.GetPositions(plant.CreateDefaultContext(), robot)
    world.set_command(_hold(q_default), _hold(q_default[[layout.gripper_indices[s][0] for s in SIDES]]))
    return world


def _hydroelastic_contact(plant: MultibodyPlant, scene_graph: SceneGraph, models: ScenarioModels,
                          scenario: Scenario) -> None:
    """Compliant hydroelastic task objects on rigid hydroelastic furniture and floor (the robot keeps point
    contact, the fallback). With point contact alone a box resting on the table touches at one point: in SAP's
    near-rigid regime it sinks ~7 mm and spins ~1 deg/s; hydroelastic patches hold it to < 0.1 mm."""
    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    robot_bodies = {int(b) for b in plant.GetBodyIndices(models.robot)}
    movable = {models.object_instances[n] for n in scenario.movable_objects}
    for i in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(i))
        if i in robot_bodies:
            continue
        for gid in plant.GetCollisionGeometriesForBody(body):
            props = ProximityProperties(inspector.GetProximityProperties(gid))
            if body.model_instance() in movable:
                AddCompliantHydroelasticProperties(HYDRO_RESOLUTION, HYDRO_MODULUS, props)
            else:
                AddRigidHydroelasticProperties(HYDRO_RESOLUTION, props)
            scene_graph.AssignRole(source, gid, props, RoleAssign.kReplace)


def _hold(x: np.ndarray) -> PiecewisePolynomial:
    x = np.asarray(x, float).reshape(-1, 1)
    return PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.hstack([x, x]))


def _robot_layout(plant: MultibodyPlant, robot) -> RobotLayout:
    nq, nv = plant.num_positions(), plant.num_velocities()
    q_global = np.asarray(plant.GetPositionsFromArray(robot, np.arange(nq, dtype=float)), int)
    v_global = np.asarray(plant.GetVelocitiesFromArray(robot, np.arange(nv, dtype=float)), int)
    q_local = {int(g): i for i, g in enumerate(q_global)}
    v_local = {int(g): i for i, g in enumerate(v_global)}
    act_q, act_v, names, continuous = [], [], [], []
    for idx in plant.GetJointActuatorIndices(robot):
        joint = plant.get_joint_actuator(idx).joint()
        act_q.append(q_local[joint.position_start()])
        act_v.append(v_local[joint.velocity_start()])
        names.append(joint.name())
        continuous.append(not np.isfinite(joint.position_lower_limits()[0]))

    def local(name: str) -> int:
        return q_local[plant.GetJointByName(name, robot).position_start()]

    finger_act = {s: names.index(pr2.gripper_joints(s)[0]) for s in SIDES}
    return RobotLayout(
        q_global, v_global, np.array(act_q), np.array(act_v), tuple(names), finger_act,
        np.array([local(j) for j in pr2.BASE_JOINTS]), local(pr2.TORSO_JOINT),
        {s: np.array([local(j) for j in pr2.arm_joints(s)]) for s in SIDES},
        {s: np.array([local(j) for j in pr2.gripper_joints(s)]) for s in SIDES},
        np.array(continuous))


def _selector(layout: RobotLayout, n_robot: int) -> np.ndarray:
    """Maps [q (robot layout); v (robot layout); fingers r, l; finger velocities r, l] to the desired state
    port's [actuated positions; actuated velocities] in actuator order, fingers taken from the override."""
    n_act = len(layout.act_q)
    S = np.zeros((2 * n_act, 2 * n_robot + 4))
    finger_rows = {row: k for k, row in enumerate(layout.finger_act[s] for s in SIDES)}
    for row in range(n_act):
        if row in finger_rows:
            k = finger_rows[row]
            S[row, 2 * n_robot + k] = 1.0
            S[n_act + row, 2 * n_robot + 2 + k] = 1.0
        else:
            S[row, layout.act_q[row]] = 1.0
            S[n_act + row, n_robot + layout.act_q[row]] = 1.0  # d/dt of q: position layout
    return S


def _shape_corners(shape) -> np.ndarray | None:
    """Corners of a primitive's bounding box in its geometry frame."""
    if isinstance(shape, Box):
        h = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
    elif isinstance(shape, Cylinder):
        h = np.array([shape.radius(), shape.radius(), 0.5 * shape.length()])
    elif isinstance(shape, Capsule):
        h = np.array([shape.radius(), shape.radius(), 0.5 * shape.length() + shape.radius()])
    elif isinstance(shape, Sphere):
        h = np.full(3, shape.radius())
    elif isinstance(shape, Ellipsoid):
        h = np.array([shape.a(), shape.b(), shape.c()])
    else:
        return None
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return signs * h


def _finger_target(plant: MultibodyPlant, inspector, body, X_GO: RigidTransform) -> float:
    """Finger position that closes the pads a little inside the object's extent along the tool's y axis, read
    from its collision geometry near the tool point (bounding boxes; 0 = fully closed if unknown)."""
    half = 0.0
    for gid in plant.GetCollisionGeometriesForBody(body):
        corners = _shape_corners(inspector.GetShape(gid))
        if corners is None or inspector.GetProximityProperties(gid) is None:
            continue
        X_GG = X_GO @ inspector.GetPoseInFrame(gid)
        p = (X_GG.rotation().matrix() @ corners.T).T + X_GG.translation()
        lo, hi = p.min(axis=0), p.max(axis=0)
        if lo[0] <= 0.02 and hi[0] >= -0.02 and lo[2] <= 0.011 and hi[2] >= -0.011 and lo[1] <= 0 <= hi[1]:
            half = max(half, min(-lo[1], hi[1]))  # the pads touch the nearer face first
    return float(np.clip(half - SQUEEZE, 0.0, pr2.GRIPPER_MAX_OPENING / 2))

