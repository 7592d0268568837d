"""The paper's evaluation protocol (Section V-A): many trials from sampled start states, classified and tabulated.

Learning happens once, in the caller; :func:`evaluate` then farms trials out to a backend (inline, spawned
processes, Ray), logs each finished trial to ``trials.jsonl`` as it arrives, and derives ``results.json``,
``results.md`` and ``results.png`` from the rows sorted by trial index -- so an interrupted and resumed
run, or a run on another backend, yields the same table.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from tai_drake.evaluation.backends import (
    BackendError,
    InlineBackend,
    ProcessBackend,
    RayBackend,
    default_workers,
    make_backend,
)
from tai_drake.evaluation.report import (
    TRIALS_FILE,
    ProgressBar,
    ReportFiles,
    RunInfo,
    TrialLog,
    summarize,
    summary_text,
    write_report,
)
from tai_drake.evaluation.sampling import draw_trial_start, planning_seed, trial_rng
from tai_drake.evaluation.trials import (
    OUTCOMES,
    TrialResult,
    TrialSpec,
    WorkerContext,
    WorkerSetup,
    classify,
    improvise_trial,
    run_trial,
)

RUN_FILE = "run.json"
MODEL_FILE = "model.json"
PLANS_DIR = "plans"  # OUT/plans/trial_NNN.json: each trial's plan, for ``run --plan``

__all__ = [
    "OUTCOMES", "BackendError", "EvaluationResult", "InlineBackend", "ProcessBackend", "RayBackend",
    "OutputDirError", "ResumeError", "RunInfo", "TrialLog", "TrialResult", "TrialSpec", "WorkerContext", "WorkerSetup",
    "check_output_dir", "classify", "default_workers", "draw_trial_start", "evaluate", "improvise_trial", "make_backend",
    "planning_seed", "run_trial", "summarize", "summary_text", "trial_rng", "trial_specs",
]


class ResumeError(ValueError):
    """``--resume`` on an output directory made with other settings (seed, budgets, scenario)."""


@dataclass(frozen=True)
class EvaluationResult:
    """A finished (or resumed) evaluation: its rows, the summary the report prints, and where it wrote them."""
    rows: tuple[TrialResult, ...]  # sorted by trial index
    summary: dict[str, Any]
    files: ReportFiles
    ran: int  # trials run by this call (the rest came from the log)


class OutputDirError(ValueError):
    """An output directory that cannot take this run: not a directory, not writable, or holding finished
    trials that a fresh run would erase."""


def check_output_dir(out_dir: str | Path, *, resume: bool = False, overwrite: bool = False) -> None:
    """Refuse, before any work, an ``out_dir`` the run could not write or whose finished trials it would
    erase (a fresh run starts ``trials.jsonl`` empty): those need ``resume`` or ``overwrite``."""
    from tai_drake.output_paths import output_path_problem

    out = Path(out_dir)
    problem = output_path_problem(out, directory=True)
    if problem:
        raise OutputDirError(f"--out {out}: {problem}")
    if resume or overwrite:
        return
    finished = len(TrialLog(out / TRIALS_FILE).read())
    if finished:
        raise OutputDirError(f"{finished} finished trials in {out}: pass --resume to continue or --overwrite "
                             "to start over")


def trial_specs(info: RunInfo, indices: Iterable[int] | None = None) -> list[TrialSpec]:
    """The specs of trials ``indices`` (default: all of ``info.trials``)."""
    idx = range(info.trials) if indices is None else indices
    return [TrialSpec(i, info.seed, info.simulate, info.iterations, info.time_budget_s, info.disturb,
                      info.closed_loop) for i in idx]


def _check_resumable(out_dir: Path, info: RunInfo) -> None:
    path = out_dir / RUN_FILE
    if not path.is_file():
        return
    try:
        old = RunInfo(**{k: v for k, v in json.loads(path.read_text()).items()
                         if k in RunInfo.__dataclass_fields__ and k != "extra"})
    except (ValueError, TypeError, AttributeError) as e:
        raise ResumeError(f"{path}: unreadable ({e}); the settings of the finished trials cannot be checked: "
                          "use another --out, or --overwrite to start over") from None
    if old.resume_key() != info.resume_key():
        diff = ", ".join(f"{k} {old.resume_key()[k]!r} -> {v!r}" for k, v in info.resume_key().items()
                         if old.resume_key()[k] != v)
        raise ResumeError(f"{out_dir} holds trials of another evaluation ({diff}); use another --out "
                          "or drop --resume")


def evaluate(out_dir: str | Path, info: RunInfo, backend, *, resume: bool = False, overwrite: bool = False,
             indices: Iterable[int] | None = None, progress: bool = True,
             on_result: Callable[[TrialResult], None] | None = None) -> EvaluationResult:
    """Run the trials not yet in ``out_dir/trials.jsonl`` (all of them unless ``resume``) and write the report.

    Finished trials in ``out_dir`` are never erased unless ``overwrite`` (``check_output_dir``).
    ``indices`` restricts this call to some trials (the others stay missing until a resumed run).
    """
    from tai_drake.atomic_files import write_json_atomic

    check_output_dir(out_dir, resume=resume, overwrite=overwrite)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    log = TrialLog(out / TRIALS_FILE)
    done: dict[int, TrialResult] = {}
    if resume:
        _check_resumable(out, info)
        done = {i: r for i, r in log.read().items() if 0 <= i < info.trials}
    write_json_atomic(out / RUN_FILE, info.to_dict(), compact=True)
    log.start(done.values())
    specs = [s for s in trial_specs(info, indices) if s.index not in done]
    bar = ProgressBar(info.trials if indices is None else len(done) + len(specs), done.values(),
                      enabled=progress)
    bar.update()
    rows = dict(done)
    try:
        for r in backend.run(specs):
            if r.plan_doc is not None:  # the plan first, so that no row on disk names a missing plan file
                name = f"{PLANS_DIR}/trial_{r.index:03d}.json"
                write_json_atomic(out / name, r.plan_doc, indent=1, allow_nan=True)
                r = replace(r, plan_file=name, plan_doc=None)
            log.append(r)
            rows[r.index] = r
            bar.update(r)
            if on_result is not None:
                on_result(r)
    finally:
        bar.close()
    ordered = tuple(sorted(rows.values(), key=lambda r: r.index))
    files = write_report(out, info, ordered)
    return EvaluationResult(ordered, summarize(ordered), files, len(rows) - len(done))
