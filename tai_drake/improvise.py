"""One teach-and-improvise episode: plan from a start state with the learned models, optionally execute.

The CLIs (``run``, ``evaluate``) and the tutorials share this: it keeps planning, execution and the
measurement of the outcome (Psi, the scenario's success relations, read here and only here) in one place.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from tai_drake.execution.closed_loop import REPLAN_STREAM, ClosedLoopRun, execute_closed_loop
from tai_drake.execution.simulate import ExecutionResult
from tai_drake.learning.learned import LearnedTask
from tai_drake.planning.drake_problem import DrakeTaskProblem, ProblemConfig
from tai_drake.planning.plan import Plan
from tai_drake.planning.plan_repair import RepairStep, repair
from tai_drake.planning.search import SearchConfig, SearchResult, solve
from tai_drake.planning.time_cap import TimeCap
from tai_drake.scenario import Scenario
from tai_drake.state import State
from tai_drake.success import check_success
from tai_drake.world.planning_world import PlanningWorld

DISTURBANCE_STREAM = 7  # the disturbances' random stream, apart from the planning seed's own draws
# A re-plan stops retrieving after this many attempts (the first plan may take up to the scenario's
# retrieve_attempts_max): the robot stands waiting meanwhile, and a re-plan that falls short is followed
# by another one once its partial plan has run.
REPLAN_ATTEMPTS_MAX = 10


@dataclass
class Outcome:
    """One episode's result: the plan, the search behind it, the execution and what was measured."""
    plan: Plan
    search: SearchResult | None  # None: a saved plan executed again (``execute_saved``)
    problem: DrakeTaskProblem
    execution: ExecutionResult | None = None
    success_relations: dict[str, bool] = field(default_factory=dict)
    psi_simulated: float | None = None
    timings: dict[str, float] = field(default_factory=dict)
    closed_loop: ClosedLoopRun | None = None  # the re-plans of a closed-loop execution (None: open loop)

    @property
    def time_cap_cut(self) -> list[str]:
        """The planning stages a wall-clock cap stopped (search, retrieval, regrow); [] when none did."""
        return list(self.search.stats.time_cap_cut) if self.search is not None else []

    @property
    def final_state(self) -> State:
        if self.execution is not None:
            return self.execution.final_state
        return self.plan.steps[-1].state_after if self.plan.steps else self.problem.initial_state

    def queries(self, world: PlanningWorld) -> dict[str, Any]:
        """Counters of the plan's search, flat: query counts and times (keys ending in ``_s``) per kind,
        the lazy checks' and realisations' verdicts, and each stage's time (``profile`` groups them)."""
        c = self.problem.counts
        stages = {f"{name}_s": round(v["s"], 4) for name, v in self.profile(world)["stages"].items()}
        return {**world.counts.as_dict(), "check_goal": c.check_goal, "realize_step": c.realize,
                "goal_infeasible": dict(c.goal_infeasible), "realize_failed": dict(c.realize_failed),
                "sampled_retract": dict(c.sampled_retract),
                "time_check_s": c.time_check_s, "time_realize_s": c.time_realize_s, **stages}

    def profile(self, world: PlanningWorld) -> dict[str, dict[str, dict[str, float]]]:
        """Where the planning time went: per stage of the search (count, seconds: growing the tree, sharpening
        goals, the lazy checks, realising steps, the rest of retrieval) and per kind of query asked of the
        world (collision, distance, closed-form IK, Newton IK, Drake's IK program). Stages are disjoint; the
        queries are inside the stages."""
        st = (self.search.stats.as_dict() if self.search is not None else {}) or {}
        t = st.get("time_s", {})
        c, q = self.problem.counts, world.counts
        stages = {
            "select": (st.get("iterations", 0), t.get("select", 0.0)),
            "expand": (st.get("iterations", 0), t.get("expand", 0.0)),
            "refine": (st.get("refined_goals", 0), t.get("refine", 0.0)),
            "check": (c.check_goal, t.get("check", 0.0)),
            "realize": (c.realize, c.time_realize_s),
            "retrieve": (st.get("retrievals", 0), max(0.0, t.get("retrieve", 0.0) - c.time_realize_s)),
        }
        kinds = {k: (getattr(q, k), getattr(q, f"{k}_s"))
                 for k in ("collision", "distance", "ik_closed_form", "ik_newton", "ik_drake")}
        return {"stages": {k: {"n": n, "s": s} for k, (n, s) in stages.items()},
                "queries": {k: {"n": n, "s": s} for k, (n, s) in kinds.items()}}


