"""The evaluation's files and figures: the incremental trial log, the summary, JSON, Markdown and a PNG.

``trials.jsonl`` is the source of truth while a run is in flight -- one line per finished trial, flushed,
so an interrupted run loses at most the trials in progress and ``--resume`` continues from it. Every other
file is derived from the rows at the end, sorted by trial index.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from tai_drake.atomic_files import write_json_atomic
from tai_drake.evaluation.trials import OUTCOMES, TrialResult

_log = logging.getLogger(__name__)

RESULTS_FORMAT = "tai_drake.evaluation"
RESULTS_VERSION = 1
TRIALS_FILE = "trials.jsonl"
RESULTS_JSON = "results.json"
RESULTS_MD = "results.md"
FIGURE = "results.png"


# ------------------------------------------------------------------------------------ the trial log


@dataclass
class TrialLog:
    """Append-only ``trials.jsonl``: a finished trial is on disk before the next one is reported."""

    path: Path

    def read(self) -> dict[int, TrialResult]:
        """Finished trials by index. A torn last line (the run died mid-write) is ignored, not fatal."""
        rows: dict[int, TrialResult] = {}
        if not self.path.is_file():
            return rows
        for n, line in enumerate(self.path.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                r = TrialResult.from_dict(json.loads(line))
            except (ValueError, KeyError, TypeError) as e:
                _log.warning("%s:%d: skipping an unreadable trial line (%s)", self.path, n, e)
                continue
            rows[r.index] = r
        return rows

    def start(self, keep: Iterable[TrialResult] = ()) -> None:
        """Begin the log with ``keep`` (resume) or empty (fresh run), rewritten so no torn line remains."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        with tmp.open("w") as f:
            for r in sorted(keep, key=lambda r: r.index):
                f.write(_line(r))
        os.replace(tmp, self.path)

    def append(self, r: TrialResult) -> None:
        with self.path.open("a") as f:
            f.write(_line(r))
            f.flush()
            os.fsync(f.fileno())


def _line(r: TrialResult) -> str:
    return json.dumps(r.to_dict(), separators=(",", ":"), allow_nan=False) + "\n"


# ------------------------------------------------------------------------------------ summary


STAGES = ("select", "expand", "refine", "check", "realize", "retrieve")  # ``Outcome.profile``
QUERY_KINDS = ("collision", "distance", "ik_closed_form", "ik_newton", "ik_drake")


