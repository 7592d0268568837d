"""Re-planning time, measured alone: every re-plan a closed-loop evaluation made, planned again from the
state it recorded.

An evaluation's rows keep each re-plan's observed state, the robot's joints and its place in the loop, so
the re-plan can be repeated exactly (``ScenarioReplanner`` with the trial's planning seed) on a quiet
machine, away from the simulations that ran beside it. Prints per re-plan the trial, the deviation, the
seconds and whether the steps are the ones the evaluation got (they must be: the budgets count attempts),
then median, p90 and max. ``--compare-search`` plans each re-plan both ways in one run, alternately: plan
repair first (as the loop does now) and tree search alone (the loop before plan repair).
``--compare-memory``: each object's step trying first the strategy that realised it in the disturbed plan
(as the loop does now) against the scenario's order. ``--compare-carry``: its carry trying first the
carry that realised it (learned, withdraw-then-carry, withdraw-drive-place) against that fixed order.
``--compare-iterations N``: the re-plan search budget of the scenario file the evaluation ran (its run.json's
``scenario_file``, not this checkout's) against N iterations per round (a re-plan that repairs does not
search: both ways give it the same plan); each re-plan's Psi and whether it completes the task are printed,
and the re-plans where the second way ends lower.
``--digests FILE``: every re-plan's plan digest (``plan_digest.rounded_digest``), so that a change meant to
be behaviour-neutral is shown to leave the re-plans as they were (run before and after, diff the files).
Evaluations that did not record the strategies and carries get them for a trial's first re-plan by
realising its saved plan again (a step realised otherwise is said so).

    python benchmarks/bench_replan.py OUT_CLOSED [--limit N] [--compare-search | --compare-memory | --compare-carry
        | --compare-iterations N] [--digests FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from plan_digest import rounded_digest  # noqa: E402

from tai_drake.execution.monitoring import MonitorTolerances  # noqa: E402
from tai_drake.improvise import ScenarioReplanner, make_problem  # noqa: E402
from tai_drake.learning.learned import LearnedTask  # noqa: E402
from tai_drake.planning.motion_plan import StepMotion  # noqa: E402
from tai_drake.planning.plan import Plan, state_from_json  # noqa: E402
from tai_drake.planning.plan_repair import RepairStep, steps_to_redo  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path, help="a closed-loop evaluation's output directory")
    p.add_argument("--limit", type=int, default=None, help="at most this many re-plans")
    p.add_argument("--compare-search", action="store_true",
                   help="also plan each re-plan by tree search alone (no plan repair), alternately in one run")
    p.add_argument("--compare-memory", action="store_true",
                   help="also plan each re-plan with the scenario's strategy order (no strategy memory)")
    p.add_argument("--compare-carry", action="store_true",
                   help="also plan each re-plan with the carries in their fixed order (no carry memory)")
    p.add_argument("--compare-iterations", type=int, default=None, metavar="N",
                   help="also plan each re-plan with N search iterations per round")
    p.add_argument("--digests", type=Path, default=None,
                   help="write each re-plan's plan digest (numbers rounded to 1e-9) to this JSON file; a "
                        "behaviour-neutral change gives the same file (compare two with diff)")
    args = p.parse_args()
    run = json.loads((args.out / "run.json").read_text())
    scenario = load_scenario(run["scenario_file"])
    world = PlanningWorld(scenario)
    learned = LearnedTask.load(args.out / "model.json")
    rows = [json.loads(line) for line in (args.out / "trials.jsonl").read_text().splitlines() if line]
    ways = [("as now", {})]
    if args.compare_search:
        ways = [("repair", {}), ("search", {"use_repair": False})]
    elif args.compare_memory:
        ways = [("memory", {}), ("no memory", {"strategy_memory": False})]
    elif args.compare_carry:
        ways = [("carry memory", {}), ("no carry memory", {"carry_memory": False})]
    elif args.compare_iterations:
        ways = [("as set", {}), (f"{args.compare_iterations} iterations", {"iterations": args.compare_iterations})]
    times: dict[str, list[float]] = {name: [] for name, _ in ways}
    digests: dict[str, dict[str, str]] = {name: {} for name, _ in ways}
    same = {name: 0 for name, _ in ways}
    ends: dict[str, list[tuple[float, bool]]] = {name: [] for name, _ in ways}  # (Psi, complete) per re-plan
    world_goals = ScenarioReplanner(scenario, world, learned, 0).world_goals
    for row in sorted(rows, key=lambda r: r["index"]):
        replans = ((row.get("execution") or {}).get("closed_loop") or {}).get("replans", [])
        for k, r in enumerate(replans):
            if r["outcome"] not in ("new plan", "no plan") or (args.limit and len(times[ways[0][0]]) >= args.limit):
                continue
            observed = state_from_json(r["observed"])
            redo = _redo(args.out, row, k, r, observed,
                         realised=(scenario, world, learned) if args.compare_memory or args.compare_carry else None,
                         world_goals=world_goals)
            cells = []
            for name, options in ways:
                planner = ScenarioReplanner(scenario, world, learned, row["planning_seed"], **options)
                t = time.perf_counter()
                plan = planner.plan(observed, np.array(r["q_robot"]), k, redo)
                times[name].append(time.perf_counter() - t)
                steps = [f"{s.action}/{s.template}" for s in plan.steps]
                same[name] += steps == r["steps"]
                digests[name][f"{row['index']}.{k}"] = rounded_digest(json.loads(json.dumps(plan.to_dict())))
                how = "repaired" if plan.stats.get("repaired") else "searched"
                ends[name].append((plan.psi_final, plan.complete))
                cells.append(f"{name} {times[name][-1]:6.2f} s {how}: {', '.join(steps) or 'no plan'} "
                             f"(Psi {plan.psi_final:.3f}{', complete' if plan.complete else ''})")
            print(f"trial {row['index']:2d} re-plan {k}: {r['deviation']['summary']:45s} " + " | ".join(cells)
                  + f"  (the evaluation: {', '.join(r['steps']) or 'no plan'})", flush=True)
    for name, _ in ways:
        ts = times[name]
        if ts:
            print(f"{name}: {len(ts)} re-plans: median {np.median(ts):.2f} s, p90 {np.percentile(ts, 90):.2f} s, "
                  f"max {max(ts):.2f} s; the same steps as in the evaluation: {same[name]}/{len(ts)}")
    if len(ways) == 2 and times[ways[0][0]]:
        (a, _), (b, _) = ways
        print(f"median ratio {b} / {a}: {np.median(times[b]) / np.median(times[a]):.2f}x")
        lower = sum(eb[0] < ea[0] - 1e-9 for ea, eb in zip(ends[a], ends[b], strict=True))
        lost = sum(ea[1] and not eb[1] for ea, eb in zip(ends[a], ends[b], strict=True))
        print(f"{b} against {a}: Psi lower in {lower}, completion lost in {lost}, of {len(ends[a])} re-plans")
    if args.digests is not None:
        args.digests.write_text(json.dumps(digests if len(ways) > 1 else digests[ways[0][0]], indent=1) + "\n")


def _redo(out: Path, row: dict, k: int, r: dict, observed, realised=None, world_goals=frozenset()
          ) -> tuple[RepairStep, ...]:
    """The old plan's steps the loop offered for repair: as recorded, else (evaluations from before plan
    repair) worked out for a trial's first re-plan from its saved plan, as the loop does; ``realised``
    (scenario, world, learned): a first re-plan's steps recorded without their strategies are worked out
    too, with the strategies and carries of the saved plan's steps realised again."""
    if r.get("redo") is not None:
        recorded = tuple(RepairStep.from_dict(d) for d in r["redo"])
        if realised is None or k > 0 or not recorded or any(s.strategy and s.carry for s in recorded):
            return recorded
    if k > 0 or not row.get("plan_file"):
        return ()
    doc = json.loads((out / "plans" / Path(row["plan_file"]).name).read_text())
    plan = Plan.from_dict(doc, payload_loader=StepMotion.from_dict) if realised else Plan.from_dict(doc)
    if realised:
        plan = _with_strategies(plan, *realised)
    kind, step = (r["recovery"] or {}).get("kind"), (r["recovery"] or {}).get("step", 0)
    first = len(plan.steps) if r["deviation"]["kind"] == "unfinished" else step + (kind == "finish")
    tol = MonitorTolerances()
    return steps_to_redo(plan.steps, first, observed, tol.position_m, tol.angle_deg, world_goals)


def _with_strategies(plan: Plan, scenario, world, learned) -> Plan:
    """The saved plan with each step's strategy: its steps realised again in order from its start by this
    checkout (a step realised otherwise than saved, by an older checkout, is said so; one that does not
    realise keeps no strategy)."""
    problem = make_problem(scenario, learned, world, plan.steps[0].state_before)
    context, steps = None, []
    for step in plan.steps:
        real = problem.realize_step(context, replace(step, payload=None))
        if not real.feasible:
            print(f"  (the saved step {step.action}/{step.template} does not realise here: no strategy)")
            steps.append(step)
            continue
        if real.payload.q.shape != step.payload.q.shape or not np.allclose(real.payload.q, step.payload.q,
                                                                            atol=1e-5):
            print(f"  (the saved step {step.action}/{step.template} realises otherwise here: "
                  f"{real.payload.strategy} strategy)")
        steps.append(replace(step, payload=real.payload))
        context = real.end_context
    return replace(plan, steps=tuple(steps))


if __name__ == "__main__":
    main()
