"""The Python API: from a scenario file to a watched replay in a few lines, for notebooks and scripts.

    import tai_drake as tai
    task = tai.load_task("scenarios/task1_box_lid.yaml")   # world + learned models (cached)
    episode = task.improvise(seed=0)                       # search a plan from the scenario's start state
    episode.simulate()                                     # execute it in Drake's simulator
    episode.save_replay("replay.html")                     # self-contained HTML (Meshcat)

It strings the layers together as ``python -m tai_drake.run`` does (same world, learner cache, search,
simulator) and reports through the same code: ``Episode.to_dict()`` is run's result.json, ``summary()``
what run prints. Bad input raises the project's ``ScenarioError`` (file or call, field, problem).
Progress goes to the "tai_drake" logger, silent unless configured: ``tai.show_progress()``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tai_drake.cli.common import Reporter, build_world, check_positive, check_seed, configure_logging
from tai_drake.episode_inputs import check_start_state, load_saved_plan
from tai_drake.episode_report import (
    iteration_line,
    plan_lines,
    result_document,
    save_replay,
    search_line,
    simulated_line,
    summary_text,
)
from tai_drake.execution.simulate import ExecutionResult
from tai_drake.improvise import Outcome, execute_outcome, execute_saved, improvise, make_problem
from tai_drake.learning.learned import LearnedTask
from tai_drake.learning.pipeline import learn_or_load
from tai_drake.planning.plan import Plan
from tai_drake.progress import Heartbeat
from tai_drake.scenario import Scenario, ScenarioError, load_initial_state, load_scenario
from tai_drake.state import State
from tai_drake.world.planning_world import PlanningWorld

__all__ = ["Episode", "Task", "load_task", "show_progress"]

_rep = Reporter("tai_drake.task")


def show_progress(verbose: bool = False) -> None:
    """Print the API's progress lines (``[  12.3 s] searching ...``) and Drake's warnings on stderr, as the
    CLIs do; ``verbose`` adds the details (the learner's, Drake's informational lines)."""
    configure_logging(verbose=verbose)


def load_task(path: str | Path, *, cache: bool = True) -> Task:
    """The scenario at ``path`` with its Drake world and its learned models: loaded from the cache (or the
    shipped models) when the demonstrations and the learner are unchanged, else learned (minutes, always
    from the same seed, so a model is a function of the demonstrations and the code) and cached unless
    ``cache=False``. Planning seeds are ``Task.improvise``'s."""
    scenario = load_scenario(path)
    t = time.perf_counter()
    _rep.stage(f"building the Drake world of {scenario.name}")
    world = build_world(scenario)
    timings = {"world_s": time.perf_counter() - t}
    t = time.perf_counter()
    _rep.stage("learning the task and action models")
    learned, cached = learn_or_load(scenario, world, progress=_rep.detail, cache=cache)
    timings["learn_s"] = time.perf_counter() - t
    _rep.stage(f"model {'loaded from cache' if cached else 'learned'}: actions {', '.join(learned.skills)}")
    return Task(scenario, world, learned, cached, timings)


