"""Simulation speed and outcomes: the scenario's simulation settings against candidate ones, in one run.

    python benchmarks/bench_simulation.py [--tasks task1_box_lid ...] [--repeats 2] [--step 0.003] [--monitor 0.02]
    python benchmarks/bench_simulation.py --plans OUT/plans --tasks task1_box_lid [--workers 2] [--out F.jsonl]

Timing (the default): per task, the plan of the scenario's own start state (what the README's first command
plans, seed = planner.seed, the shipped model), simulated with each setting in alternating order (old, new,
new, old, ...) so both see the same machine. Prints wall time / simulated time per setting and their ratio.
Run it alone.

Outcomes (``--plans``, an evaluation's ``OUT/plans`` directory of ``trial_NNN.json``): every saved plan is
simulated with both settings; prints per plan whether the outcome (execution succeeded, success relations)
is the same and how far each object's simulated final pose moved between the settings. ``--workers``
simulates plans in parallel (then the times are not for comparison with a lone run; the ratio per plan still
is, as both settings of a plan run in the same worker back to back).

"before": the scenario's ``simulation`` section (a 2 ms SAP step, checks every 10 ms). "now": the candidate,
the same with ``--step`` (s) and ``--monitor`` (s, ``simulation.monitor_period_s``), 3 ms and 20 ms unless given.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

import numpy as np  # noqa: E402
from pydrake.multibody.plant import MultibodyPlantConfig  # noqa: E402

from tai_drake.execution.plan_conversion import execution_plan_from  # noqa: E402
from tai_drake.execution.simulate import execute  # noqa: E402
from tai_drake.improvise import improvise  # noqa: E402
from tai_drake.learning.pipeline import learn_or_load  # noqa: E402
from tai_drake.planning.motion_plan import StepMotion  # noqa: E402
from tai_drake.planning.plan import Plan  # noqa: E402
from tai_drake.scenario import Scenario, SimulationSpec, load_scenario  # noqa: E402
from tai_drake.success import check_success  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TASKS = ("task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet")


def candidate(spec: SimulationSpec, step: float, monitor: float) -> SimulationSpec:
    """The scenario's simulation settings with another time step and monitor period."""
    cfg = MultibodyPlantConfig(time_step=step, discrete_contact_approximation=spec.plant_config.discrete_contact_approximation)
    return dataclasses.replace(spec, plant_config=cfg, monitor_period_s=monitor)


def with_simulation(scenario: Scenario, spec: SimulationSpec) -> Scenario:
    return dataclasses.replace(scenario, simulation=spec)


def simulate(scenario: Scenario, world: PlanningWorld, plan: Plan) -> dict:
    exec_plan = execution_plan_from(plan, world)
    t = time.perf_counter()
    r = execute(scenario, exec_plan, record=False)
    wall = time.perf_counter() - t
    start = plan.steps[0].state_before
    relations = check_success(scenario, r.final_state, start, world=world)
    return {"wall_s": wall, "sim_s": r.sim_time, "succeeded": bool(r.succeeded), "failure": r.failure,
            "relations": relations, "all_relations": bool(relations) and all(relations.values()),
            "final": {n: r.final_state.pose(n).translation().tolist() for n in r.final_state.names},
            "errors_mm": {n: 1000 * e.position for n, e in r.object_errors.items()},
            "tracking_mrad": 1000 * max(r.tracking_error_max[j] for j in r.tracking_error_max
                                        if "finger" not in j)}


def compare(old: dict, new: dict) -> dict:
    moved = {n: 1000 * float(np.linalg.norm(np.subtract(new["final"][n], old["final"][n]))) for n in old["final"]}
    return {"same_outcome": (old["succeeded"], old["relations"]) == (new["succeeded"], new["relations"]),
            "moved_mm": max(moved.values()), "moved_object": max(moved, key=moved.get),
            "speedup": (old["wall_s"] / old["sim_s"]) / (new["wall_s"] / new["sim_s"])}


# ------------------------------------------------------------------------------------------ timing


