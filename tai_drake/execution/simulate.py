"""Run an ``ExecutionPlan`` in the physics simulation and measure what actually happened.

The simulator advances in short segments (``scenario.simulation.monitor_period_s``). Between segments it switches
grasp welds on at ``t_grasp`` and off at ``t_release``, records robot contacts, tracks the joint error against the
command and stops early on divergence (NaN, a simulator exception, tracking error above a threshold). After the
trajectory ends the scene settles for ``scenario.simulation.settle_time_s``. The outcome is read from the
simulated plant only: final object poses, errors against an expected state, unplanned contacts and objects
knocked over; never from the plan.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydrake.geometry import Meshcat

from tai_drake.execution.disturbances import AppliedDisturbance, Disturbance, Disturber
from tai_drake.execution.plan_run import PlanRun
from tai_drake.execution.run_watch import CONTACT_GRACE_S, HELD_GRACE_S, ContactEvent, RunWatch
from tai_drake.execution.trajectory import ExecutionPlan
from tai_drake.poses import rotation_distance
from tai_drake.scenario import Scenario
from tai_drake.state import State
from tai_drake.world import pr2
from tai_drake.world.simulation_world import SimulationWorld, build_simulation

UPRIGHT_DEG = 5.0  # an object "starts upright" when its z axis is within this of the world's
KNOCKED_OVER_DEG = 20.0


@dataclass(frozen=True)
class ObjectError:
    """Simulated final pose against the expected one."""

    name: str
    position: float  # m
    angle_deg: float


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


# ------------------------------------------------------------------------------------------- execute


def execute(scenario: Scenario, plan: ExecutionPlan, *, meshcat: Meshcat | None = None, record: bool = True,
            realtime: bool = False, expected_final: State | None = None,
            progress: Callable[[float, float], None] | None = None, world: SimulationWorld | None = None,
            check_interval: float | None = None, max_tracking_error: float = 0.1,
            contact_grace: float = CONTACT_GRACE_S, held_grace: float = HELD_GRACE_S, position_tol: float = 0.02, angle_tol_deg: float = 10.0,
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
    if world is None:
        world = build_simulation(scenario, plan.start_state, plan.grasps, meshcat=meshcat)
    check_world_fits(world, plan)
    traj = plan.trajectory
    context = world.new_context(traj.value(traj.start_time), plan.start_state)
    context.SetTime(traj.start_time)
    watch = RunWatch(world, plan, contact_grace, held_grace)
    disturber = Disturber(world, plan, disturbances, planning_world) if disturbances else None
    run = PlanRun(world, plan, context, watch, settle_s=scenario.simulation.settle_time_s,
                  check_interval=check_interval or scenario.simulation.monitor_period_s, disturber=disturber,
                  realtime=realtime)
    viz, wall0 = world.visualizer if record else None, time.perf_counter()
    if viz is not None:
        viz.StartRecording(set_transforms_while_recording=realtime)
    try:
        end = run.advance(max_tracking_error=max_tracking_error, progress=progress)
    finally:
        if viz is not None:
            viz.StopRecording()
            viz.PublishRecording()
    measured = Measured(end.diverged, end.reason, float(end.t - traj.start_time), time.perf_counter() - wall0,
                        () if disturber is None else tuple(disturber.applied),
                        () if disturber is None else tuple(disturber.missed_grasps))
    return measure(scenario, world, context, watch, plan.start_state,
                   expected_final if expected_final is not None else plan.expected_final, measured,
                   position_tol, angle_tol_deg)


@dataclass(frozen=True)
class Measured:
    """What a run itself reports (the rest ``measure`` reads from the plant): divergence, times, disturbances."""

    diverged: bool
    reason: str
    sim_time: float
    wall_time: float
    disturbances: tuple[AppliedDisturbance, ...] = ()
    missed_grasps: tuple[str, ...] = ()


def measure(scenario: Scenario, world: SimulationWorld, context, watch: RunWatch, start: State,
            expected: State | None, run: Measured, position_tol: float = 0.02,
            angle_tol_deg: float = 10.0) -> ExecutionResult:
    """The outcome read from the simulated plant at the end of a run (one plan's, or a closed loop's last)."""
    final = world.state(context)
    knocked = tuple(n for n in sorted(_upright(scenario, world, start)) if _tilt_deg(final.pose(n)) > KNOCKED_OVER_DEG)
    pc = world.plant_context(context)
    hinges = {n: float(j.get_angle(pc)) for n, j in world.models.hinges.items()}
    return ExecutionResult(final, _object_errors(final, expected), watch.contact_events(), knocked,
                           watch.tracking_max(), run.diverged, run.reason, run.sim_time, run.wall_time,
                           position_tol, angle_tol_deg, hinges, run.disturbances, run.missed_grasps)


def _upright(scenario: Scenario, world: SimulationWorld, state: State) -> set[str]:
    return {n for n in scenario.movable_objects if n not in world.models.hinges
            and _tilt_deg(state.pose(n)) < UPRIGHT_DEG}


def check_world_fits(world: SimulationWorld, plan: ExecutionPlan) -> None:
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
