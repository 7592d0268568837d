"""Closed-loop teach and improvise: execute, watch the world, and improvise again from wherever it now is.

The plan runs in the simulation while an ``ExecutionMonitor`` compares the observed state (tracker noise
on the simulated poses, ``execution.monitoring``) with the plan's expectation. A deviation stops the step
safely (``execution.recovery``: finish it, run it backwards, or hold), then the same learned models plan
again from the observed state and the robot's joints; a state whose Psi already matches the
demonstrations' ends the episode. Each re-plan's segment is a new simulation world continued from the
state the previous one stopped in (its welds are the new plan's grasps), recorded into the same Meshcat
animation. Disturbances drawn for the first plan strike at their times whatever plan is running.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Protocol

import numpy as np

from tai_drake.execution.disturbances import Disturbance, Disturber
from tai_drake.execution.monitoring import (
    Deviation,
    ExecutionMonitor,
    MonitorTolerances,
    Observer,
    StepWindow,
    plan_needs,
    step_windows,
)
from tai_drake.execution.plan_conversion import continuous_columns, execution_plan_from
from tai_drake.execution.plan_run import PlanRun
from tai_drake.execution.recovery import (
    PATH_STRIDE,
    Recovery,
    choose_recovery,
    continued,
    hold_plan,
    undo_plan,
)
from tai_drake.execution.run_watch import CONTACT_GRACE_S, HELD_GRACE_S, RunWatch
from tai_drake.execution.simulate import ExecutionResult, Measured, check_world_fits, measure
from tai_drake.execution.trajectory import ExecutionPlan
from tai_drake.planning.plan import Plan
from tai_drake.planning.plan_repair import RepairStep, steps_to_redo
from tai_drake.poses import wrap_angle
from tai_drake.scenario import Scenario
from tai_drake.state import State
from tai_drake.world.ik_results import Carried
from tai_drake.world.kinematics import Kinematics
from tai_drake.world.planning_world import PlanningWorld
from tai_drake.world.simulation_world import SimulationWorld, build_simulation

OBSERVATION_STREAM = 11  # the tracker noise's random stream, apart from the planning and disturbance ones
REPLAN_STREAM = 13
MAX_REPLANS = 3
REPLAN_OUTCOMES = ("new plan", "plan kept", "intention met", "no plan", "stop failed")


@dataclass(frozen=True)
class Replan:
    """One re-plan: what deviated, how the step was stopped, the state planned from, and what came of it."""

    deviation: Deviation
    recovery: Recovery | None  # None: the plan went on (outcome "plan kept")
    t: float  # s of simulated time the planning started at
    observed: State
    outcome: str  # REPLAN_OUTCOMES
    planning_s: float = 0.0
    steps: tuple[str, ...] = ()
    intention_match: float = 0.0  # Psi of the observed state, as a share of the demonstrations'
    q_robot: tuple[float, ...] = ()  # the robot's joints planned from (robot-instance layout)
    redo: tuple[RepairStep, ...] = ()  # the old plan's steps offered for repair
    method: str = ""  # how the new plan was found: "repair" (the old plan's steps again) or "search"

    def to_dict(self) -> dict[str, Any]:
        from tai_drake.planning.plan import state_to_json

        return {"deviation": self.deviation.to_dict(),
                "recovery": None if self.recovery is None else self.recovery.to_dict(), "t": round(self.t, 3),
                "outcome": self.outcome, "planning_s": round(self.planning_s, 3), "steps": list(self.steps),
                "intention_match": round(self.intention_match, 4), "observed": state_to_json(self.observed),
                "q_robot": [float(v) for v in self.q_robot], "method": self.method,
                "redo": [r.to_dict() for r in self.redo]}


@dataclass
class ClosedLoopRun:
    """A closed-loop execution: the measured outcome, every re-plan, and each plan as it was run."""

    execution: ExecutionResult
    replans: list[Replan] = field(default_factory=list)
    plans: list[Plan] = field(default_factory=list)  # the re-plans' plans, in order
    segments: list[ExecutionPlan] = field(default_factory=list)  # every segment run, recoveries included

    @property
    def replanned(self) -> int:
        """How many re-plans gave a new plan to execute."""
        return sum(r.outcome == "new plan" for r in self.replans)

    def summary(self) -> str:
        """"re-planned 1 time (small_box moved 12 cm at t=42 s)", the deviations the plan lived with, and
        how a loop that stopped planning ended; or that nothing deviated."""
        if not self.replans:
            return "nothing deviated from the plan"
        n = self.replanned
        made = [r.deviation.summary() for r in self.replans if r.outcome == "new plan"]
        text = f"re-planned {n} time{'s' if n != 1 else ''}" + (f" ({'; '.join(made)})" if made else "")
        kept = [r.deviation.summary() for r in self.replans if r.outcome == "plan kept"]
        if kept:
            text += f"; kept the plan after {'; '.join(kept)}"
        ended = [r for r in self.replans if r.outcome in ("intention met", "no plan", "stop failed")]
        if ended:
            text += f"; then {ended[-1].outcome} after {ended[-1].deviation.summary()}"
        return text

    def record(self) -> dict[str, Any]:
        """What result.json and the evaluation rows keep of the closed loop."""
        return {"replanned": self.replanned, "replans": [r.to_dict() for r in self.replans],
                "segments": len(self.segments), "summary": self.summary()}


class Replanner(Protocol):
    """How the loop plans again: its ``k``-th re-plan's plan from an observed state and the robot's joints,
    first by repairing the old plan's steps ``redo``; it also judges whether a state meets the intention,
    and names the objects whose goals a repair keeps in the world frame (``steps_to_redo``)."""

    world_goals: frozenset[str]

    def plan(self, observed: State, q_robot: np.ndarray, k: int, redo: Sequence[RepairStep] = ()) -> Plan: ...

    def is_complete(self, state: State) -> bool: ...

    def intention_match(self, state: State) -> float: ...


def execute_closed_loop(scenario: Scenario, world: PlanningWorld, plan: Plan, replanner: Replanner, *, seed: int, disturbances: Sequence[Disturbance] = (),
                        meshcat=None, progress: Callable[[float, float], None] | None = None,
                        realtime: bool = False, tolerances: MonitorTolerances | None = None,
                        max_replans: int = MAX_REPLANS,
                        status: Callable[[str], None] | None = None) -> ClosedLoopRun:
    """Execute ``plan`` closed loop, planning again with ``replanner`` after each deviation (at most
    ``max_replans`` times; then the last plan runs open loop). The observation noise is drawn from
    ``default_rng([seed, OBSERVATION_STREAM])``."""
    loop = _Loop(scenario, world, replanner, seed, disturbances, meshcat, progress, realtime,
                 tolerances or MonitorTolerances(), max_replans, status or (lambda _m: None))
    return loop.run(plan)


class _Loop:
    def __init__(self, scenario, world, replanner, seed, disturbances, meshcat, progress, realtime,
                 tolerances, max_replans, status):
        self.scenario, self.world, self.replanner = scenario, world, replanner
        self.meshcat, self.progress, self.realtime, self.tol = meshcat, progress, realtime, tolerances
        self.max_replans, self.status, self.disturbances = max_replans, status, list(disturbances)
        movable = list(scenario.movable_objects)
        self.observer = Observer(movable, np.random.default_rng([seed, OBSERVATION_STREAM]))
        self.movable, self.continuous = movable, continuous_columns(world)
        self.replans: list[Replan] = []
        self.plans: list[Plan] = []
        self.segments: list[ExecutionPlan] = []
        self.diverged, self.reason = False, ""
        self.kinematics: dict[str, Kinematics] = {}

    # ------------------------------------------------------------------ the loop

    def run(self, plan: Plan) -> ClosedLoopRun:
        exec_plan = execution_plan_from(plan, self.world)
        self.start = exec_plan.start_state
        sim = self._world_for(exec_plan)
        context = sim.new_context(exec_plan.trajectory.value(exec_plan.trajectory.start_time), self.start)
        context.SetTime(exec_plan.trajectory.start_time)
        self.watch = RunWatch(sim, exec_plan, CONTACT_GRACE_S, HELD_GRACE_S)
        self.disturber = Disturber(sim, exec_plan, self.disturbances, self.world) if self.disturbances else None
        t0, wall0 = context.get_time(), time.perf_counter()
        self.expected = exec_plan.expected_final
        if sim.visualizer is not None:
            sim.visualizer.StartRecording(set_transforms_while_recording=self.realtime)
        try:
            sim, context = self._execute(plan, exec_plan, sim, context)
        finally:
            if sim.visualizer is not None:
                sim.visualizer.StopRecording()
                sim.visualizer.PublishRecording()
        d = self.disturber
        measured = Measured(self.diverged, self.reason, context.get_time() - t0, time.perf_counter() - wall0,
                            () if d is None else tuple(d.applied), () if d is None else tuple(d.missed_grasps))
        result = measure(self.scenario, sim, context, self.watch, self.start, self.expected, measured)
        return ClosedLoopRun(result, self.replans, self.plans, self.segments)

    def _execute(self, plan: Plan, exec_plan: ExecutionPlan, sim: SimulationWorld, context):
        """Run plans until one ends without a deviation, a run diverges, or the loop stops re-planning."""
        while True:
            windows = step_windows(plan, exec_plan.trajectory.start_time)
            monitor = ExecutionMonitor(windows, self.movable, self.tol)
            run = self._run(sim, exec_plan, context)
            end = self._watch(run, monitor, exec_plan, sim, context)
            if end.diverged:
                self.diverged, self.reason = True, end.reason
                return sim, context
            if end.observed is None:  # the plan ran to its end: improvise on if it fell short of the intention
                if self._stops() >= self.max_replans or not windows:
                    return sim, context
                observed = self._estimate(sim, context)
                if self.replanner.is_complete(observed):
                    return sim, context
                deviation = Deviation("unfinished", windows[-1].object, end.t, windows[-1].index, 0.0, 0.0)
                nxt = self._replan(deviation, Recovery("hold", windows[-1].index, "the plan is over"), sim, context,
                                   plan, len(plan.steps))
                if nxt is None:
                    return sim, context
                plan, exec_plan = nxt
                sim, context = self._continue(sim, context, exec_plan)
                continue
            deviation: Deviation = end.observed
            w = monitor.window_at(deviation.t)
            observed = self._estimate(sim, context)
            clear = partial(self._clear_of, exec_plan, windows, observed=observed)
            recovery = choose_recovery(deviation, w, observed, clear)
            self.status(f"{deviation.summary()}: {recovery.kind} step {w.index + 1} ({recovery.why})")
            sim, context = self._recover(recovery, run, exec_plan, w, sim, context)
            if self.diverged:  # the safe stop itself failed: recorded, and the run ends there
                self.replans.append(Replan(deviation, recovery, context.get_time(), observed, "stop failed", 0.0,
                                           (), self.replanner.intention_match(observed)))
                return sim, context
            first = w.index + 1 if recovery.kind == "finish" else w.index
            nxt = self._replan(deviation, recovery, sim, context, plan, first)
            if nxt is None:
                return sim, context
            plan, exec_plan = nxt
            sim, context = self._continue(sim, context, exec_plan)

    def _watch(self, run: PlanRun, monitor: ExecutionMonitor, exec_plan: ExecutionPlan, sim: SimulationWorld,
               context):
        """Advance ``run`` to its end, going on past deviations the plan can live with; returns where it
        stopped (a deviation that needs a new plan, a divergence, or the end)."""
        while True:
            watching = self._stops() < self.max_replans
            end = run.advance(observe=self._observer(sim, monitor) if watching else None,
                              observe_period=self.tol.period_s, progress=self.progress)
            if end.diverged or end.observed is None:
                return end
            d: Deviation = end.observed
            observed = self._estimate(sim, context)
            if not self._plan_holds(d, monitor.windows, exec_plan, observed):
                return end
            monitor.accept(d.object, observed.pose(d.object))
            if self.expected is not None:  # the outcome is measured against where the object now belongs
                self.expected = self.expected.with_object(d.object, observed.pose(d.object))
            self.replans.append(Replan(d, None, d.t, observed, "plan kept", 0.0, (),
                                       self.replanner.intention_match(observed)))
            self.status(f"{d.summary()}: the plan still holds, going on")

    def _stops(self) -> int:
        """How many times the loop stopped a plan to plan again."""
        return sum(r.recovery is not None for r in self.replans)

    def _plan_holds(self, d: Deviation, windows: Sequence[StepWindow], exec_plan: ExecutionPlan,
                    observed: State) -> bool:
        """Whether the plan can go on as it is: nothing left of it handles the moved object or places
        relative to it (a goal beside the bowl moves with the bowl), its final state with the object where
        it is now still meets the intention, and its path keeps clear of it."""
        if d.kind == "grasp_lost":
            return False
        if plan_needs(windows, d.object, d.t):
            return False
        final = windows[-1].after.with_object(d.object, observed.pose(d.object))
        if not self.replanner.is_complete(final):
            return False
        return self._clear_of(exec_plan, windows, d.t, windows[-1].t_end, d.object, observed=observed)

    def _clear_of(self, exec_plan: ExecutionPlan, windows: Sequence[StepWindow], t_from: float, t_to: float,
                  name: str, *, observed: State) -> bool:
        """The plan's knots between ``t_from`` and ``t_to`` (every ``PATH_STRIDE``-th, each with what the
        robot then holds), checked in the planning world against object ``name`` where it is observed."""
        traj = exec_plan.trajectory
        self.world.set_state(observed, robot_base=False)
        for w in windows:
            lo, hi = max(t_from, w.t_start), min(t_to, w.t_end)
            if hi < lo:
                continue
            ts = traj.times[(traj.times >= lo) & (traj.times <= hi)][::PATH_STRIDE]
            kin = self._kinematics(w.side)
            for t, q in zip(ts, traj.sample(ts), strict=True):
                held = w.object if w.holds(t) and w.object != name else None
                carried = Carried(held, w.X_GO) if held is not None else None
                ignore = [n for n in self.scenario.object_names if n not in (name, held)]
                c = kin.deepest_collision(q, carried, ignore)
                if c is not None and name in (c.a, c.b):
                    return False
        return True

    def _kinematics(self, side: str) -> Kinematics:
        if side not in self.kinematics:
            self.kinematics[side] = Kinematics(self.world, side)
        return self.kinematics[side]

    def _observe(self, sim: SimulationWorld, context) -> State:
        """One tracker frame of the scene now (what the monitor checks every period)."""
        return self.observer.observe(sim.state(context), context.get_time(), sim.hinge_axes(context))

    def _estimate(self, sim: SimulationWorld, context) -> State:
        """The scene as the robot standing still sees it over a second of frames (what it plans from)."""
        return self.observer.estimate(sim.state(context), context.get_time(), sim.hinge_axes(context))

    def _run(self, sim: SimulationWorld, exec_plan: ExecutionPlan, context) -> PlanRun:
        check_world_fits(sim, exec_plan)
        self.segments.append(exec_plan)
        self.watch.rebind(sim, exec_plan)
        if self.disturber is not None:
            self.disturber.rebind(sim, exec_plan)
        return PlanRun(sim, exec_plan, context, self.watch, settle_s=self.scenario.simulation.settle_time_s,
                       check_interval=self.scenario.simulation.monitor_period_s, disturber=self.disturber,
                       realtime=self.realtime)

    def _observer(self, sim: SimulationWorld, monitor: ExecutionMonitor):
        def observe(context, t: float) -> Deviation | None:
            return monitor.check(self._observe(sim, context), {s: sim.tool_pose(context, s) for s in ("r", "l")}, t)
        return observe

    # ------------------------------------------------------------------ stopping a step

    def _recover(self, recovery: Recovery, run: PlanRun, exec_plan: ExecutionPlan, w: StepWindow,
                 sim: SimulationWorld, context):
        """Carry out ``recovery``; returns the world and context the robot stands still in."""
        t, q = context.get_time(), sim.robot_positions(context)
        held = next(iter(sim.held(context)), None)
        if recovery.kind == "finish":
            end = run.advance(w.t_end, progress=self.progress)
            if end.diverged:
                self.diverged, self.reason = True, end.reason
            t, q, held = context.get_time(), sim.robot_positions(context), next(iter(sim.held(context)), None)
            stop = hold_plan(exec_plan, t, q, held, w)
        elif recovery.kind == "undo":
            q_cmd = exec_plan.trajectory.value(t)
            stop = undo_plan(exec_plan, w, t, q_cmd, held if held == w.object else None)
        else:
            stop = hold_plan(exec_plan, t, q, held, w)
        if self.diverged:
            return sim, context
        sim, context = self._continue(sim, context, stop)
        end = self._run(sim, stop, context).advance(progress=self.progress)
        if end.diverged:
            self.diverged, self.reason = True, end.reason
        return sim, context

    # ------------------------------------------------------------------ planning again

    def _replan(self, deviation: Deviation, recovery: Recovery, sim: SimulationWorld, context, old: Plan,
                first: int):
        """Plan from the state observed now, first by repairing ``old``'s steps from ``first`` on (and any
        earlier one undone since); the next plan and its execution plan, or None to stop."""
        t = context.get_time()
        observed = self._estimate(sim, context)
        q = sim.robot_positions(context)
        q_plan = q.copy()
        q_plan[self.continuous] = wrap_angle(q_plan[self.continuous])
        wall = time.perf_counter()
        match = self.replanner.intention_match(observed)
        if self.replanner.is_complete(observed):
            self.replans.append(Replan(deviation, recovery, t, observed, "intention met", 0.0, (), match,
                                       tuple(q_plan)))
            self.status("the observed state already meets the intention")
            return None
        redo = steps_to_redo(old.steps, first, observed, self.tol.position_m, self.tol.angle_deg,
                             self.replanner.world_goals)
        plan = self.replanner.plan(observed, q_plan, len(self.replans), redo)
        planning_s = time.perf_counter() - wall
        steps = tuple(f"{s.action}/{s.template}" for s in plan.steps)
        outcome = "new plan" if plan.steps else "no plan"
        method = "repair" if plan.stats.get("repaired") else "search"
        self.replans.append(Replan(deviation, recovery, t, observed, outcome, planning_s, steps, match,
                                   tuple(q_plan), tuple(redo), method))
        how = " (the old plan's steps, repaired)" if method == "repair" else ""
        self.status(f"re-planned in {planning_s:.1f} s{how}: " + (", ".join(steps) or "no plan"))
        if not plan.steps:
            return None
        self.plans.append(plan)
        exec_plan = continued(execution_plan_from(plan, self.world), t, q, self.continuous)
        self.expected = exec_plan.expected_final
        return plan, exec_plan

    # ------------------------------------------------------------------ worlds

    def _world_for(self, exec_plan: ExecutionPlan) -> SimulationWorld:
        return build_simulation(self.scenario, exec_plan.start_state, exec_plan.grasps, meshcat=self.meshcat)

    def _continue(self, sim: SimulationWorld, context, exec_plan: ExecutionPlan):
        """A world for ``exec_plan``'s grasps, in the state ``context`` holds (recording into the same
        Meshcat animation)."""
        nxt = self._world_for(exec_plan)
        ctx = nxt.context_from(sim, context)
        if nxt.visualizer is not None:
            nxt.visualizer.StartRecording(set_transforms_while_recording=self.realtime)
        return nxt, ctx
