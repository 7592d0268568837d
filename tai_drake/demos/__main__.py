"""Command line: ``python -m tai_drake.demos generate|segment|plot ...``.

Bad input gives one clear message on stderr and exit code 2 (no traceback).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tai_drake.demos.format import DemonstrationError, load_demonstration
from tai_drake.demos.segmentation import SegmentationError, segment_demonstration
from tai_drake.demos.teacher import GenerationError, generate_set
from tai_drake.scenario import ScenarioError, load_scenario


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m tai_drake.demos", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="simulated-teacher demonstrations of a scenario")
    g.add_argument("scenario", type=Path)
    g.add_argument("--count", type=int, default=5, help="demonstrations per kind (per action for actions)")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--out", type=Path, required=True)
    g.add_argument("--kind", choices=("task", "actions"), default=None,
                   help="task: whole-task demos; actions: one action each (default: as the scenario says)")
    s = sub.add_parser("segment", help="print the actions and phases found in demonstration files")
    s.add_argument("files", type=Path, nargs="+")
    pl = sub.add_parser("plot", help="PNG of speeds, distances, phases and the top view")
    pl.add_argument("file", type=Path)
    pl.add_argument("--out", type=Path, required=True)
    return p


def _run(args) -> int:
    if args.command == "generate":
        scenario = load_scenario(args.scenario)
        files = generate_set(scenario, args.out, count=args.count, seed=args.seed, kind=args.kind)
        print(f"wrote {len(files)} demonstrations to {args.out} (ground truth in {args.out / 'truth'})")
        return 0
    if args.command == "segment":
        for f in args.files:
            demo, report = load_demonstration(f)
            seg = segment_demonstration(demo)
            print(report.summary())
            for a in seg.actions:
                print(f"  {a.object:14s} reach {a.reach_start:6.2f}  grasp {a.grasp:6.2f}  "
                      f"release {a.release:6.2f}  retreat end {a.retreat_end:6.2f} s")
        return 0
    if args.command == "plot":
        from tai_drake.demos.viewing import plot_demonstration

        demo, _ = load_demonstration(args.file)
        try:
            seg = segment_demonstration(demo)
        except SegmentationError as e:
            print(f"warning: {e}; plotting without phases", file=sys.stderr)
            seg = None
        print(f"wrote {plot_demonstration(demo, seg, args.out)}")
        return 0
    return 2


def main(argv: list[str] | None = None) -> int:
    """The ``python -m tai_drake.demos`` CLI; returns the exit code (2 on bad input, with one message)."""
    args = _parser().parse_args(argv)
    try:
        return _run(args)
    except (ScenarioError, DemonstrationError, GenerationError, SegmentationError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"error: {e.filename or ''}: {e.strerror}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