@dataclass(repr=False)
class Task:
    """A scenario, its planning world and its learned models: improvise from any start state, or execute a
    saved plan again. Build it with ``load_task``."""
    scenario: Scenario
    world: PlanningWorld
    learned: LearnedTask
    model_cached: bool  # the models came from the cache or the shipped ones, not learned now
    timings: dict[str, float] = field(default_factory=dict)  # world_s, learn_s

    @property
    def name(self) -> str:
        return self.scenario.name

    def __repr__(self) -> str:
        return (f"Task({self.name!r}: objects {[o.name for o in self.scenario.objects]}, "
                f"actions {list(self.learned.skills)}, model {'cached' if self.model_cached else 'learned'})")

    def start_state(self, trial: int | None = None, *, seed: int | None = None,
                    file: str | Path | None = None) -> State:
        """The scenario's start state; with ``trial``, evaluation trial ``trial``'s start state drawn from
        the scenario's sampling ranges with ``default_rng([seed, trial])`` (seed default: planner.seed),
        as ``evaluate`` draws it; with ``file``, an ``--initial-state`` YAML file's."""
        if file is not None and trial is not None:
            raise ScenarioError("Task.start_state()", "file", "give a trial or a file, not both")
        if file is not None:
            return load_initial_state(file, self.scenario)
        if trial is None:
            return self.scenario.initial()
        check_seed(trial, "trial", "Task.start_state()")
        check_seed(seed, "seed", "Task.start_state()")
        from tai_drake.evaluation.sampling import draw_trial_start

        return draw_trial_start(self.scenario, self.world, self.scenario.planner.seed if seed is None else seed,
                                trial)

    def improvise(self, seed: int | None = None, *, start: State | None = None, iterations: int | None = None,
                  time_budget: float | None = None, simulate: bool = False) -> Episode:
        """Search the best feasible plan from ``start`` (default: the scenario's start state) with
        ``default_rng(seed)`` (default: planner.seed); ``simulate=True`` also executes it. The iteration and
        retrieval budgets decide the plan (default: the scenario's planner section), so a seed gives the
        same plan on any machine; ``time_budget`` caps the whole planning in wall-clock seconds."""
        where = "Task.improvise()"
        check_seed(seed, "seed", where)
        if iterations is not None and (isinstance(iterations, bool) or not isinstance(iterations, int)):
            raise ScenarioError(where, "iterations", f"must be an integer, got {iterations!r}")
        check_positive(iterations, "iterations", where)
        check_positive(time_budget, "time_budget", where)
        start = self._checked_start(start, where)
        p = self.scenario.planner
        seed = p.seed if seed is None else seed
        iterations = iterations or p.iterations
        budget = time_budget if time_budget is not None else p.time_budget_s
        problem = make_problem(self.scenario, self.learned, self.world, start)
        with Heartbeat(_rep.stage) as beat:
            def announce(plan: Plan) -> None:
                for line in plan_lines(plan, problem):
                    beat.say(line)

            beat.say(search_line(p, iterations, budget))
            outcome = improvise(self.scenario, self.world, self.learned, start, seed=seed, iterations=iterations,
                                time_budget=budget, problem=problem,
                                progress=lambda it, best: beat.status(iteration_line(it, iterations, p, best)),
                                on_plan=announce,
                                status=lambda message: beat.status(f"  {message}"))
        episode = Episode(self, outcome, seed, budget)
        if simulate:
            episode.simulate()
        return episode

    def execute_plan(self, plan: Plan | str | Path, *, simulate: bool = True) -> Episode:
        """A saved plan (``Episode.save``'s or run's plan.json, an evaluation's plans/trial_NNN.json) or a
        ``Plan`` executed again from its first step's start state, without searching."""
        source = None
        if not isinstance(plan, Plan):
            source = str(plan)
            plan = load_saved_plan(plan, self.scenario, option="plan")
        elif not plan.steps or any(s.payload is None for s in plan.steps):
            raise ScenarioError("Task.execute_plan()", "plan", "a plan with steps and their joint trajectories "
                                "(realised by the search) is needed")
        check_start_state(self.world, plan.steps[0].state_before, source or "Task.execute_plan()")
        outcome = execute_saved(self.scenario, self.world, self.learned, plan, simulate=False)
        episode = Episode(self, outcome, self.scenario.planner.seed, None, replayed_plan=source)
        if simulate:
            episode.simulate()
        return episode

    def _checked_start(self, start: State | None, where: str) -> State:
        if start is None:
            start = self.scenario.initial()
            source = str(self.scenario.source)
        elif not isinstance(start, State):
            raise ScenarioError(where, "start", f"expected a State (Task.start_state()), got {type(start).__name__}")
        else:
            source = where
        expected, got = set(self.scenario.initial().names), set(start.names)
        if got != expected:
            raise ScenarioError(where, "start", f"objects {sorted(got)} are not the scenario's {sorted(expected)}")
        check_start_state(self.world, start, source)
        return start