def timing(tasks: list[str], repeats: int, step: float, monitor: float) -> None:
    print("| task | setting | simulated (s) | wall (s) | wall / simulated | outcome | max tracking (mrad) |")
    print("|---|---|---:|---:|---:|---|---:|")
    summary = []
    for task in tasks:
        scenario = load_scenario(ROOT / "scenarios" / f"{task}.yaml")
        world = PlanningWorld(scenario)
        seed = scenario.planner.seed
        learned, _ = learn_or_load(scenario, world)
        plan = improvise(scenario, world, learned, scenario.initial(), seed=seed).plan
        settings = {"before": scenario, "now": with_simulation(scenario, candidate(scenario.simulation, step, monitor))}
        runs: dict[str, list[dict]] = {k: [] for k in settings}
        order = ["before", "now"]
        for i in range(repeats):
            for name in order if i % 2 == 0 else order[::-1]:
                runs[name].append(simulate(settings[name], world, plan))
        ratios = {}
        for name, rs in runs.items():
            per = [r["wall_s"] / r["sim_s"] for r in rs]
            ratios[name] = float(np.median(per))
            r = rs[0]
            print(f"| {task} | {name} | {r['sim_s']:.1f} | {np.median([x['wall_s'] for x in rs]):.1f} | "
                  f"{ratios[name]:.3f} | {'success' if r['succeeded'] and r['all_relations'] else 'FAIL ' + r['failure']} "
                  f"| {r['tracking_mrad']:.1f} |", flush=True)
        c = compare(runs["before"][0], runs["now"][0])
        summary.append((task, ratios["before"] / ratios["now"], c))
    print()
    for task, speedup, c in summary:
        print(f"{task}: {speedup:.2f}x faster (median of {repeats} each); same outcome: {c['same_outcome']}; "
              f"final poses within {c['moved_mm']:.2f} mm ({c['moved_object']})")


# ------------------------------------------------------------------------------------------ outcomes

_worker: dict = {}


def _init(task: str, step: float, monitor: float) -> None:
    scenario = load_scenario(ROOT / "scenarios" / f"{task}.yaml")
    _worker.update(old=scenario, world=PlanningWorld(scenario),
                   new=with_simulation(scenario, candidate(scenario.simulation, step, monitor)))


def _one(path: str) -> dict:
    plan = Plan.load(path, payload_loader=StepMotion.from_dict)
    old = simulate(_worker["old"], _worker["world"], plan)
    new = simulate(_worker["new"], _worker["world"], plan)
    return {"plan": Path(path).name, "before": old, "now": new, **compare(old, new)}


def outcomes(task: str, plans_dir: Path, workers: int, out: Path | None, step: float, monitor: float) -> int:
    files = sorted(str(p) for p in plans_dir.glob("trial_*.json"))
    if not files:
        print(f"error: {plans_dir}: no trial_*.json plans", file=sys.stderr)
        return 2
    done = set()
    if out is not None and out.exists():
        done = {json.loads(line)["plan"] for line in out.read_text().splitlines() if line.strip()}
    todo = [f for f in files if Path(f).name not in done]
    print(f"{task}: {len(files)} plans in {plans_dir}, {len(done)} already in {out}, {workers} workers", flush=True)
    rows = []
    with ProcessPoolExecutor(workers, initializer=_init, initargs=(task, step, monitor)) as pool:
        for row in pool.map(_one, todo):
            rows.append(row)
            if out is not None:
                with out.open("a") as f:
                    f.write(json.dumps(row) + "\n")
            b, n = row["before"], row["now"]
            print(f"{row['plan']}: before {'ok' if b['succeeded'] else 'FAIL'} {b['wall_s']:.1f} s, now "
                  f"{'ok' if n['succeeded'] else 'FAIL'} {n['wall_s']:.1f} s ({row['speedup']:.2f}x), "
                  f"same outcome {row['same_outcome']}, moved {row['moved_mm']:.2f} mm ({row['moved_object']})",
                  flush=True)
    if out is not None:
        rows = [json.loads(line) for line in out.read_text().splitlines() if line.strip()]
    succeeded_before = [r for r in rows if r["before"]["succeeded"] and r["before"]["all_relations"]]
    kept = [r for r in succeeded_before if r["now"]["succeeded"] and r["now"]["all_relations"]]
    print(f"\n{task}: {len(rows)} plans; succeeded before {len(succeeded_before)}, of them now {len(kept)}; "
          f"same outcome {sum(r['same_outcome'] for r in rows)}/{len(rows)}; final poses moved at most "
          f"{max(r['moved_mm'] for r in rows):.2f} mm (median {np.median([r['moved_mm'] for r in rows]):.2f}); "
          f"speedup median {np.median([r['speedup'] for r in rows]):.2f}x")
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    p.add_argument("--repeats", type=int, default=2, help="simulations per setting in the timing mode")
    p.add_argument("--plans", type=Path, default=None, help="an evaluation's OUT/plans: the outcomes mode")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=None, help="outcomes mode: JSON lines, appended, resumable")
    p.add_argument("--step", type=float, default=0.003, help="the candidate's time step (s)")
    p.add_argument("--monitor", type=float, default=0.02, help="the candidate's monitor period (s)")
    a = p.parse_args()
    if a.plans is not None:
        if len(a.tasks) != 1:
            p.error("--plans takes one task (--tasks NAME)")
        return outcomes(a.tasks[0], a.plans, a.workers, a.out, a.step, a.monitor)
    timing(a.tasks, a.repeats, a.step, a.monitor)
    return 0


if __name__ == "__main__":
    sys.exit(main())
