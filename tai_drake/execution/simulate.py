"""Run an ``ExecutionPlan`` in the physics simulation and measure what actually happened.

The simulator advances in short segments (``scenario.simulation.monitor_period_s``). Between segments it switches
grasp welds on at ``t_grasp`` and off at ``t_release``, records robot contacts, tracks the joint error against the
command and stops early on divergence (NaN, a simulator exception, tracking error above a threshold). After the
trajectory ends the scene settles for ``scenario.simulation.settle_time_s``. The outcome is read from the
simulated plant only: final object poses, errors against an expected state, unplanned contacts and objects
knocked over; never from the plan.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.multibody.tree import BodyIndex
from pydrake.trajectories import PiecewisePolynomial

from tai_drake.execution.disturbances import AppliedDisturbance, Disturbance, Disturber
from tai_drake.execution.trajectory import ExecutionPlan, GraspEvent
from tai_drake.poses import rotation_distance
from tai_drake.scenario import Scenario
from tai_drake.state import State
from tai_drake.world import pr2
from tai_drake.world.simulation_world import SIDES, SimulationWorld, build_simulation

FINGER_SPEED = 0.1  # m/s, the URDF velocity limit of the finger joints: the close/open ramp rate
UPRIGHT_DEG = 5.0  # an object "starts upright" when its z axis is within this of the world's
KNOCKED_OVER_DEG = 20.0


@dataclass(frozen=True)
class ObjectError:
    """Simulated final pose against the expected one."""

    name: str
    position: float  # m
    angle_deg: float


@dataclass(frozen=True)
class ContactEvent:
    """A robot body, or an object the robot holds (``"<object> (held)"``), touching something it was not meant
    to (aggregated over the run)."""

    robot_body: str
    other: str  # task object name or ``scene/<model>``
    t_first: float
    t_last: float
    max_force: float  # N
    samples: int


@dataclass(frozen=True, eq=False)
class ExecutionResult:
    """An execution measured in the simulated plant: final state, object errors, contacts, divergence."""
    final_state: State
    object_errors: dict[str, ObjectError]
    contacts: tuple[ContactEvent, ...]
    knocked_over: tuple[str, ...]
    tracking_error_max: dict[str, float]  # actuated joint name -> max |q - q_command| (rad or m)
    diverged: bool
    reason: str
    sim_time: float
    wall_time: float
    position_tol: float = 0.02
    angle_tol_deg: float = 10.0
    final_hinge_angles: dict[str, float] = field(default_factory=dict)  # door -> rad
    disturbances: tuple[AppliedDisturbance, ...] = ()
    missed_grasps: tuple[str, ...] = ()  # objects a grasp closed on nothing for (moved away by a disturbance)

    def disturbance_record(self) -> dict[str, Any]:
        """What struck the run, as the result documents and evaluation rows keep it."""
        return {"disturbances": [d.to_dict() for d in self.disturbances], "missed_grasps": list(self.missed_grasps)}

    @property
    def succeeded(self) -> bool:
        """Ran to the end, touched nothing unplanned, knocked nothing over, ended within tolerance."""
        return (not self.diverged and not self.contacts and not self.knocked_over
                and all(e.position <= self.position_tol and e.angle_deg <= self.angle_tol_deg
                        for e in self.object_errors.values()))

    @property
    def failure(self) -> str:
        """Why the execution did not succeed ("" when it did): the divergence, else what went wrong."""
        if self.succeeded:
            return ""
        if self.reason:
            return self.reason
        why = []
        if self.contacts:
            why.append("unplanned contact " + ", ".join(f"{c.robot_body} - {c.other}" for c in self.contacts))
        if self.knocked_over:
            why.append("knocked over " + ", ".join(self.knocked_over))
        off = [e for e in self.object_errors.values()
               if e.position > self.position_tol or e.angle_deg > self.angle_tol_deg]
        if off:
            why.append("off the plan " + ", ".join(f"{e.name} ({e.position * 1000:.0f} mm, {e.angle_deg:.0f} deg)"
                                                    for e in off))
        return "; ".join(why)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.wall_time if self.wall_time > 0 else math.inf

    def arm_tracking_error(self, side: str = "r") -> float:
        return max(self.tracking_error_max[j] for j in pr2.arm_joints(side))

    def summary(self) -> str:
        lines = [f"{'succeeded' if self.succeeded else 'FAILED'}: {self.failure or 'ran to the end'}; "
                 f"{self.sim_time:.2f} s simulated in {self.wall_time:.2f} s (x{self.real_time_factor:.2f})"]
        for e in self.object_errors.values():
            lines.append(f"  {e.name:14s} {e.position * 1000:6.1f} mm {e.angle_deg:5.1f} deg")
        for c in self.contacts:
            lines.append(f"  contact {c.robot_body} - {c.other} at {c.t_first:.2f}-{c.t_last:.2f} s, "
                         f"{c.max_force:.1f} N")
        if self.knocked_over:
            lines.append(f"  knocked over: {', '.join(self.knocked_over)}")
        worst = max(self.tracking_error_max, key=self.tracking_error_max.get)
        lines.append(f"  worst tracking: {worst} {self.tracking_error_max[worst]:.4f}")
        return "\n".join(lines)


# ------------------------------------------------------------------------------------------- commands


def _hold_after(pp: PiecewisePolynomial, hold: float) -> PiecewisePolynomial:
    """``pp`` followed by a constant segment, so Drake's evaluation past the end has zero velocity."""
    out = copy.copy(pp)
    end = pp.value(pp.end_time())
    out.ConcatenateInTime(PiecewisePolynomial.FirstOrderHold(
        [pp.end_time(), pp.end_time() + hold], np.hstack([end, end])))
    return out


