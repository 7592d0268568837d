"""``python -m tai_drake.run SCENARIO.yaml``: learn from the demonstrations, improvise a plan, execute it.

Stages: load and validate the scenario -> learn the task and action models (or load them from the cache,
keyed by the demonstration files' content) -> teach-and-improvise search with Drake feasibility -> execution
in Drake's simulator -> results (plan JSON, result JSON, HTML replay) and a short human summary.
Exit codes: 0 a plan was produced (complete or partial), 1 no plan, 2 bad input.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

from tai_drake.cli import ArgumentParser, build_world, check_positive, check_seed, fail
from tai_drake.scenario import Scenario, ScenarioError, load_initial_state, load_scenario
from tai_drake.state import State


class Reporter:
    """Progress lines on stderr (long stages), the summary on stdout."""

    def __init__(self, quiet: bool, verbose: bool):
        self.quiet, self.verbose = quiet, verbose
        self.t0 = time.perf_counter()
        self._last_progress = -math.inf

    def stage(self, msg: str) -> None:
        if not self.quiet:
            print(f"[{time.perf_counter() - self.t0:6.1f} s] {msg}", file=sys.stderr, flush=True)

    def progress(self, msg: str, every: float = 2.0) -> None:
        """A stage line at most every ``every`` seconds (the search and the simulation call this often)."""
        now = time.perf_counter()
        if now - self._last_progress > every:
            self._last_progress = now
            self.stage(msg)

    def detail(self, msg: str) -> None:
        if self.verbose and not self.quiet:
            print(f"           {msg}", file=sys.stderr, flush=True)


def build_arg_parser() -> ArgumentParser:
    """The run CLI's options (the README's CLI reference lists them)."""
    p = ArgumentParser(prog="python -m tai_drake.run", description=__doc__.splitlines()[0])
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


def main(argv: list[str] | None = None) -> int:
    """``python -m tai_drake.run``; returns the exit code (0 plan, 1 no plan, 2 bad input, 130 interrupted)."""
    parser = build_arg_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse printed its one-line message; bad usage is exit code 2
        return int(e.code or 0)
    try:
        check_positive(args.iterations, "--iterations")
        check_positive(args.time_budget, "--time-budget")
        check_seed(args.seed)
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
        _check_output_paths(args, scenario)
        if args.check:
            return check_inputs(scenario, start, args)
        return run(scenario, start, args, saved=saved)
    except ScenarioError as e:
        return fail(str(e))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def load_saved_plan(path: str, scenario: Scenario):
    """A plan file with its joint trajectories, for this scenario's objects, or a ScenarioError naming it."""
    import json

    from tai_drake.planning.motion_plan import StepMotion
    from tai_drake.planning.plan import Plan, PlanFormatError

    try:
        plan = Plan.load(path, payload_loader=StepMotion.from_dict)
    except FileNotFoundError:
        raise ScenarioError(path, "--plan", "plan file not found") from None
    except PlanFormatError as e:
        raise ScenarioError(path, e.field, e.problem) from None
    except UnicodeDecodeError as e:
        raise ScenarioError(path, "--plan", f"not UTF-8 text (byte 0x{e.object[e.start]:02x} at offset "
                            f"{e.start}): not a plan file") from None
    except (OSError, ValueError, KeyError, TypeError, IndexError, RecursionError) as e:
        what = f"not JSON: {e.msg}, line {e.lineno}" if isinstance(e, json.JSONDecodeError) else (
            f"{type(e).__name__}: {e}")
        raise ScenarioError(path, "--plan", f"not a readable plan file ({what})") from None
    if not plan.steps:
        raise ScenarioError(path, "steps", "the plan has no steps to execute")
    expected, got = set(scenario.initial().names), set(plan.steps[0].state_before.names)
    if got != expected:
        raise ScenarioError(path, "steps[0].state_before.objects",
                            f"objects {sorted(got)} are not the scenario's {sorted(expected)}")
    if any(s.payload is None for s in plan.steps):
        raise ScenarioError(path, "steps[].payload", "a step has no joint trajectory (a plan from the search "
                            "alone, before realisation, cannot be executed)")
    return plan


