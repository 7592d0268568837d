"""``python -m tai_drake.demos generate|segment|plot ...``: generate, segment and plot demonstrations.

Bad input gives one clear message on stderr and exit code 2 (no traceback).
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from tai_drake.cli.common import ArgumentParser, check_seed, command_main, doc_parser

_log = logging.getLogger("tai_drake.demos")


def _parser(prog: str = "python -m tai_drake.demos") -> ArgumentParser:
    """The options; nothing Drake-bound is imported until a command runs (``--help`` stays fast)."""
    p = doc_parser(__doc__, prog)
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
    from tai_drake.demos.format import load_demonstration
    from tai_drake.demos.segmentation import SegmentationError, segment_demonstration
    from tai_drake.demos.teacher import generate_set
    from tai_drake.demos.teacher_settings import GenerationError
    from tai_drake.output_paths import output_path_problem
    from tai_drake.scenario import load_scenario

    if args.command == "generate":
        check_seed(args.seed)
        problem = output_path_problem(args.out, directory=True)
        if problem:
            raise GenerationError(f"--out {args.out}: {problem}")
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

        out = _figure_path(args.out, args.file)
        demo, _ = load_demonstration(args.file)
        try:
            seg = segment_demonstration(demo)
        except SegmentationError as e:
            _log.warning("%s; plotting without phases", e)
            seg = None
        print(f"wrote {plot_demonstration(demo, seg, out)}")
        return 0
    return 2


FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def _figure_path(out: Path, demo_file: Path) -> Path:
    """``--out`` of ``plot``: a directory takes ``<demo>.png``, a name without suffix gets ``.png`` (the
    path printed is the one written)."""
    if out.is_dir():
        out = out / f"{demo_file.stem}.png"
    elif not out.suffix:
        out = out.with_suffix(".png")
    elif out.suffix.lower() not in FIGURE_SUFFIXES:
        from tai_drake.demos.teacher_settings import GenerationError

        raise GenerationError(f"--out {out}: a figure is written as {', '.join(FIGURE_SUFFIXES)}")
    from tai_drake.demos.teacher_settings import GenerationError
    from tai_drake.output_paths import output_path_problem

    problem = output_path_problem(out, directory=False)
    if problem:
        raise GenerationError(f"--out {out}: {problem}")
    return out


def main(argv: list[str] | None = None, prog: str = "python -m tai_drake.demos") -> int:
    """The ``python -m tai_drake.demos`` CLI; returns the exit code (2 on bad input, with one message)."""
    return command_main(_parser(prog), argv, _run, _input_errors, interrupted=None)


def _input_errors() -> tuple[type[Exception], ...]:
    """The bad inputs; an OSError (a file that cannot be read) is one too, reported as file: reason."""
    from tai_drake.demos.format import DemonstrationError
    from tai_drake.demos.segmentation import SegmentationError
    from tai_drake.demos.teacher_settings import GenerationError
    from tai_drake.scenario import ScenarioError

    return ScenarioError, DemonstrationError, GenerationError, SegmentationError, OSError


if __name__ == "__main__":
    sys.exit(main())