def finger_command(plan: ExecutionPlan, world: SimulationWorld, t_end: float) -> PiecewisePolynomial:
    """Finger positions (rows r, l): the planned ones, closed onto the object from ``t_grasp`` and opened back
    at ``t_release``, ramped at the fingers' speed limit."""
    traj = plan.trajectory
    t0 = traj.start_time
    times = set(np.arange(t0, t_end, 0.05).tolist()) | set(traj.times.tolist()) | {t_end}
    events: list[tuple[GraspEvent, float]] = []
    for g, weld in zip(plan.grasps, world.welds, strict=True):
        events.append((g, weld.finger_target))
        for t in (g.t_grasp, g.t_release):
            if math.isfinite(t):
                times |= {t, t + _ramp(1.0), t + 0.5 * _ramp(1.0)}
    ts = np.unique(np.round([t for t in times if t0 <= t <= t_end], 6))
    values = np.zeros((2, len(ts)))
    for k, side in enumerate(SIDES):
        col = world.layout.gripper_indices[side][0]
        planned = traj.sample(ts)[:, col]
        mine = [(g, target) for g, target in events if g.side == side]
        for i, t in enumerate(ts):
            values[k, i] = _finger_value(t, planned[i], mine, traj, col)
    return PiecewisePolynomial.FirstOrderHold(ts, values)


def _ramp(distance: float) -> float:
    return max(0.05, abs(distance) / FINGER_SPEED)


def _finger_value(t: float, planned: float, grasps, traj, col: int) -> float:
    for g, target in grasps:
        if t < g.t_grasp:
            continue
        start = float(traj.value(g.t_grasp)[col])
        if t < g.t_release:
            s = min(1.0, (t - g.t_grasp) / _ramp(start - target))
            return start + s * (target - start)
        after = float(traj.value(g.t_release)[col])
        s = (t - g.t_release) / _ramp(after - target)
        if s < 1.0:
            return target + s * (after - target)
    return planned


# ------------------------------------------------------------------------------------------- execute