def _check_meshcat_wait(args) -> None:
    wait = args.meshcat_wait
    if wait is None:
        return
    if not args.meshcat:
        raise ScenarioError("<command line>", "--meshcat-wait", "only means something with --meshcat")
    if not math.isfinite(wait) or wait < 0:
        raise ScenarioError("<command line>", "--meshcat-wait", f"must be a number of seconds >= 0, got {wait}")


def _check_output_paths(args, scenario: Scenario) -> None:
    """--out, --json and --html checked before the search and simulation, not found unwritable after them."""
    from tai_drake.output_paths import output_path_problem

    out = Path(args.out or Path("out") / scenario.name)
    for option, path, directory in (("--out", out, True), ("--json", args.json, False),
                                    ("--html", args.html, False)):
        problem = output_path_problem(path, directory=directory) if path else None
        if problem:
            raise ScenarioError("<command line>", option, f"{path}: {problem}")


def _check_start(world, state: State, source: str) -> None:
    from tai_drake.world.kinematics import Kinematics

    world.set_robot_positions(world.robot_q(state.base, state.torso))
    world.set_state(state)
    bad = [f"{c.a} touches {c.b} ({c.depth * 1000:.1f} mm)" for c in world.contacts()]
    bad += [f"{n} is not supported" for n in world.movable if not world.is_supported(n)]
    if Kinematics(world).collision_reason(world.robot_positions()):
        bad.append("the robot collides in its start pose")
    if bad:
        raise ScenarioError(source, "initial_state", "start state is not valid: " + "; ".join(bad))


def check_inputs(scenario: Scenario, start: State, args) -> int:
    """``--check``: everything ``run`` reads, validated as ``run`` would, without learning or planning."""
    from tai_drake.learning.pipeline import check_demonstrations

    world = build_world(scenario)
    _check_start(world, start, args.plan or args.initial_state or scenario.source)
    n = check_demonstrations(scenario)
    if not args.quiet:
        print(f"{scenario.source}: valid ({len(scenario.objects)} objects, {n} demonstrations, "
              + (f"the plan {args.plan}" if args.plan else "the start state") + " checked)")
    return 0