def _set(config, **values):
    """``config`` with the values the scenario sets (None: keep the default)."""
    return replace(config, **{k: v for k, v in values.items() if v is not None})


def problem_config(scenario: Scenario) -> ProblemConfig:
    """The Drake problem's configuration as the scenario's ``planner`` section (and its sub-sections) sets it."""
    p, d = scenario.planner, ProblemConfig()
    return _set(d, action_cost=p.action_cost, ik=p.ik, complete_fraction=p.goals.complete_fraction,
                strategies=None if p.motion.strategies is None else tuple(p.motion.strategies),
                speed_fraction=p.motion.speed_fraction, release_dwell=p.motion.release_dwell,
                goals=_set(d.goals, goal_samples=p.goal_samples, settle_range=p.goals.settle_range,
                           lazy_goals=p.goals.lazy_goals))


def search_config(scenario: Scenario) -> SearchConfig:
    """The search's configuration as the scenario's ``planner`` section (and ``planner.search``) sets it."""
    p, s = scenario.planner, scenario.planner.search
    return _set(SearchConfig(), max_depth=p.max_depth, retrieve_attempts=p.retrieve_attempts,
                retrieve_attempts_max=p.retrieve_attempts_max, regrow_rounds=p.regrow_rounds, tau0=s.tau0,
                tau_decay=s.tau_decay, tau_min=s.tau_min, repeat_actions=s.repeat_actions)


def make_problem(scenario: Scenario, learned: LearnedTask, world: PlanningWorld, start: State,
                 q_start: np.ndarray | None = None) -> DrakeTaskProblem:
    """The Drake task problem the search solves from ``start`` (the robot at ``q_start``, default: standing
    at the state's base and torso), configured by the scenario's planner section."""
    return DrakeTaskProblem(learned, world, start, config=problem_config(scenario), side=scenario.planner.arm,
                            q_start=q_start)


def improvise(scenario: Scenario, world: PlanningWorld, learned: LearnedTask, start: State, *, seed: int,
              iterations: int | None = None, time_budget: float | None = None, simulate: bool = False,
              meshcat=None, progress: Callable[[int, float], None] | None = None,
              problem: DrakeTaskProblem | None = None, on_plan: Callable[[Plan], None] | None = None,
              simulation_progress: Callable[[float, float], None] | None = None,
              status: Callable[[str], None] | None = None, realtime: bool = False,
              disturb: int = 0, closed_loop: bool = False,
              on_event: Callable[[str], None] | None = None) -> Outcome:
    """Search, retrieve the best feasible plan, execute it if asked, and measure the result.

    ``on_plan`` is called with the plan as soon as it is known, before the (much longer) simulation;
    ``simulation_progress(t, t_end)`` with the simulated time as the execution goes; ``status`` with each
    retrieval attempt and each step, strategy and phase being realised. With ``meshcat`` the simulation is
    recorded into it; ``realtime`` also shows it there as it runs, at real-time speed (a live view).

    The budgets that decide the plan count iterations and retrieval attempts (``planner`` section), so a
    seed gives the same plan on any machine. ``time_budget`` (default ``planner.time_budget_s``, none)
    caps the whole planning in wall-clock seconds; when it cuts, the plan is the best found by then and
    ``Outcome.time_cap_cut`` says which stages it stopped. ``disturb``: that many disturbances
    (``execution.disturbances``) drawn from ``default_rng([seed, DISTURBANCE_STREAM])`` strike the execution.
    ``closed_loop``: the execution is watched and re-planned from the observed state after a deviation
    (``tai_drake.execution.closed_loop``); ``Outcome.closed_loop`` keeps the re-plans, and ``on_event`` hears of each
    deviation and re-plan as it happens.
    """
    p = scenario.planner
    problem = problem or make_problem(scenario, learned, world, start)
    budget = time_budget if time_budget is not None else p.time_budget_s
    cap = TimeCap(budget) if budget is not None else None
    problem.limit_time(cap)
    problem.report_to(status)
    t = time.perf_counter()
    try:
        result = solve(problem, iterations=iterations or p.iterations, rng=np.random.default_rng(seed),
                       config=search_config(scenario),
                       progress=progress, time_cap=cap, status=status)
    finally:
        problem.limit_time(None)
        problem.report_to(None)
    out = Outcome(result.plan, result, problem, timings={"plan_s": time.perf_counter() - t})
    if on_plan is not None:
        on_plan(out.plan)
    return _execute_and_measure(out, scenario, world, start, simulate=simulate, meshcat=meshcat,
                                progress=simulation_progress, realtime=realtime, disturb=disturb, seed=seed,
                                closed_loop=closed_loop, on_event=on_event)