def execute(scenario: Scenario, plan: ExecutionPlan, *, meshcat: Meshcat | None = None, record: bool = True,
            realtime: bool = False, expected_final: State | None = None,
            progress: Callable[[float, float], None] | None = None, world: SimulationWorld | None = None,
            check_interval: float | None = None, max_tracking_error: float = 0.1, contact_grace: float = 0.3,
            held_grace: float = 1.0, position_tol: float = 0.02, angle_tol_deg: float = 10.0,
            disturbances: Sequence[Disturbance] = (), planning_world=None) -> ExecutionResult:
    """Simulate ``plan`` and report the outcome measured in the simulation.

    ``world``: a prebuilt ``build_simulation(scenario, plan.start_state, plan.grasps, ...)`` (it must hold the
    plan's grasps, in order); else one is built here with ``meshcat``. ``record`` records the run into the
    world's Meshcat visualizer (then ``meshcat.StaticHtml()`` replays it). ``max_tracking_error`` (rad or m,
    fingers excluded) declares divergence. Contacts between the grasping gripper and its object within
    ``contact_grace`` s of the grasp interval are planned; every other robot contact with scenery or objects
    is reported, and so is a held object touching anything but the robot more than ``held_grace`` s after
    its grasp and before its release (a box dragged along a shelf, a lid knocked against a rim; near the
    grasp and the release it rests on its support). ``progress(t, t_end)`` is called about every half second
    of simulated time. ``check_interval`` (s) overrides the scenario's monitor period. ``disturbances`` are
    applied at their times (``planning_world`` judges where a displaced object may go); with any, a grasp
    closes only on an object that is still where the plan expects it (``GRASP_CAPTURE``).
    """
    if check_interval is None:
        check_interval = scenario.simulation.monitor_period_s
    if world is None:
        world = build_simulation(scenario, plan.start_state, plan.grasps, meshcat=meshcat)
    _check_world_fits(world, plan)
    expected = expected_final if expected_final is not None else plan.expected_final
    traj = plan.trajectory
    settle = scenario.simulation.settle_time_s
    t0, t_end = traj.start_time, traj.end_time + settle
    world.set_command(_hold_after(traj.polynomial, settle + 1.0),
                      _hold_after(finger_command(plan, world, t_end), 1.0))
    context = world.new_context(traj.value(t0), plan.start_state)
    context.SetTime(t0)
    monitor = _Monitor(world, plan, contact_grace, held_grace)
    start_upright = _upright(scenario, world, plan.start_state)

    events = _grasp_events(plan)
    viz, (diverged, reason), wall0 = world.visualizer if record else None, (False, ""), time.perf_counter()
    simulator = world.simulator(context)
    simulator.set_target_realtime_rate(1.0 if realtime else 0.0)
    if viz is not None:
        viz.StartRecording(set_transforms_while_recording=realtime)
    disturber = Disturber(world, plan, disturbances, planning_world) if disturbances else None
    t, next_progress, k = t0, t0, 0
    try:  # in segments: the grasp events, the disturbances and the checks come between them
        while t < t_end - 1e-9:
            while k < len(events) and events[k][0] <= t + 1e-9:
                _switch_weld(world, context, plan, events[k], disturber)
                k += 1
            t_next = min(t + check_interval, t_end, events[k][0] if k < len(events) else math.inf,
                         disturber.next_time() if disturber is not None else math.inf)
            try:
                simulator.AdvanceTo(t_next)
            except RuntimeError as e:
                diverged, reason = True, f"simulator failed at t = {t:.3f} s: {str(e).splitlines()[0]}"
                break
            t = t_next
            if disturber is not None:
                disturber.apply_due(context, t)
            reason = monitor.check(context, t, max_tracking_error)
            if reason:
                diverged = True
                break
            if progress is not None and t >= next_progress:
                progress(t, t_end)
                next_progress = t + 0.5
    finally:
        if viz is not None:
            viz.StopRecording()
            viz.PublishRecording()
    wall = time.perf_counter() - wall0

    final = world.state(context)
    knocked = tuple(n for n in sorted(start_upright) if _tilt_deg(final.pose(n)) > KNOCKED_OVER_DEG)
    pc = world.plant_context(context)
    hinges = {n: float(j.get_angle(pc)) for n, j in world.models.hinges.items()}
    return ExecutionResult(final, _object_errors(final, expected), monitor.contact_events(), knocked,
                           monitor.tracking_max(), diverged, reason, float(t - t0), wall, position_tol,
                           angle_tol_deg, hinges, *(_disturbed(disturber)))