def run(scenario: Scenario, start: State, args, *, saved=None) -> int:
    """Learn or load, plan (or take ``saved``), execute, write the results and replay; returns the exit code."""
    from tai_drake.learning.pipeline import learn_or_load
    from tai_drake.visualization.live_view import keep_serving, open_meshcat

    rep = Reporter(args.quiet, args.verbose)
    seed = scenario.planner.seed if args.seed is None else args.seed
    out = Path(args.out or Path("out") / scenario.name)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    meshcat = open_meshcat(live=args.meshcat)
    if args.meshcat:
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
        rep.stage("Meshcat draws the plan's gripper path magenta, its base path blue, the goal poses as green "
                  "ghosts (the replay's legend names every colour)")

    t = time.perf_counter()
    rep.stage(f"building the Drake world of {scenario.name}")
    world = build_world(scenario)
    _check_start(world, start, args.plan or args.initial_state or scenario.source)
    timings["world_s"] = time.perf_counter() - t
    _frame_task(meshcat, scenario, start)

    t = time.perf_counter()
    rep.stage("learning the task and action models")
    learned, cached = learn_or_load(scenario, world, rng=np.random.default_rng(seed), progress=rep.detail,
                                    cache=not args.no_cache)
    timings["learn_s"] = time.perf_counter() - t
    rep.stage(f"model {'loaded from cache' if cached else 'learned'}: actions {', '.join(learned.skills)}")

    from tai_drake.improvise import execute_saved, improvise
    from tai_drake.visualization.plan_drawing import DEMO_LEGEND, PLAN_LEGEND, draw_plan, kinematic_playback

    iterations = args.iterations or scenario.planner.iterations
    budget = args.time_budget if args.time_budget is not None else scenario.planner.time_budget_s
    rounds = 1 + scenario.planner.regrow_rounds
    def simulation_progress(t: float, t_end: float) -> None:
        rep.progress(f"  simulated {t:.1f} of {t_end:.1f} s")

    def announce(plan) -> None:
        rep.stage(f"plan: {len(plan.steps)} steps, Psi {plan.psi_start:.3f} -> {plan.psi_final:.3f}"
                  f" ({'complete' if plan.complete else 'partial' if plan.partial else 'no improvement'})")
        for i, s in enumerate(plan.steps, 1):
            rep.stage(f"  {i}. move {s.action} relative to {s.template}")
        draw_plan(meshcat, world, plan, learned)  # the live view shows the plan before the simulation
        if plan.steps and not args.no_simulate:
            rep.stage("executing the plan in Drake's simulator" + (" in real time (live in Meshcat)"
                                                                   if args.meshcat else ""))

    if saved is not None:
        rep.stage(f"the saved plan {args.plan}: {len(saved.steps)} steps"
                  + ("" if args.no_simulate else ", executing it in Drake's simulator"))
        draw_plan(meshcat, world, saved, learned)
        outcome = execute_saved(scenario, world, learned, saved, simulate=not args.no_simulate, meshcat=meshcat,
                                simulation_progress=simulation_progress, realtime=args.meshcat)
    else:
        rep.stage(f"searching ({iterations} iterations, up to {scenario.planner.retrieve_attempts_max} retrieval "
                  "attempts" + ("" if budget is None else f", capped at {budget:g} s") + ")")
        def progress(it: int, best: float) -> None:
            rep.progress(f"  iteration {it} (of up to {iterations * rounds}), best value {best:.3f}")

        outcome = improvise(scenario, world, learned, start, seed=seed, iterations=iterations,
                            time_budget=budget, simulate=not args.no_simulate, meshcat=meshcat,
                            progress=progress, on_plan=announce, simulation_progress=simulation_progress,
                            realtime=args.meshcat)
    plan, problem, execution = outcome.plan, outcome.problem, outcome.execution
    timings.update(outcome.timings)
    plan_path = plan.save(out / "plan.json")
    if execution is not None:
        rep.detail(execution.summary())
    else:
        kinematic_playback(scenario, plan, meshcat, start=start, q_start=problem.q_start)
    legend = PLAN_LEGEND
    demos_drawn = 0
    if args.demos:
        from tai_drake.demos.format import load_demonstration
        from tai_drake.learning.pipeline import learning_inputs
        from tai_drake.visualization.plan_drawing import draw_demonstrations

        files = learning_inputs(scenario).task_files
        demos_drawn = draw_demonstrations(meshcat, {f.stem: load_demonstration(f)[0] for f in files})
        legend = PLAN_LEGEND + DEMO_LEGEND
        rep.detail(f"drew {demos_drawn} demonstrations into the replay")
    html = Path(args.html) if args.html else out / "replay.html"
    rep.stage("writing the replay")
    html_written = _write_replay(meshcat, html, legend, f"{scenario.name}: {_plan_title(plan)}", rep)
    rep.stage(f"replay written to {html_written}")
    if not args.meshcat:
        meshcat = None  # the quiet local server stops with its last reference (live_view)
    final_sim = execution.final_state if execution is not None else None
    success_relations = outcome.success_relations
    psi_sim = None if final_sim is None else problem.score(final_sim)
    result_doc = {
        "scenario": scenario.name,
        "scenario_file": str(scenario.source),
        "seed": seed,
        "feasible": bool(plan.feasible),
        "complete": bool(plan.complete),
        "partial": bool(plan.partial),
        "steps": [{"object": s.action, "reference": s.template,
                   "goal_pose": {"xyz": s.goal_pose.translation().round(4).tolist(),
                                 "rpy_deg": np.degrees(s.goal_pose.rotation().ToRollPitchYaw().vector()).round(2).tolist()}}
                  for s in plan.steps],
        "psi_start": plan.psi_start,
        "psi_final_planned": plan.psi_final,
        "psi_final_simulated": psi_sim,
        "success_relations": success_relations,
        "execution": None if execution is None else {
            "succeeded": bool(execution.succeeded), "diverged": bool(execution.diverged),
            "reason": execution.failure,
            "unplanned_contacts": [f"{c.robot_body} - {c.other}" for c in execution.contacts],
            "object_errors": {k: {"position_m": e.position, "angle_deg": e.angle_deg}
                              for k, e in execution.object_errors.items()},
            "knocked_over": list(execution.knocked_over), "wall_time_s": execution.wall_time},
        "search": plan.stats,
        "time_cap": None if budget is None or saved is not None else {
            "seconds": budget, "cut": outcome.time_cap_cut},
        "queries": outcome.queries(world),
        "profile": outcome.profile(world),
        "timings": timings,
        "model_cached": cached,
        "plan_file": str(plan_path),
        "replayed_plan": args.plan,  # the saved plan executed instead of a search (--plan), else None
        "html": str(html_written),
        "html_demonstrations": demos_drawn,
    }
    json_path = Path(args.json) if args.json else out / "result.json"
    from tai_drake.demos.format import write_json_atomic

    write_json_atomic(json_path, result_doc)
    if not args.quiet:
        print(summary_text(result_doc))
        print(f"result: {json_path}")
    if args.meshcat:
        keep_serving(meshcat, args.meshcat_wait)
    produced = bool(plan.steps) or plan.complete
    return 0 if produced else 1


