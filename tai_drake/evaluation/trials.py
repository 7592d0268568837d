"""One evaluation trial: draw the start state, improvise, classify the final state -- and the row it leaves.

A trial is a pure function of ``(scenario, learned model, seed, index, budgets)``: workers can run trials in
any order, on any machine, and the table comes out the same up to timings (the budgets count iterations
and retrieval attempts; only an explicit ``--time-budget`` cap makes a row depend on the machine, and the
row then says which stages it cut). Exceptions inside a trial become an
``error`` row with the message, so one bad draw never ends a 50-trial run.
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from tai_drake.evaluation.sampling import draw_trial_start, planning_seed
from tai_drake.planning.plan import state_to_json
from tai_drake.state import State

OUTCOMES = ("success", "partial", "failure", "no_plan", "error")
TIMING_FIELDS = ("plan_time_s", "simulate_time_s", "trial_time_s")  # vary run to run; not part of the table
HOST_FIELDS = ("worker",)


def classify(*, feasible: bool, n_steps: int, relations: Mapping[str, bool], psi_start: float | None,
             psi_final: float | None) -> str:
    """The paper's outcome classes, judged on the final state (simulated one when executed).

    ``no_plan``: no feasible plan with at least one step. ``success``: every success relation holds.
    ``partial``: some hold and Psi improved over the start. ``failure``: anything else.
    """
    if not feasible or n_steps == 0:
        return "no_plan"
    if all(relations.values()):
        return "success"
    improved = psi_start is not None and psi_final is not None and psi_final > psi_start
    if any(relations.values()) and improved:
        return "partial"
    return "failure"


@dataclass(frozen=True)
class TrialSpec:
    """What a worker needs to run trial ``index``; everything random derives from ``(seed, index)``."""

    index: int
    seed: int
    simulate: bool = False
    iterations: int | None = None  # None: the scenario's planner.iterations
    time_budget: float | None = None  # wall-clock cap; None: the scenario's planner.time_budget_s (none)
    disturb: int = 0  # disturbances striking the simulated execution (drawn from the planning seed)
    closed_loop: bool = False  # the execution watched and re-planned after deviations

    @property
    def planning_seed(self) -> int:
        return planning_seed(self.seed, self.index)


@dataclass(frozen=True)
class TrialResult:
    """One row of the evaluation table (one line of ``trials.jsonl``)."""

    index: int
    outcome: str
    planning_seed: int
    plan: tuple[tuple[str, str], ...] = ()  # (object moved, reference) per step
    feasible: bool = False
    complete: bool = False
    psi_start: float | None = None
    psi_final_planned: float | None = None
    psi_final_simulated: float | None = None
    success_relations: dict[str, bool] = field(default_factory=dict)
    execution: dict[str, Any] | None = None  # succeeded, diverged, reason (with --simulate)
    queries: dict[str, Any] = field(default_factory=dict)
    start_state: dict[str, Any] | None = None
    final_state: dict[str, Any] | None = None
    plan_time_s: float | None = None
    simulate_time_s: float | None = None
    trial_time_s: float | None = None
    error: str | None = None
    time_cap_cut: list[str] = field(default_factory=list)  # the planning stages a --time-budget cap stopped
    worker: str = ""
    plan_file: str | None = None  # the saved plan (steps with their joint trajectories), relative to OUT
    # the plan itself on its way from the worker to the driver, which saves it as ``plan_file``; never in a row
    plan_doc: dict[str, Any] | None = field(default=None, compare=False, repr=False)

    @property
    def psi_final(self) -> float | None:
        """Psi of the state the outcome is judged on."""
        return self.psi_final_simulated if self.psi_final_simulated is not None else self.psi_final_planned

    def to_dict(self) -> dict[str, Any]:
        d = asdict(replace(self, plan_doc=None))
        del d["plan_doc"]
        d["plan"] = [{"object": a, "reference": r} for a, r in self.plan]
        return d

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> TrialResult:
        known = set(TrialResult.__dataclass_fields__)
        kw = {k: v for k, v in d.items() if k in known and k != "plan_doc"}
        kw["plan"] = tuple((s["object"], s["reference"]) for s in d.get("plan", ()))
        if kw.get("outcome") not in OUTCOMES:
            raise ValueError(f"trial {d.get('index')}: unknown outcome {kw.get('outcome')!r}")
        return TrialResult(**kw)

    def table_row(self) -> dict[str, Any]:
        """The row without timings and host: what must agree between backends, resumes and reruns."""
        row = {k: v for k, v in self.to_dict().items() if k not in TIMING_FIELDS + HOST_FIELDS}
        row["queries"] = {k: v for k, v in self.queries.items() if not k.endswith("_s")}  # time_check_s, ...
        loop = (row.get("execution") or {}).get("closed_loop")
        if loop:  # the re-plans' planning seconds depend on the machine
            row["execution"] = {**row["execution"], "closed_loop": {
                **loop, "replans": [{k: v for k, v in r.items() if k != "planning_s"} for r in loop["replans"]]}}
        return row


# ------------------------------------------------------------------------------------ worker side


@dataclass(frozen=True)
class WorkerSetup:
    """How a worker builds its context: paths only, since Drake objects do not pickle.

    On a Ray cluster both files must be readable at the same paths on every node (a shared checkout).
    """

    scenario_path: str
    model_path: str | None  # None: trial functions that need no learned model (tests)


@dataclass
class WorkerContext:
    """A worker's own scenario, Drake world and learned model, built once and reused for every trial."""

    scenario: Any
    world: Any
    learned: Any = None

    @staticmethod
    def build(setup: WorkerSetup) -> WorkerContext:
        from tai_drake.scenario import load_scenario
        from tai_drake.world.planning_world import PlanningWorld

        scenario = load_scenario(setup.scenario_path)
        learned = None
        if setup.model_path is not None:
            from tai_drake.learning.learned import LearnedTask

            learned = LearnedTask.load(setup.model_path)
        return WorkerContext(scenario, PlanningWorld(scenario), learned)

    def reset(self) -> None:
        """Back to the world as built: no trial may see the robot posture or counts a previous one left."""
        from tai_drake.world.planning_world import QueryCounts

        self.world.set_robot_positions(self.world.q_nominal)
        self.world.set_state(self.scenario.initial())
        self.world.counts = QueryCounts()