def _percentile(values: Sequence[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def summarize(rows: Sequence[TrialResult]) -> dict[str, Any]:
    """Counts per outcome, planning-time statistics and the success rate of each relation.

    Planning times and relation rates cover the trials that ran (errors excluded).
    """
    counts = Counter(r.outcome for r in rows)
    ran = [r for r in rows if r.outcome != "error"]
    times = [r.plan_time_s for r in ran if r.plan_time_s is not None]
    keys = sorted({k for r in ran for k in r.success_relations})
    rates = {k: sum(bool(r.success_relations.get(k)) for r in ran) / len(ran) for k in keys} if ran else {}
    n = len(rows)
    return {
        "trials": n,
        **{o: counts.get(o, 0) for o in OUTCOMES},
        "success_rate": counts.get("success", 0) / n if n else None,
        "median_plan_time_s": _percentile(times, 50),
        "p90_plan_time_s": _percentile(times, 90),
        "mean_plan_time_s": float(np.mean(times)) if times else None,
        "max_plan_time_s": max(times) if times else None,
        "relation_success_rate": rates,
        "time_capped": sum(bool(r.time_cap_cut) for r in ran),  # trials whose search a --time-budget cut
        "median_stage_s": {k: _percentile([r.queries[f"{k}_s"] for r in ran if f"{k}_s" in r.queries], 50)
                           for k in STAGES if any(f"{k}_s" in r.queries for r in ran)},
        "median_query_s": {k: _percentile([r.queries[f"{k}_s"] for r in ran if f"{k}_s" in r.queries], 50)
                           for k in QUERY_KINDS if any(f"{k}_s" in r.queries for r in ran)},
    }


def summary_text(scenario: str, summary: Mapping[str, Any]) -> str:
    """The summary as the CLI prints it: outcome counts and shares, planning times, relation rates."""
    n = summary["trials"]

    def share(k: str) -> str:
        return f"{summary[k]:3d} ({summary[k] / n:5.1%})" if n else "  0"

    def secs(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f} s"

    lines = [f"{scenario}: {n} trials"]
    lines += [f"  {o:<8} {share(o)}" for o in OUTCOMES]
    lines.append(f"  planning time: median {secs(summary['median_plan_time_s'])}, "
                 f"p90 {secs(summary['p90_plan_time_s'])}, max {secs(summary['max_plan_time_s'])}")
    if summary.get("time_capped"):
        lines.append(f"  the wall-clock cap cut the planning of {summary['time_capped']} trials (their plans "
                     "are the best found by then)")
    stages = summary.get("median_stage_s", {})
    if stages:
        lines.append("  median per stage: " + ", ".join(f"{k} {secs(v)}" for k, v in stages.items()))
    for k, v in summary["relation_success_rate"].items():
        lines.append(f"  {k}: holds in {v:.0%}")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------ files


@dataclass(frozen=True)
class RunInfo:
    """What produced the table: written into results.json and checked again by ``--resume``."""

    scenario: str
    scenario_file: str
    seed: int
    simulate: bool
    iterations: int
    time_budget_s: float | None  # the explicit wall-clock cap per search (None: none)
    trials: int
    backend: str = "process"
    workers: int = 1
    model: str = ""
    disturb: int = 0  # disturbances per simulated trial
    closed_loop: bool = False  # executions watched and re-planned after deviations
    replan_iterations: int | None = None  # the scenario's planner.replan_iterations (None: unset)
    extra: dict[str, Any] = field(default_factory=dict)

    def resume_key(self) -> dict[str, Any]:
        """The settings a resumed run must share with the original (trials may grow; workers may change)."""
        return {"scenario": self.scenario, "seed": self.seed, "simulate": self.simulate,
                "iterations": self.iterations, "time_budget_s": self.time_budget_s, "disturb": self.disturb,
                "closed_loop": self.closed_loop, "replan_iterations": self.replan_iterations}

    def to_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "scenario_file": self.scenario_file, "seed": self.seed,
                "simulate": self.simulate, "iterations": self.iterations, "time_budget_s": self.time_budget_s,
                "trials": self.trials, "backend": self.backend, "workers": self.workers, "model": self.model,
                "disturb": self.disturb, "closed_loop": self.closed_loop,
                **({} if self.replan_iterations is None else {"replan_iterations": self.replan_iterations}),
                **self.extra}


def results_document(info: RunInfo, rows: Sequence[TrialResult]) -> dict[str, Any]:
    """The ``results.json`` document: the run, the summary and one row per trial, in trial order."""
    rows = sorted(rows, key=lambda r: r.index)
    return {"format": RESULTS_FORMAT, "version": RESULTS_VERSION, "run": info.to_dict(),
            "summary": summarize(rows), "trials": [r.to_dict() for r in rows]}


def budget_text(iterations: int, time_budget_s: float | None) -> str:
    """"150 iterations" or "150 iterations, capped at 5 s" (the cap makes rows machine-dependent)."""
    return f"{iterations} iterations" + ("" if time_budget_s is None else f", capped at {time_budget_s:g} s")


def _fmt(v: float | None, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _plan_text(r: TrialResult) -> str:
    return " → ".join(f"{a}@{ref}" for a, ref in r.plan) or "-"


def replan_budget_text(replan_iterations: int | None) -> str:
    """", 50 iterations per re-plan search", or "" when the scenario sets no re-plan budget."""
    return "" if replan_iterations is None else f", {replan_iterations} iterations per re-plan search"


def markdown(info: RunInfo, rows: Sequence[TrialResult]) -> str:
    """The ``results.md`` table: outcomes, planning times, relations, then one line per trial."""
    rows = sorted(rows, key=lambda r: r.index)
    s = summarize(rows)
    out = [f"# Evaluation: {info.scenario}", "",
           f"{s['trials']} trials, seed {info.seed}, {'simulated' if info.simulate else 'planned'} final states, "
           f"{budget_text(info.iterations, info.time_budget_s)} per search"
           + (f", {info.disturb} disturbance{'s' if info.disturb > 1 else ''} per trial" if info.disturb else "")
           + (f", closed loop (re-planned after deviations{replan_budget_text(info.replan_iterations)})." if info.closed_loop
              else " (open loop)." if info.disturb else "."), "",
           "| outcome | trials | share |", "|---|---:|---:|"]
    n = max(1, s["trials"])
    out += [f"| {o} | {s[o]} | {s[o] / n:.0%} |" for o in OUTCOMES]
    out += ["", f"Planning time: median {_fmt(s['median_plan_time_s'], 2)} s, p90 {_fmt(s['p90_plan_time_s'], 2)} s, "
            f"max {_fmt(s['max_plan_time_s'], 2)} s.", ""]
    if s.get("median_stage_s"):
        out += ["Median seconds per stage of planning, and inside them per kind of query:", "",
                "| " + " | ".join(s["median_stage_s"]) + " | " + " | ".join(s["median_query_s"]) + " |",
                "|" + "---:|" * (len(s["median_stage_s"]) + len(s["median_query_s"])),
                "| " + " | ".join(_fmt(v, 2) for v in s["median_stage_s"].values()) + " | "
                + " | ".join(_fmt(v, 2) for v in s["median_query_s"].values()) + " |", ""]
    if s["relation_success_rate"]:
        out += ["| relation | holds |", "|---|---:|"]
        out += [f"| `{k}` | {v:.0%} |" for k, v in s["relation_success_rate"].items()]
        out.append("")
    out += ["| # | outcome | plan | Ψ start | Ψ final | plan time (s) | relations held | error |",
            "|---:|---|---|---:|---:|---:|---|---|"]
    for r in rows:
        held = ", ".join(k for k, v in r.success_relations.items() if v) or "-"
        err = (r.error or "").replace("|", "\\|").replace("\n", " ")[:120]
        out.append(f"| {r.index} | {r.outcome} | {_plan_text(r)} | {_fmt(r.psi_start)} | {_fmt(r.psi_final)} | "
                   f"{_fmt(r.plan_time_s, 2)} | {held} | {err} |")
    if info.disturb or info.closed_loop:
        out += ["", "| # | disturbances | " + ("closed loop" if info.closed_loop else "execution") + " |",
                "|---:|---|---|"]
        for r in rows:
            ex = r.execution or {}
            struck = "; ".join(d["summary"] for d in ex.get("disturbances", [])) or "-"
            what = (ex.get("closed_loop") or {}).get("summary") if info.closed_loop else ex.get("reason")
            out.append(f"| {r.index} | {struck} | {(what or '-').replace('|', '/')} |")
    return "\n".join(out) + "\n"


COLOURS = {"success": "#2e7d32", "partial": "#f9a825", "failure": "#c62828", "no_plan": "#616161",
           "error": "#6a1b9a"}


def figure(info: RunInfo, rows: Sequence[TrialResult], path: Path) -> Path:
    """Outcome counts (bars) and the planning-time distribution (histogram with median and p90)."""
    from matplotlib.figure import Figure  # no pyplot: the caller's backend is left as it is
    from matplotlib.ticker import MaxNLocator

    s = summarize(rows)
    fig = Figure(figsize=(10, 3.8))
    ax1, ax2 = fig.subplots(1, 2)
    bars = ax1.bar(OUTCOMES, [s[o] for o in OUTCOMES], color=[COLOURS[o] for o in OUTCOMES])
    ax1.bar_label(bars)
    ax1.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax1.set_ylabel("trials")
    ax1.set_title(f"{info.scenario}: outcomes of {s['trials']} trials")
    times = [r.plan_time_s for r in rows if r.outcome != "error" and r.plan_time_s is not None]
    if times:
        ax2.hist(times, bins=min(20, max(5, len(times) // 2)), color="#1565c0", alpha=0.8)
        for q, style in (("median_plan_time_s", "-"), ("p90_plan_time_s", "--")):
            ax2.axvline(s[q], color="k", linestyle=style, label=f"{q.split('_')[0]} {s[q]:.1f} s")
        ax2.legend()
    else:
        ax2.text(0.5, 0.5, "no planning times", ha="center", va="center", transform=ax2.transAxes)
    ax2.set_xlabel("planning time (s)")
    ax2.set_ylabel("trials")
    ax2.set_title("planning time")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


@dataclass(frozen=True)
class ReportFiles:
    """Where ``write_report`` put the JSON, the Markdown and the figure."""
    results_json: Path
    results_md: Path
    figure: Path


def write_report(out_dir: Path, info: RunInfo, rows: Sequence[TrialResult]) -> ReportFiles:
    """Write the JSON, Markdown and PNG report of ``rows`` into ``out_dir`` (each file atomically)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files = ReportFiles(out_dir / RESULTS_JSON, out_dir / RESULTS_MD, out_dir / FIGURE)
    write_json_atomic(files.results_json, results_document(info, rows), compact=True)
    files.results_md.write_text(markdown(info, rows))
    figure(info, rows, files.figure)
    return files


# ------------------------------------------------------------------------------------ progress


class ProgressBar:
    """``[#####.....] 12/50 success 10 partial 1 ... | 35 s, ~2 min left`` on stderr, redrawn per trial."""

    def __init__(self, total: int, done: Iterable[TrialResult] = (), *, stream: TextIO | None = None,
                 width: int = 30, enabled: bool = True):
        self.total, self.width, self.enabled = total, width, enabled
        self.stream = stream or sys.stderr
        self.counts = Counter(r.outcome for r in done)
        self.resumed = sum(self.counts.values())
        self.t0 = time.perf_counter()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    @property
    def done(self) -> int:
        return sum(self.counts.values())

    def text(self) -> str:
        k = self.done
        fill = int(round(self.width * k / self.total)) if self.total else self.width
        elapsed = time.perf_counter() - self.t0
        new = k - self.resumed
        eta = ""
        if 0 < new and k < self.total:
            left = elapsed / new * (self.total - k)
            eta = f", ~{left / 60:.0f} min left" if left >= 90 else f", ~{left:.0f} s left"
        counts = " ".join(f"{o} {self.counts.get(o, 0)}" for o in OUTCOMES)
        return f"[{'#' * fill}{'.' * (self.width - fill)}] {k}/{self.total} {counts} | {elapsed:.0f} s{eta}"

    def update(self, r: TrialResult | None = None) -> None:
        if r is not None:
            self.counts[r.outcome] += 1
        if self.enabled:
            end = "" if self.tty else "\n"
            print(("\r" if self.tty else "") + self.text(), end=end, file=self.stream, flush=True)

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=self.stream, flush=True)