def execute_saved(scenario: Scenario, world: PlanningWorld, learned: LearnedTask, plan: Plan, *,
                  simulate: bool = True, meshcat=None,
                  simulation_progress: Callable[[float, float], None] | None = None,
                  realtime: bool = False, disturb: int = 0, seed: int = 0, closed_loop: bool = False) -> Outcome:
    """A saved plan (``run``'s plan.json, an evaluation's plans/trial_NNN.json) executed again from the
    state its first step starts in, and measured as ``improvise`` measures a new one: a failing trial
    replays without searching again."""
    if not plan.steps:
        raise ValueError("the plan has no steps to execute")
    start = plan.steps[0].state_before
    problem = make_problem(scenario, learned, world, start)
    out = Outcome(plan, None, problem, timings={"plan_s": 0.0})
    return _execute_and_measure(out, scenario, world, start, simulate=simulate, meshcat=meshcat,
                                progress=simulation_progress, realtime=realtime, disturb=disturb, seed=seed,
                                closed_loop=closed_loop)


def execute_outcome(out: Outcome, scenario: Scenario, world: PlanningWorld, *, meshcat=None,
                    simulation_progress: Callable[[float, float], None] | None = None, disturb: int = 0,
                    seed: int = 0, closed_loop: bool = False,
                    on_event: Callable[[str], None] | None = None) -> Outcome:
    """An episode planned without the simulator (``improvise(simulate=False)``) executed now and measured as
    ``improvise(simulate=True)`` would have measured it: planning and execution can be separate calls
    (``seed``: the planning seed, from which the disturbances and the observation noise are drawn)."""
    return _execute_and_measure(out, scenario, world, out.problem.initial_state, simulate=True, meshcat=meshcat,
                                progress=simulation_progress, disturb=disturb, seed=seed, closed_loop=closed_loop,
                                on_event=on_event)


def _execute_and_measure(out: Outcome, scenario: Scenario, world: PlanningWorld, start: State, *,
                         simulate: bool, meshcat, progress: Callable[[float, float], None] | None = None,
                         realtime: bool = False, disturb: int = 0, seed: int = 0, closed_loop: bool = False,
                         on_event: Callable[[str], None] | None = None) -> Outcome:
    if simulate and out.plan.steps:
        from tai_drake.execution.disturbances import sample_disturbances
        from tai_drake.execution.plan_conversion import execution_plan_from

        t = time.perf_counter()
        exec_plan = execution_plan_from(out.plan, world)
        disturbances = []
        if disturb > 0:
            rng = np.random.default_rng([seed, DISTURBANCE_STREAM])
            disturbances = sample_disturbances(scenario, exec_plan, disturb, rng)
        if closed_loop:
            run = execute_closed_loop(scenario, world, out.plan,
                                      ScenarioReplanner(scenario, world, out.problem.learned, seed), seed=seed,
                                      disturbances=disturbances, meshcat=meshcat, progress=progress,
                                      realtime=realtime, status=on_event)
            out.closed_loop, out.execution = run, run.execution
        else:
            out.execution = _execute_open_loop(scenario, world, exec_plan, meshcat, progress, realtime,
                                               disturbances)
        out.timings["simulate_s"] = time.perf_counter() - t
        if closed_loop:
            out.timings["replan_s"] = sum(r.planning_s for r in out.closed_loop.replans)
        out.psi_simulated = out.problem.score(out.execution.final_state)
    out.success_relations = check_success(scenario, out.final_state, start, world=world)
    return out