TrialFn = Callable[[WorkerContext, TrialSpec, State], TrialResult]


def _finite(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def rounded_state(s: State) -> dict[str, Any]:
    """A state as its JSON document with positions to the micrometre and quaternions to 1e-6 (the rows' form)."""
    d = state_to_json(s)
    for pose in d["objects"].values():
        pose["xyz"] = [round(v, 6) for v in pose["xyz"]]
        pose["wxyz"] = [round(v, 6) for v in pose["wxyz"]]
    d["base"] = [round(v, 6) for v in d["base"]]
    return d


def improvise_trial(ctx: WorkerContext, spec: TrialSpec, start: State) -> TrialResult:
    """The real trial: teach-and-improvise search from ``start`` (and execution in Drake with --simulate)."""
    from tai_drake.improvise import improvise

    if ctx.learned is None:
        raise RuntimeError("improvise_trial needs a learned model (WorkerSetup.model_path)")
    out = improvise(ctx.scenario, ctx.world, ctx.learned, start, seed=spec.planning_seed,
                    iterations=spec.iterations, time_budget=spec.time_budget, simulate=spec.simulate,
                    disturb=spec.disturb, closed_loop=spec.closed_loop)
    plan, ex = out.plan, out.execution
    psi_final = out.psi_simulated if out.psi_simulated is not None else plan.psi_final
    outcome = classify(feasible=plan.feasible, n_steps=len(plan.steps), relations=out.success_relations,
                       psi_start=plan.psi_start, psi_final=psi_final)
    return TrialResult(
        index=spec.index, outcome=outcome, planning_seed=spec.planning_seed, plan=plan.actions,
        feasible=bool(plan.feasible), complete=bool(plan.complete), psi_start=_finite(plan.psi_start),
        psi_final_planned=_finite(plan.psi_final), psi_final_simulated=_finite(out.psi_simulated),
        success_relations={k: bool(v) for k, v in out.success_relations.items()},
        execution=None if ex is None else _execution_row(ex, out.closed_loop),
        queries=out.queries(ctx.world), start_state=rounded_state(start),
        final_state=rounded_state(out.final_state), plan_time_s=out.timings.get("plan_s"),
        simulate_time_s=out.timings.get("simulate_s"), time_cap_cut=out.time_cap_cut,
        plan_doc=plan.to_dict() if plan.steps else None)


def _execution_row(ex, closed_loop) -> dict[str, Any]:
    row = {"succeeded": bool(ex.succeeded), "diverged": bool(ex.diverged), "reason": ex.failure}
    if ex.disturbances or ex.missed_grasps:
        row |= ex.disturbance_record()
    if closed_loop is not None:
        row["closed_loop"] = closed_loop.record()
    return row


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run_trial(ctx: WorkerContext, spec: TrialSpec, trial_fn: TrialFn = improvise_trial) -> TrialResult:
    """Draw trial ``spec.index``'s start state and run ``trial_fn`` on it; an exception becomes an error row."""
    t0 = time.perf_counter()
    start: State | None = None
    try:
        ctx.reset()
        start = draw_trial_start(ctx.scenario, ctx.world, spec.seed, spec.index)
        ctx.reset()
        result = trial_fn(ctx, spec, start)
        kw = {"trial_time_s": time.perf_counter() - t0, "worker": _worker_name()}
        if result.start_state is None:
            kw["start_state"] = rounded_state(start)
        return replace(result, **kw)
    except Exception as e:  # noqa: BLE001 -- a trial's failure is data, not the end of the run
        return TrialResult(index=spec.index, outcome="error", planning_seed=spec.planning_seed,
                           start_state=None if start is None else rounded_state(start),
                           trial_time_s=time.perf_counter() - t0, error=f"{type(e).__name__}: {e}",
                           worker=_worker_name())

