"""Open loop against closed loop on the same disturbed trials, side by side.

Reads two evaluation directories written by ``python -m tai_drake.evaluate ... --simulate --disturb K``,
one with ``--open-loop`` and one with ``--closed-loop`` (same scenario, seed and disturbances: they depend
on the trial's seed and first plan only), and prints per trial the disturbance, both outcomes and what the
closed loop did, then the outcome counts of the trials both ran and the re-planning times (median, p90,
max of the re-plans that planned). ``--markdown F`` also writes the table.

    python benchmarks/closed_loop.py OUT_OPEN OUT_CLOSED [--markdown F.md]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def _rows(directory: Path) -> dict[int, dict]:
    path = directory / "results.json"
    if path.is_file():
        return {r["index"]: r for r in json.loads(path.read_text())["trials"]}
    return {r["index"]: r for r in map(json.loads, (directory / "trials.jsonl").read_text().splitlines()) if r}


def _struck(row: dict) -> str:
    ex = row.get("execution") or {}
    return "; ".join(d["summary"] for d in ex.get("disturbances", [])) or "-"


def _loop(row: dict) -> str:
    return ((row.get("execution") or {}).get("closed_loop") or {}).get("summary", "-")


def _replans(rows: dict[int, dict]) -> list[dict]:
    """The re-plans that planned (a new plan or none), as recorded."""
    return [p for r in rows.values() for p in ((r.get("execution") or {}).get("closed_loop") or {}).get("replans", [])
            if p["outcome"] in ("new plan", "no plan")]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("open_loop", type=Path)
    p.add_argument("closed_loop", type=Path)
    p.add_argument("--markdown", type=Path)
    args = p.parse_args()
    a, b = _rows(args.open_loop), _rows(args.closed_loop)
    both = sorted(set(a) & set(b))
    lines = ["| trial | disturbance | open loop | closed loop | what the closed loop did |", "|---:|---|---|---|---|"]
    for i in both:
        lines.append(f"| {i} | {_struck(b[i])} | {a[i]['outcome']} | {b[i]['outcome']} | {_loop(b[i])} |")
    counts = {name: {o: sum(rows[i]["outcome"] == o for i in both) for o in ("success", "partial", "failure",
                                                                               "no_plan", "error")}
              for name, rows in (("open loop", a), ("closed loop", b))}
    lines += ["", f"{len(both)} trials run both ways:", ""]
    lines += [f"- {name}: " + ", ".join(f"{o} {n}" for o, n in c.items()) for name, c in counts.items()]
    replans = _replans({i: b[i] for i in both})
    times = [p["planning_s"] for p in replans]
    if times:
        methods = {m: sum(p.get("method", "search") == m for p in replans) for m in ("repair", "search")}
        lines.append(f"- re-planning ({len(times)} re-plans, {methods['repair']} by plan repair, "
                     f"{methods['search']} by search; the evaluation's own timings): median "
                     f"{np.median(times):.2f} s, p90 {np.percentile(times, 90):.2f} s, max {max(times):.2f} s")
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        args.markdown.write_text(text + "\n")


if __name__ == "__main__":
    main()
