"""Digests of the plans ``run --no-simulate`` writes for a few tasks and seeds.

A behaviour-neutral change (a refactor) must leave every digest unchanged: run this before and after
and compare the two outputs. Plans are deterministic for a seed (budgets count iterations), so any
difference is a change in behaviour. Two digests per plan: ``plan_sha256`` of the file's bytes, and
``plan_rounded_sha256`` of its steps with every number rounded to 1e-9 (a reordered sum moves a float by
an ulp) and of its statistics without the prune reasons' wording.

    python benchmarks/plan_digest.py --out /tmp/before.json
    python benchmarks/plan_digest.py --out /tmp/after.json --compare /tmp/before.json
    python benchmarks/plan_digest.py --root ../old-checkout --out /tmp/old.json   # another checkout's code
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASKS = ("task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet")


def _rounded(x):
    if isinstance(x, float):
        return round(x, 9) + 0.0
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_rounded(v) for v in x]
    return x


def rounded_digest(plan: dict, without: tuple[str, ...] = ()) -> str:
    """``without``: fields left out of every step's motion (a change that only records something new)."""
    stats = {k: v for k, v in plan.get("stats", {}).items() if k != "pruned_by_reason"}
    steps = [s | {"payload": {k: v for k, v in s["payload"].items() if k not in without}}
             if isinstance(s.get("payload"), dict) else s for s in plan.get("steps", [])]
    body = {k: v for k, v in plan.items() if k not in ("stats", "steps")} | {"stats": stats, "steps": steps}
    return hashlib.sha256(json.dumps(_rounded(body), sort_keys=True).encode()).hexdigest()


def digest(task: str, seed: int, workdir: Path, root: Path = ROOT, without: tuple[str, ...] = ()) -> dict:
    out = workdir / f"{task}_{seed}"
    proc = subprocess.run([sys.executable, "-m", "tai_drake.run", str(root / "scenarios" / f"{task}.yaml"),
                           "--no-simulate", "--quiet", "--seed", str(seed), "--out", str(out)],
                          capture_output=True, text=True, cwd=root)
    if proc.returncode != 0:
        return {"task": task, "seed": seed, "error": proc.stderr[-500:]}
    plan = (out / "plan.json").read_bytes()
    result = json.loads((out / "result.json").read_text())
    return {"task": task, "seed": seed, "plan_sha256": hashlib.sha256(plan).hexdigest(),
            "plan_rounded_sha256": rounded_digest(json.loads(plan), without), "steps": len(result.get("steps", []))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    ap.add_argument("--out", type=Path, required=True, help="JSON file of the digests")
    ap.add_argument("--compare", type=Path, help="an earlier output: report every rounded digest that differs")
    ap.add_argument("--root", type=Path, default=ROOT, help="the checkout whose code and scenarios plan")
    ap.add_argument("--without", nargs="+", default=[], metavar="FIELD",
                    help="leave these fields of each step's motion out of the rounded digests (both runs need "
                         "the same list): a change that records something new is still behaviour-neutral")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for task in args.tasks:
            for seed in args.seeds:
                rows.append(digest(task, seed, Path(tmp), args.root.resolve(), tuple(args.without)))
                print(json.dumps(rows[-1]), flush=True)
    args.out.write_text(json.dumps(rows, indent=1) + "\n")
    if args.compare is None:
        return 0
    before = {(r["task"], r["seed"]): r for r in json.loads(args.compare.read_text())}
    key = "plan_rounded_sha256"
    changed = [r for r in rows if before.get((r["task"], r["seed"]), {}).get(key) != r.get(key)]
    exact = sum(before.get((r["task"], r["seed"]), {}).get("plan_sha256") == r.get("plan_sha256") for r in rows)
    for r in changed:
        print(f"CHANGED {r['task']} seed {r['seed']}: {before.get((r['task'], r['seed']))} -> {r}")
    print(f"{len(rows) - len(changed)} of {len(rows)} plans the same to 1e-9 ({exact} byte for byte)")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
