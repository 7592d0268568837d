"""``python -m tai_drake.evaluate SCENARIO.yaml --trials 50``: the paper's evaluation protocol, in parallel.

Learn once (or load the cached model) and save it to OUT/model.json; draw trial i's start state from
``default_rng([seed, i])`` within the scenario's sampling ranges; improvise (and with --simulate execute)
in worker processes or on Ray; classify each final state against the success relations (success, partial,
failure, no_plan, error). Writes OUT/trials.jsonl as trials finish, then results.json, results.md and
results.png. Exit codes: 0 done, 2 bad input, 130 interrupted (continue with --resume).
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

from tai_drake.cli.common import (
    Reporter,
    build_world,
    check_positive_options,
    check_seed,
    command_main,
    doc_parser,
)


def build_arg_parser(prog: str = "python -m tai_drake.evaluate"):
    """The evaluation CLI's options (the README's CLI reference lists them)."""
    p = doc_parser(__doc__, prog)
    p.add_argument("scenario", help="scenario YAML file (see scenarios/)")
    p.add_argument("--trials", type=int, default=50, help="number of trials (default 50)")
    p.add_argument("--seed", type=int, default=None, help="evaluation seed (default: the scenario's planner.seed)")
    p.add_argument("--simulate", action="store_true", help="execute each plan in Drake's simulator and judge "
                   "the simulated final state (default: the planned final state)")
    p.add_argument("--out", metavar="DIR", default=None, help="output directory (default: out/<scenario>-eval)")
    p.add_argument("--workers", type=int, default=None, help="parallel workers (default: os.cpu_count())")
    p.add_argument("--backend", choices=("process", "ray"), default="process",
                   help="process: spawned local processes; ray: Ray actors (pip install -e \".[ray]\")")
    p.add_argument("--ray-address", metavar="ADDR", default=None,
                   help="connect to this Ray cluster (e.g. auto, ray://head:10001); default: start a local Ray")
    p.add_argument("--resume", action="store_true", help="keep the finished trials in OUT/trials.jsonl, run the rest")
    p.add_argument("--only", metavar="I,J,...", default=None,
                   help="run only these trials (indices below --trials, each drawn as in the whole run); the "
                   "others stay missing until a --resume without --only runs them")
    p.add_argument("--overwrite", action="store_true",
                   help="start over in an OUT that holds finished trials (without it, or --resume, they are kept "
                   "and the run refused)")
    p.add_argument("--iterations", type=int, default=None, help="search iterations K per trial (default: planner.iterations)")
    p.add_argument("--time-budget", type=float, default=None, metavar="S",
                   help="wall-clock cap on each trial's whole planning in s, held within 10%% (0.2 s under 2 s "
                   "caps; default: planner.time_budget_s, none); the iteration and retrieval budgets decide the "
                   "plan, a cap makes it depend on the machine's speed")
    p.add_argument("--disturb", type=int, default=0, metavar="K",
                   help="with --simulate: K disturbances strike each trial's execution, drawn from its seed (a "
                   "task object moved, the held object taken, a door swung back; open loop), recorded per row")
    loop = p.add_mutually_exclusive_group()
    loop.add_argument("--closed-loop", dest="closed_loop", action="store_true", default=False,
                      help="with --simulate: watch each execution against its plan (through tracker noise) and "
                      "improvise again from the observed state after a deviation; rows record every re-plan")
    loop.add_argument("--open-loop", dest="closed_loop", action="store_false",
                      help="with --simulate: execute each plan as planned (the default); run both ways into two "
                      "--out directories to compare the same disturbed trials")
    p.add_argument("--no-cache", action="store_true", help="relearn even if a cached model matches")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--quiet", action="store_true", help="print only errors and the summary (no progress)")
    g.add_argument("--verbose", action="store_true", help="print details (the learner's, Drake's) too")
    return p


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt  # SIGTERM ends the run as Ctrl-C does: workers stopped, trials.jsonl whole


def main(argv: list[str] | None = None, prog: str = "python -m tai_drake.evaluate") -> int:
    """``python -m tai_drake.evaluate``; returns the exit code (2 on bad input, 130 when interrupted)."""
    return command_main(build_arg_parser(prog), argv, _checked_evaluation, _input_errors,
                        interrupted="\ninterrupted; finished trials are in trials.jsonl (continue with --resume)")


def _input_errors() -> tuple[type[Exception], ...]:
    from tai_drake.demos.teacher_settings import GenerationError
    from tai_drake.evaluation import BackendError, OutputDirError, ResumeError
    from tai_drake.scenario import ScenarioError

    return ScenarioError, BackendError, OutputDirError, ResumeError, GenerationError


def _checked_evaluation(args) -> int:
    """The options and the scenario checked, then the evaluation, SIGTERM ending it as Ctrl-C does."""
    from tai_drake.scenario import ScenarioError, load_scenario

    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        check_positive_options(args, ("trials", "workers", "iterations", "time_budget"))
        check_seed(args.seed)
        check_seed(args.disturb, "--disturb")
        if args.disturb and not args.simulate:
            raise ScenarioError("<command line>", "--disturb", "only with --simulate (disturbances strike the execution)")
        if args.closed_loop and not args.simulate:
            raise ScenarioError("<command line>", "--closed-loop", "only with --simulate (it watches the execution)")
        if args.ray_address and args.backend != "ray":
            raise ScenarioError("<command line>", "--ray-address", "only with --backend ray")
        if args.resume and args.overwrite:
            raise ScenarioError("<command line>", "--overwrite", "not with --resume")
        args.only = trial_indices(args.only, args.trials)
        return evaluate_cli(load_scenario(args.scenario), args)
    finally:
        signal.signal(signal.SIGTERM, previous)


def trial_indices(text: str | None, trials: int) -> tuple[int, ...] | None:
    """``--only``'s trials, sorted and without repeats (None: all of them)."""
    from tai_drake.scenario import ScenarioError

    if text is None:
        return None
    try:
        indices = sorted({int(part) for part in text.split(",") if part.strip()})
    except ValueError:
        raise ScenarioError("<command line>", "--only",
                            f"not a list of trial indices: {text!r} (e.g. 4,14,17)") from None
    if not indices or indices[0] < 0 or indices[-1] >= trials:
        raise ScenarioError("<command line>", "--only", f"{text!r}: trial indices run from 0 to {trials - 1} "
                            f"(--trials {trials})")
    return tuple(indices)


