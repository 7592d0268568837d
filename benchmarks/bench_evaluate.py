"""The real evaluation protocol on one scenario: outcome counts and planning time over N trials.

Runs exactly what ``python -m tai_drake.evaluate`` runs (learn or load the cached model once, spawned
workers, the real search, optional Drake execution) and prints the figures the paper reports: success /
partial / failure / no_plan / error counts, median and p90 planning time, the wall time of the whole run
and the throughput (trials per minute).

    python benchmarks/bench_evaluate.py [--scenario scenarios/task1_box_lid.yaml] [--trials 10] [--workers N]
        [--seed 0] [--iterations K] [--time-budget S] [--simulate] [--backend process|ray] [--out DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default=str(ROOT / "scenarios" / "task1_box_lid.yaml"))
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--iterations", type=int, default=None)
    p.add_argument("--time-budget", type=float, default=None)
    p.add_argument("--simulate", action="store_true")
    p.add_argument("--backend", choices=("process", "ray"), default="process")
    p.add_argument("--out", default=None, help="output directory (default: a temporary one)")
    a = p.parse_args()

    import json

    from tai_drake.cli.evaluate import main as evaluate_main

    out = Path(a.out or tempfile.mkdtemp(prefix="bench_evaluate_"))
    argv = [a.scenario, "--trials", str(a.trials), "--seed", str(a.seed), "--out", str(out),
            "--backend", a.backend, "--quiet"]
    for flag, value in (("--workers", a.workers), ("--iterations", a.iterations), ("--time-budget", a.time_budget)):
        if value is not None:
            argv += [flag, str(value)]
    if a.simulate:
        argv.append("--simulate")
    t0 = time.perf_counter()
    rc = evaluate_main(argv)
    wall = time.perf_counter() - t0
    if rc != 0:
        return rc
    from tai_drake.evaluation.report import budget_text

    doc = json.loads((out / "results.json").read_text())
    s, run = doc["summary"], doc["run"]
    n = s["trials"]

    def secs(v):
        return "-" if v is None else f"{v:.2f} s"

    print()
    print(f"bench_evaluate: {run['scenario']}, {n} trials, {run['backend']} backend, {run['workers']} workers, "
          f"{budget_text(run['iterations'], run['time_budget_s'])}, "
          f"{'simulated' if run['simulate'] else 'planned'} final states")
    print("  outcomes: " + ", ".join(f"{o} {s[o]}" for o in ("success", "partial", "failure", "no_plan", "error")))
    print(f"  success rate {s['success_rate']:.0%}")
    print(f"  planning time: median {secs(s['median_plan_time_s'])}, p90 {secs(s['p90_plan_time_s'])}, "
          f"mean {secs(s['mean_plan_time_s'])}, max {secs(s['max_plan_time_s'])}")
    print(f"  wall time {wall:.1f} s (learning/loading included), {60 * n / wall:.1f} trials/min")
    print(f"  files: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