def _upright(scenario: Scenario, world: SimulationWorld, state: State) -> set[str]:
    return {n for n in scenario.movable_objects if n not in world.models.hinges
            and _tilt_deg(state.pose(n)) < UPRIGHT_DEG}


def _grasp_events(plan: ExecutionPlan) -> list[tuple[float, int, bool]]:
    """(time, grasp index, weld on?) of every grasp closing and opening, in time order."""
    return sorted([(g.t_grasp, i, True) for i, g in enumerate(plan.grasps)]
                  + [(g.t_release, i, False) for i, g in enumerate(plan.grasps) if math.isfinite(g.t_release)])


def _disturbed(disturber: Disturber | None) -> tuple[tuple[AppliedDisturbance, ...], tuple[str, ...]]:
    return ((), ()) if disturber is None else (tuple(disturber.applied), tuple(disturber.missed_grasps))


def _switch_weld(world: SimulationWorld, context, plan: ExecutionPlan, event: tuple[float, int, bool],
                 disturber: Disturber | None) -> None:
    """A grasp closes (weld on) or opens (off); under disturbances only on an object still in the hand."""
    _t, i, on = event
    if on and disturber is not None and not disturber.grasp_closes(context, i):
        return
    world.set_weld(context, i, on)


def _check_world_fits(world: SimulationWorld, plan: ExecutionPlan) -> None:
    n = plan.trajectory.num_positions
    if n != len(world.layout.q_global):
        raise ValueError(f"trajectory has {n} positions, the robot {len(world.layout.q_global)}")
    if len(world.welds) != len(plan.grasps) or any(
            (w.object, w.side) != (g.object, g.side) for w, g in zip(world.welds, plan.grasps, strict=True)):
        raise ValueError("the simulation world was built for other grasps than the plan's")


def _object_errors(final: State, expected: State | None) -> dict[str, ObjectError]:
    """Each expected object's position (m) and orientation (deg) error in the simulated final state."""
    errors: dict[str, ObjectError] = {}
    if expected is not None:
        for name in expected.names:
            a, b = final.pose(name), expected.pose(name)
            errors[name] = ObjectError(
                name, float(np.linalg.norm(a.translation() - b.translation())),
                float(np.degrees(rotation_distance(a.rotation().matrix(), b.rotation().matrix()))))
    return errors


def _tilt_deg(X) -> float:
    return float(np.degrees(np.arccos(np.clip(X.rotation().matrix()[2, 2], -1.0, 1.0))))