def _execute_open_loop(scenario: Scenario, world: PlanningWorld, exec_plan, meshcat, progress, realtime: bool,
                       disturbances) -> ExecutionResult:
    kw = {"disturbances": disturbances, "planning_world": world} if disturbances else {}
    if meshcat is not None:
        from tai_drake.visualization.replay import record_execution

        return record_execution(scenario, exec_plan, meshcat, overlays=False, progress=progress,
                                realtime=realtime, **kw)
    from tai_drake.execution.simulate import execute

    return execute(scenario, exec_plan, record=False, progress=progress, **kw)


@dataclass
class ScenarioReplanner:
    """The closed loop's planner: the scenario's problem from an observed state and the robot's joints,
    solved with the scenario's budgets and the re-plan's own random stream."""

    scenario: Scenario
    world: PlanningWorld
    learned: LearnedTask
    seed: int
    use_repair: bool = True  # False: every re-plan searches (the loop before plan repair)
    # each object's step tries first the strategy that realised it in the disturbed plan (False: the
    # scenario's order, as a first plan)
    strategy_memory: bool = True
    # and its carry first the carry that realised it (False: as learned, then the fall-backs in turn)
    carry_memory: bool = True
    # the search's iterations per round (None: ``planner.replan_iterations``, else ``planner.iterations``)
    iterations: int | None = None

    def problem(self, observed: State, q_robot: np.ndarray, redo: Sequence[RepairStep] = ()
                ) -> DrakeTaskProblem:
        """The scenario's problem from ``observed``, the robot at ``q_robot``; each object of ``redo`` tries
        first the strategy (with ``strategy_memory``) and the carry (with ``carry_memory``) that realised its
        step before."""
        problem = make_problem(self.scenario, self.learned, self.world, observed, q_robot)
        first = tuple((r.action, r.strategy) for r in redo if r.strategy) if self.strategy_memory else ()
        carries = tuple((r.action, r.carry) for r in redo if r.carry) if self.carry_memory else ()
        if first or carries:
            problem.config = replace(problem.config, first_strategies=first, first_carries=carries)
        return problem

    @cached_property
    def _judge(self) -> DrakeTaskProblem:
        return make_problem(self.scenario, self.learned, self.world, self.scenario.initial())

    @cached_property
    def world_goals(self) -> frozenset[str]:
        """The objects whose learned skill turns them on a joint (a door): a repair keeps their goals in
        the world frame (``steps_to_redo``)."""
        return frozenset(name for name, skill in self.learned.skills.items()
                         if skill.motion.articulation is not None)

    def is_complete(self, state: State) -> bool:
        return self._judge.is_complete(state)

    def intention_match(self, state: State) -> float:
        return self._judge.intention_match(self._judge.score(state))

    def plan(self, observed: State, q_robot: np.ndarray, k: int, redo: Sequence[RepairStep] = ()) -> Plan:
        """The old plan's steps ``redo`` repaired when that gives a complete plan (``repair``), else the
        tree search from the observed state; each on a problem of its own, so a failed repair leaves no
        trace on the search."""
        if self.use_repair and redo:
            repaired = repair(self.problem(observed, q_robot, redo), redo).plan
            if repaired is not None:
                return repaired
        problem = self.problem(observed, q_robot, redo)
        p, config = self.scenario.planner, search_config(self.scenario)
        cap = min(REPLAN_ATTEMPTS_MAX, config.retrieve_attempts_max or REPLAN_ATTEMPTS_MAX)
        config = replace(config, retrieve_attempts_max=cap,
                         retrieve_attempts=min(cap, config.retrieve_attempts or cap))
        iterations = self.iterations or p.replan_iterations or p.iterations
        return solve(problem, iterations=iterations, rng=np.random.default_rng([self.seed, REPLAN_STREAM, k]),
                     config=config).plan