def evaluate_cli(scenario, args) -> int:
    """Learn or load once, run the trials on the chosen backend and write the report; returns the exit code."""
    from tai_drake.evaluation import (
        MODEL_FILE,
        RunInfo,
        WorkerSetup,
        check_output_dir,
        default_workers,
        evaluate,
        make_backend,
    )
    from tai_drake.evaluation.backends import import_ray
    from tai_drake.evaluation.report import budget_text, replan_budget_text
    from tai_drake.evaluation.sampling import draw_trial_start
    from tai_drake.learning.learned import LearnedTask
    from tai_drake.learning.pipeline import learn_or_load

    if args.backend == "ray":
        import_ray()  # fail before learning, not after
    rep = Reporter("tai_drake.evaluate")
    seed = scenario.planner.seed if args.seed is None else args.seed
    out = Path(args.out or Path("out") / f"{scenario.name}-eval")
    check_output_dir(out, resume=args.resume, overwrite=args.overwrite)  # before any work
    rep.stage(f"building the Drake world of {scenario.name}; drawing the first trial's start state")
    world = build_world(scenario)
    draw_trial_start(scenario, world, seed, 0)  # sampling ranges that give no start fail here, not per trial
    out.mkdir(parents=True, exist_ok=True)
    model_path = out / MODEL_FILE

    resumed_model = False
    if args.resume and model_path.is_file():
        try:
            LearnedTask.load(model_path)  # readable, or relearn here rather than fail in every worker
            resumed_model = True
            rep.stage(f"resuming: the model of the interrupted run, {model_path}")
        except (ValueError, KeyError, TypeError, OSError) as e:
            rep.stage(f"resuming: {model_path} is unreadable ({type(e).__name__}); learning it again "
                      "(the finished trials are kept)")
    if not resumed_model:
        rep.stage(f"learning the task and action models of {scenario.name} (once, for all trials)")
        learned, cached = learn_or_load(scenario, world, progress=rep.detail,
                                        cache=not args.no_cache)
        learned.save(model_path)
        rep.stage(f"model {'loaded from cache' if cached else 'learned'}: actions {', '.join(learned.skills)}"
                  f" -> {model_path}")

    workers = args.workers or (default_workers() if args.backend == "process" else None)
    info = RunInfo(scenario=scenario.name, scenario_file=str(Path(scenario.source).resolve()), seed=seed,
                   simulate=args.simulate, iterations=args.iterations or scenario.planner.iterations,
                   time_budget_s=args.time_budget if args.time_budget is not None else scenario.planner.time_budget_s,
                   trials=args.trials,
                   backend=args.backend, workers=workers or 0, model=str(model_path.resolve()), disturb=args.disturb,
                   closed_loop=args.closed_loop,
                   replan_iterations=scenario.planner.replan_iterations if args.closed_loop else None)
    setup = WorkerSetup(info.scenario_file, info.model)
    backend = make_backend(args.backend, setup, workers=workers, address=args.ray_address)
    rep.stage((f"{len(args.only)} of {args.trials} trials ({', '.join(map(str, args.only))})" if args.only
               else f"{args.trials} trials") + f" on the {args.backend} backend"
              + (f" ({workers} workers)" if workers else "") + f", seed {seed}, "
              f"{budget_text(info.iterations, info.time_budget_s)} per search"
              + (", simulated" if args.simulate else "")
              + (", closed loop" + replan_budget_text(info.replan_iterations) if args.closed_loop else ""))
    result = evaluate(out, info, backend, resume=args.resume, overwrite=args.overwrite,
                      indices=args.only, progress=not args.quiet)
    from tai_drake.evaluation import summary_text

    print(summary_text(scenario.name, result.summary))
    print(f"results: {result.files.results_json}, {result.files.results_md}, {result.files.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
