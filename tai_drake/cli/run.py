"""``python -m tai_drake.run SCENARIO.yaml``: learn from the demonstrations, improvise a plan, execute it.

Stages: load and validate the scenario -> learn the task and action models (or load them from the cache,
keyed by the demonstration files' content) -> teach-and-improvise search with Drake feasibility -> execution
in Drake's simulator -> results (plan JSON, result JSON, HTML replay) and a short human summary.
Exit codes: 0 a plan was produced (complete or partial), 1 no plan, 2 bad input.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tai_drake.cli.common import (
    Reporter,
    build_world,
    check_output_paths,
    check_positive_options,
    check_seed,
    command_main,
    doc_parser,
)

if TYPE_CHECKING:
    from tai_drake.scenario import Scenario
    from tai_drake.state import State

__all__ = ["build_arg_parser", "main", "run"]


def build_arg_parser(prog: str = "python -m tai_drake.run"):
    """The run CLI's options (the README's CLI reference lists them)."""
    p = doc_parser(__doc__, prog)
    p.add_argument("scenario", help="scenario YAML file (see scenarios/)")
    p.add_argument("--initial-state", metavar="FILE.yaml", help="start state overriding the scenario's initial_state")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's planner.seed)")
    p.add_argument("--iterations", type=int, default=None, help="search iterations K (default: planner.iterations)")
    p.add_argument("--time-budget", type=float, default=None, metavar="S",
                   help="wall-clock cap on the whole planning (search, retrieval, realisation) in s, held within "
                        "10%% (0.2 s under 2 s caps); default: planner.time_budget_s, none. The iteration and "
                        "retrieval budgets decide the plan; a cap makes it depend on the machine's speed, and the "
                        "summary says when it cut")
    p.add_argument("--no-simulate", action="store_true", help="plan only; do not execute in the simulator")
    p.add_argument("--plan", metavar="PLAN.json",
                   help="execute this saved plan (run's OUT/plan.json, evaluate's OUT/plans/trial_NNN.json) "
                        "from its first step's start state instead of searching")
    p.add_argument("--disturb", type=int, default=0, metavar="K",
                   help="K disturbances strike the execution at random times, drawn from the seed: a task object "
                        "nobody holds moved 5-20 cm, the held object taken from the gripper, a door swung back "
                        "; result.json records each")
    loop = p.add_mutually_exclusive_group()
    loop.add_argument("--closed-loop", dest="closed_loop", action="store_true", default=False,
                      help="watch the execution against the plan (through tracker noise); after a deviation stop "
                           "the step safely and improvise again from the observed state (result.json records "
                           "every re-plan)")
    loop.add_argument("--open-loop", dest="closed_loop", action="store_false",
                      help="execute the plan as planned, whatever happens (the default)")
    p.add_argument("--html", metavar="PATH", help="write the Meshcat replay here (default: OUT/replay.html)")
    p.add_argument("--meshcat", action="store_true",
                   help="live Meshcat view: print its URL at start, draw the plan as soon as it is found, play "
                        "the simulation in real time, then keep serving until Enter (see --meshcat-wait)")
    p.add_argument("--meshcat-wait", type=float, default=None, metavar="S",
                   help="with --meshcat: keep serving S s after the run instead of until Enter (0: exit at "
                        "once). Without it and with stdin not a terminal, the run exits at once")
    p.add_argument("--demos", action="store_true",
                   help="draw the task demonstrations (hand, torso, moved objects) into the replay")
    p.add_argument("--out", metavar="DIR", default=None, help="output directory (default: out/<scenario name>)")
    p.add_argument("--json", metavar="PATH", help="machine-readable result (default: OUT/result.json)")
    p.add_argument("--no-cache", action="store_true", help="relearn even if a cached model matches")
    p.add_argument("--check", action="store_true",
                   help="only check the inputs (scenario, start state or --plan, demonstrations, output paths) "
                        "and exit: 0 when all are valid, 2 naming the first that is not")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quiet", action="store_true", help="print only errors")
    g.add_argument("--verbose", action="store_true", help="print details of every stage")
    return p


def main(argv: list[str] | None = None, prog: str = "python -m tai_drake.run") -> int:
    """``python -m tai_drake.run``; returns the exit code (0 plan, 1 no plan, 2 bad input, 130 interrupted)."""
    return command_main(build_arg_parser(prog), argv, _checked_run, _input_errors)


def _input_errors() -> tuple[type[Exception], ...]:
    from tai_drake.scenario import ScenarioError

    return (ScenarioError,)


def _checked_run(args) -> int:
    """The inputs checked (options, scenario, start state or saved plan, output paths), then the run."""
    from tai_drake.episode_inputs import load_saved_plan
    from tai_drake.scenario import ScenarioError, load_initial_state, load_scenario

    check_positive_options(args, ("iterations", "time_budget"))
    check_seed(args.seed)
    check_seed(args.disturb, "--disturb")  # a count: an integer of at least 0
    if args.closed_loop and args.no_simulate:
        raise ScenarioError("<command line>", "--closed-loop", "watches the execution; not with --no-simulate")
    _check_meshcat_wait(args)
    scenario = load_scenario(args.scenario)
    saved = None
    if args.plan:
        if args.initial_state:
            raise ScenarioError("<command line>", "--initial-state",
                                "a saved plan starts where its first step does; drop --initial-state")
        saved = load_saved_plan(args.plan, scenario)
        start = saved.steps[0].state_before
    else:
        start = load_initial_state(args.initial_state, scenario) if args.initial_state else scenario.initial()
    check_output_paths((("--out", _out_dir(args, scenario), True), ("--json", args.json, False),
                        ("--html", args.html, False)))
    if args.check:
        return check_inputs(scenario, start, args)
    return run(scenario, start, args, saved=saved)


def _out_dir(args, scenario: Scenario) -> Path:
    return Path(args.out or Path("out") / scenario.name)


def _check_meshcat_wait(args) -> None:
    import math

    from tai_drake.scenario import ScenarioError

    wait = args.meshcat_wait
    if wait is None:
        return
    if not args.meshcat:
        raise ScenarioError("<command line>", "--meshcat-wait", "only means something with --meshcat")
    if not math.isfinite(wait) or wait < 0:
        raise ScenarioError("<command line>", "--meshcat-wait", f"must be a number of seconds >= 0, got {wait}")


def check_inputs(scenario: Scenario, start: State, args) -> int:
    """``--check``: everything ``run`` reads, validated as ``run`` would, without learning or planning."""
    from tai_drake.episode_inputs import check_start_state
    from tai_drake.learning.pipeline import check_demonstrations

    world = build_world(scenario)
    check_start_state(world, start, args.plan or args.initial_state or scenario.source)
    n = check_demonstrations(scenario)
    if not args.quiet:
        print(f"{scenario.source}: valid ({len(scenario.objects)} objects, {n} demonstrations, "
              + (f"the plan {args.plan}" if args.plan else "the start state") + " checked)")
    return 0


def run(scenario: Scenario, start: State, args, *, saved=None) -> int:
    """Learn or load, plan (or take ``saved``), execute, write the results and replay; returns the exit code."""
    from tai_drake.progress import Heartbeat

    rep = Reporter("tai_drake.run")
    with Heartbeat(rep.stage) as beat:  # what each long stage is doing, at least every 2 s
        code, live = _run(scenario, start, args, rep, beat, saved)
    if live is not None:  # the live view stays up after the run, without a heartbeat repeating its end
        from tai_drake.visualization.live_view import keep_serving

        keep_serving(live, args.meshcat_wait)
    return code


def _run(scenario: Scenario, start: State, args, rep: Reporter, beat, saved):
    """The run; returns its exit code and the live Meshcat to keep serving (None without --meshcat)."""
    from tai_drake.episode_inputs import check_start_state
    from tai_drake.learning.pipeline import learn_or_load
    from tai_drake.visualization.live_view import open_meshcat

    seed = scenario.planner.seed if args.seed is None else args.seed
    out = _out_dir(args, scenario)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    meshcat = open_meshcat(live=args.meshcat)
    if args.meshcat:
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
        rep.stage("Meshcat draws the plan's gripper path magenta, its base path blue, the goal poses as green "
                  "ghosts (the replay's legend names every colour)")

    t = time.perf_counter()
    beat.say(f"building the Drake world of {scenario.name}")
    world = build_world(scenario)
    check_start_state(world, start, args.plan or args.initial_state or scenario.source)
    timings["world_s"] = time.perf_counter() - t
    _frame_task(meshcat, scenario, start)

    t = time.perf_counter()
    beat.say("learning the task and action models")
    def learning_progress(message: str) -> None:
        rep.detail(message)
        beat.status(f"  {message}")

    learned, cached = learn_or_load(scenario, world, progress=learning_progress,
                                    cache=not args.no_cache)
    timings["learn_s"] = time.perf_counter() - t
    beat.say(f"model {'loaded from cache' if cached else 'learned'}: actions {', '.join(learned.skills)}")

    budget = args.time_budget if args.time_budget is not None else scenario.planner.time_budget_s
    outcome = _plan_and_execute(scenario, world, learned, start, args, beat, meshcat, saved, seed, budget)
    timings.update(outcome.timings)
    episode = _Episode(scenario, world, learned, outcome, seed, budget, timings, cached)
    produced = _write_results(episode, args, out, rep, beat, meshcat)
    # without --meshcat the quiet local server stops with its last reference (live_view)
    return (0 if produced else 1), (meshcat if args.meshcat else None)


def _plan_and_execute(scenario: Scenario, world, learned, start: State, args, beat, meshcat, saved, seed: int,
                      budget: float | None):
    """The saved plan, or the search's (announced and drawn as soon as it is found), executed unless
    --no-simulate; returns the episode's outcome."""
    from tai_drake.episode_report import iteration_line, plan_lines, search_line, simulated_line
    from tai_drake.improvise import execute_saved, improvise, make_problem
    from tai_drake.visualization.plan_drawing import draw_plan

    iterations = args.iterations or scenario.planner.iterations

    def simulation_progress(t: float, t_end: float) -> None:
        beat.status(simulated_line(t, t_end))

    problem = make_problem(scenario, learned, world, start) if saved is None else None

    def announce(plan) -> None:
        for line in plan_lines(plan, problem):
            beat.say(line)
        draw_plan(meshcat, world, plan, learned)  # the live view shows the plan before the simulation
        if plan.steps and not args.no_simulate:
            beat.say("executing the plan in Drake's simulator" + (" in real time (live in Meshcat)"
                                                                  if args.meshcat else ""))

    if saved is not None:
        beat.say(f"the saved plan {args.plan}: {len(saved.steps)} steps"
                  + ("" if args.no_simulate else ", executing it in Drake's simulator"))
        draw_plan(meshcat, world, saved, learned)
        return execute_saved(scenario, world, learned, saved, simulate=not args.no_simulate, meshcat=meshcat,
                             simulation_progress=simulation_progress, realtime=args.meshcat,
                             disturb=args.disturb, seed=seed, closed_loop=args.closed_loop)
    beat.say(search_line(scenario.planner, iterations, budget))

    def progress(it: int, best: float) -> None:
        beat.status(iteration_line(it, iterations, scenario.planner, best))

    return improvise(scenario, world, learned, start, seed=seed, iterations=iterations, problem=problem,
                     time_budget=budget, simulate=not args.no_simulate, meshcat=meshcat,
                     progress=progress, on_plan=announce, simulation_progress=simulation_progress,
                     status=lambda message: beat.status(f"  {message}"), realtime=args.meshcat,
                     disturb=args.disturb, closed_loop=args.closed_loop, on_event=lambda m: beat.say(f"  {m}"))