def _frame_task(meshcat, scenario: Scenario, start: State) -> None:
    """Meshcat's camera on the robot and every object of the scenario (live view and replay alike)."""
    from tai_drake.visualization.replay_page import show_camera, task_camera

    points = np.array([start.pose(n).translation() for n in start.names])
    show_camera(meshcat, task_camera((start.base.x, start.base.y), points))


def _plan_title(plan) -> str:
    kind = "complete plan" if plan.complete else "partial plan" if plan.partial else "no plan"
    return f"{kind}, " + (" then ".join(f"{s.action} to {s.template}" for s in plan.steps) or "no steps")


def _write_replay(meshcat, html: Path, legend, title: str, rep: Reporter) -> Path:
    from tai_drake.visualization.plan_drawing import write_replay

    return write_replay(meshcat, html, legend, title=title, progress=lambda msg: rep.progress(f"  {msg}"))


def summary_text(doc: dict) -> str:
    """The run's result document as the CLI prints it: plan steps, Psi, relations, timings."""
    lines = [f"{doc['scenario']} (seed {doc['seed']}): "
             + ("complete plan" if doc["complete"] else "partial plan" if doc["partial"] else "no plan")]
    for i, s in enumerate(doc["steps"], 1):
        xyz = ", ".join(f"{v:+.2f}" for v in s["goal_pose"]["xyz"])
        lines.append(f"  {i}. move {s['object']} relative to {s['reference']} -> ({xyz})")
    sim = doc["psi_final_simulated"]
    cap = doc.get("time_cap")
    if cap and cap["cut"]:
        lines.append(f"  the {cap['seconds']:g} s time cap cut the {' and '.join(cap['cut'])}: "
                     "the plan is the best found by then")
    lines.append(f"  Psi start {doc['psi_start']:.3f}, planned final {doc['psi_final_planned']:.3f}"
                 + (f", simulated final {sim:.3f}" if sim is not None else ""))
    if doc["execution"] is not None:
        e = doc["execution"]
        lines.append("  execution: " + ("ok" if e["succeeded"] else f"failed ({e['reason']})"))
    rel = doc["success_relations"]
    if rel:
        lines.append("  success relations: " + ", ".join(f"{k} {'yes' if v else 'no'}" for k, v in rel.items()))
    lines.append("  timings: " + ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in doc["timings"].items()))
    stages = doc.get("profile", {}).get("stages", {})
    if stages:
        lines.append("  planning: " + ", ".join(f"{k} {v['s']:.1f} s ({v['n']})" for k, v in stages.items()))
    if doc["html"]:
        lines.append(f"  replay: {doc['html']}")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