class _Monitor:
    """Per-segment checks: tracking error against the command, NaNs, and robot contacts."""

    def __init__(self, world: SimulationWorld, plan: ExecutionPlan, grace: float, held_grace: float):
        self.world = world
        self.plan = plan
        self.grace = grace
        self.held_grace = held_grace
        plant = world.plant
        lay = world.layout
        self._err = np.zeros(len(lay.act_q))
        self._finger_rows = np.array(list(lay.finger_act.values()))
        self._checked = np.ones(len(lay.act_q), bool)
        self._checked[self._finger_rows] = False
        robot = world.robot
        self._robot_bodies = {int(b) for b in plant.GetBodyIndices(robot)}
        self._gripper_bodies = {
            s: {int(plant.GetBodyByName(n, robot).index())
                for n in (f"{s}_gripper_palm_link", f"{s}_gripper_l_finger_link", f"{s}_gripper_r_finger_link")}
            for s in SIDES}
        owner_of_instance = {inst: name for name, inst in world.models.object_instances.items()}
        self._owner = {}
        for i in range(plant.num_bodies()):
            body = plant.get_body(BodyIndex(i))
            inst = body.model_instance()
            self._owner[i] = (f"pr2/{body.name()}" if i in self._robot_bodies
                              else owner_of_instance.get(inst, f"scene/{plant.GetModelInstanceName(inst)}"))
        self._events: dict[tuple[str, str], list] = {}

    def check(self, context, t: float, max_err: float) -> str:
        w = self.world
        lay = w.layout
        pc = w.plant_context(context)
        x = w.plant.GetPositionsAndVelocities(pc)
        if not np.all(np.isfinite(x)):
            return f"non-finite state at t = {t:.3f} s"
        q = w.plant.GetPositions(pc, w.robot)
        err = q[lay.act_q] - w.desired_actuated(context)
        err = np.where(lay.continuous, (err + np.pi) % (2 * np.pi) - np.pi, err)
        err = np.abs(err)
        self._err = np.maximum(self._err, err)
        worst = int(np.argmax(np.where(self._checked, err, 0.0)))
        if err[worst] > max_err:
            return f"tracking error {err[worst]:.3f} on {lay.act_names[worst]} at t = {t:.3f} s"
        self._contacts(pc, t)
        return ""

    def _allowed(self, robot_body: int, other: str, t: float) -> bool:
        for g in self.plan.grasps:
            if (g.object == other and robot_body in self._gripper_bodies[g.side]
                    and g.t_grasp - self.grace <= t <= g.t_release + self.grace):
                return True
        return False

    def _contacts(self, pc, t: float) -> None:
        plant = self.world.plant
        results = plant.get_contact_results_output_port().Eval(pc)
        pairs = []
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            pairs.append((int(info.bodyA_index()), int(info.bodyB_index()), np.linalg.norm(info.contact_force())))
        if results.num_hydroelastic_contacts():
            inspector = self.world.scene_graph.model_inspector()
            for i in range(results.num_hydroelastic_contacts()):
                info = results.hydroelastic_contact_info(i)
                s = info.contact_surface()
                a, b = (int(plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index()) for g in (s.id_M(), s.id_N()))
                pairs.append((a, b, np.linalg.norm(info.F_Ac_W().translational())))
        held = {g.object for g in self.plan.grasps
                if g.t_grasp + self.held_grace < t < g.t_release - self.held_grace}
        for a, b, force in pairs:
            ra, rb = a in self._robot_bodies, b in self._robot_bodies
            if ra and rb:
                continue  # robot self-contact
            if not (ra or rb):  # between objects and scenery: unplanned only for what the robot holds
                name_a, name_b = self._owner[a], self._owner[b]
                if name_a == name_b or not ({name_a, name_b} & held):
                    continue
                obj, other_name = (name_a, name_b) if name_a in held else (name_b, name_a)
                key = (f"{obj} (held)", other_name)
            else:
                robot_body, other = (a, b) if ra else (b, a)
                other_name = self._owner[other]
                if self._allowed(robot_body, other_name, t):
                    continue
                key = (self._owner[robot_body], other_name)
            ev = self._events.setdefault(key, [t, t, 0.0, 0])
            ev[1] = t
            ev[2] = max(ev[2], float(force))
            ev[3] += 1

    def contact_events(self) -> tuple[ContactEvent, ...]:
        return tuple(ContactEvent(k[0], k[1], v[0], v[1], v[2], v[3]) for k, v in sorted(self._events.items()))

    def tracking_max(self) -> dict[str, float]:
        return {n: float(e) for n, e in zip(self.world.layout.act_names, self._err, strict=True)}