@dataclass(frozen=True)
class _Episode:
    """What the run produced and how, for its result files."""

    scenario: Scenario
    world: object
    learned: object
    outcome: object
    seed: int
    budget: float | None
    timings: dict
    cached: bool


def _write_results(ep: _Episode, args, out: Path, rep: Reporter, beat, meshcat) -> bool:
    """The plan, the replay and the result document written, the summary printed; whether a plan was produced."""
    from tai_drake.atomic_files import write_json_atomic
    from tai_drake.episode_report import result_document, save_replay, summary_text

    plan, execution = ep.outcome.plan, ep.outcome.execution
    plan_path = plan.save(out / "plan.json")
    if execution is not None:
        rep.detail(execution.summary())
    beat.say("writing the replay")
    html, demos_drawn = save_replay(meshcat, ep.scenario, ep.world, ep.learned, ep.outcome,
                                    Path(args.html) if args.html else out / "replay.html", demonstrations=args.demos,
                                    progress=lambda message: beat.status(f"  {message}"))
    if args.demos:
        rep.detail(f"drew {demos_drawn} demonstrations into the replay")
    beat.say(f"replay written to {html}")
    result_doc = result_document(ep.scenario, ep.world, ep.outcome, seed=ep.seed, time_budget=ep.budget,
                                 timings=ep.timings, model_cached=ep.cached, plan_file=str(plan_path),
                                 replayed_plan=args.plan, html=str(html), html_demonstrations=demos_drawn)
    json_path = Path(args.json) if args.json else out / "result.json"
    write_json_atomic(json_path, result_doc, compact=True)
    if not args.quiet:
        print(summary_text(result_doc))
        print(f"result: {json_path}")
    return bool(plan.steps) or plan.complete


def _frame_task(meshcat, scenario: Scenario, start: State) -> None:
    """Meshcat's camera on the robot and every object of the scenario (live view and replay alike)."""
    from tai_drake.visualization.replay_page import show_camera, task_camera

    points = np.array([start.pose(n).translation() for n in start.names])
    show_camera(meshcat, task_camera((start.base.x, start.base.y), points))


if __name__ == "__main__":
    sys.exit(main())