@dataclass(repr=False)
class Episode:
    """One improvised (or replayed) plan and, once simulated, its execution: what ``run`` reports, as
    Python objects (``plan``, ``execution``, ``success_relations``) and as run's documents."""
    task: Task
    outcome: Outcome
    seed: int
    time_budget: float | None  # the wall-clock cap the planning ran under (None: none)
    replayed_plan: str | None = None  # the plan file executed instead of a search
    plan_file: Path | None = None  # written by ``save``
    replay_file: Path | None = None  # written by ``save_replay``
    demonstrations_drawn: int = 0
    _meshcat: Any = field(default=None, repr=False)

    @property
    def plan(self) -> Plan:
        return self.outcome.plan

    @property
    def start(self) -> State:
        return self.outcome.problem.initial_state

    @property
    def execution(self) -> ExecutionResult | None:
        """The simulated execution (None until ``simulate``)."""
        return self.outcome.execution

    @property
    def final_state(self) -> State:
        """The simulated final state when executed, else the plan's."""
        return self.outcome.final_state

    @property
    def success_relations(self) -> dict[str, bool]:
        """The scenario's success relations in ``final_state`` (for evaluation; the planner never sees them)."""
        return self.outcome.success_relations

    @property
    def timings(self) -> dict[str, float]:
        return {**self.task.timings, **self.outcome.timings}

    @property
    def meshcat(self):
        """The Meshcat scene the simulation records into and the replay is saved from (started on first use;
        open ``episode.meshcat.web_url()`` for a live view)."""
        if self._meshcat is None:
            from pydrake.geometry import Meshcat

            self._meshcat = Meshcat()
        return self._meshcat

    def simulate(self, *, disturb: int = 0, closed_loop: bool = False) -> ExecutionResult | None:
        """Execute the plan in Drake's simulator (once; later calls return the same result), recorded into
        ``meshcat``, and measure the final state; None when the plan has no steps to execute. ``disturb``
        disturbances drawn from the episode's seed strike it (as ``run --disturb``); ``closed_loop`` watches
        it and improvises again after deviations (``outcome.closed_loop`` keeps the re-plans)."""
        where = "Episode.simulate()"
        check_seed(disturb, "disturb", where)
        if self.outcome.execution is None and self.plan.steps:
            with Heartbeat(_rep.stage) as beat:
                beat.say("executing the plan in Drake's simulator" + (", closed loop" if closed_loop else ""))
                execute_outcome(self.outcome, self.task.scenario, self.task.world, meshcat=self.meshcat,
                                simulation_progress=lambda t, t_end: beat.status(simulated_line(t, t_end)),
                                disturb=disturb, seed=self.seed, closed_loop=closed_loop,
                                on_event=lambda message: beat.say(f"  {message}"))
            _rep.detail(self.outcome.execution.summary())
        return self.outcome.execution

    def save_replay(self, path: str | Path = "replay.html", *, demonstrations: bool = False) -> Path:
        """The self-contained HTML replay: the recorded simulation, or (not simulated) a kinematic playback of
        the plan, with the plan's goals and paths and, if asked, the task demonstrations drawn."""
        t = self.task
        self.replay_file, self.demonstrations_drawn = save_replay(
            self.meshcat, t.scenario, t.world, t.learned, self.outcome, path, demonstrations=demonstrations)
        _rep.stage(f"replay written to {self.replay_file}")
        return self.replay_file

    def save(self, directory: str | Path) -> Path:
        """``plan.json`` (for ``Task.execute_plan`` and ``run --plan``) and ``result.json`` (``to_dict``)
        into ``directory``, as ``run`` writes them; returns the result file."""
        from tai_drake.atomic_files import write_json_atomic

        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        self.plan_file = self.plan.save(out / "plan.json")
        return write_json_atomic(out / "result.json", self.to_dict())

    def to_dict(self) -> dict[str, Any]:
        """The episode as run's result.json (plan steps, Psi, execution, success relations, search counters)."""
        t = self.task
        return result_document(t.scenario, t.world, self.outcome, seed=self.seed, time_budget=self.time_budget,
                               timings=self.timings, model_cached=t.model_cached,
                               plan_file=None if self.plan_file is None else str(self.plan_file),
                               replayed_plan=self.replayed_plan,
                               html=None if self.replay_file is None else str(self.replay_file),
                               html_demonstrations=self.demonstrations_drawn)

    def summary(self) -> str:
        """What ``run`` prints at the end: the plan's steps, Psi, the execution, success relations, timings."""
        return summary_text(self.to_dict())

    def __repr__(self) -> str:
        p = self.plan
        kind = "complete" if p.complete else "partial" if p.partial else "empty"
        sim = ("not simulated" if self.execution is None else
               "executed ok" if self.execution.succeeded else f"execution failed ({self.execution.failure})")
        return f"Episode({self.task.name!r}, seed {self.seed}: {kind} plan of {len(p.steps)} steps, {sim})"
