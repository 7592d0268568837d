"""The search's counters and stage timings, reported in a plan's stats."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

NEG_INF = -math.inf


@dataclass
class SearchStats:
    """Counters and stage timings (seconds; the stages are disjoint)."""

    iterations: int = 0
    nodes_by_kind: dict[str, int] = field(default_factory=dict)
    pruned_by_reason: dict[str, int] = field(default_factory=dict)
    check_goal_calls: int = 0
    check_counts: dict[str, int] = field(default_factory=dict)
    realize_step_calls: int = 0
    realize_cache_hits: int = 0
    retrievals: int = 0
    regrows: int = 0
    depth_limited: int = 0
    refined_goals: int = 0
    stop_reason: str = ""
    root_value: float = NEG_INF
    time_cap_cut: list[str] = field(default_factory=list)  # stages a wall-clock cap stopped (TimeCap.cut)
    time_s: dict[str, float] = field(
        default_factory=lambda: {"select": 0.0, "expand": 0.0, "refine": 0.0, "check": 0.0, "retrieve": 0.0}
    )

    def as_dict(self, *, timings: bool = True) -> dict:
        """The counters; ``timings=False`` leaves out the stage times, which vary from run to run (a plan's
        stats must not: a seed gives the same plan file byte for byte)."""
        out = {
            "iterations": self.iterations,
            "nodes_by_kind": dict(self.nodes_by_kind),
            "pruned_by_reason": dict(self.pruned_by_reason),
            "check_goal_calls": self.check_goal_calls,
            "check_counts": dict(self.check_counts),
            "realize_step_calls": self.realize_step_calls,
            "realize_cache_hits": self.realize_cache_hits,
            "retrievals": self.retrievals,
            "regrows": self.regrows,
            "depth_limited": self.depth_limited,
            "refined_goals": self.refined_goals,
            "stop_reason": self.stop_reason,
            "root_value": self.root_value,
            "time_cap_cut": list(self.time_cap_cut),
        }
        if timings:
            out["time_s"] = dict(self.time_s)
        return out

    def count_pruned(self, stage: str, reason: str) -> None:
        """One more node pruned at ``stage`` for ``reason`` (a stable label, so that equal causes add up)."""
        key = f"{stage}: {reason}"
        self.pruned_by_reason[key] = self.pruned_by_reason.get(key, 0) + 1

    def add_check_counts(self, counts: Mapping[str, int]) -> None:
        """Add one goal check's own diagnostics (``FeasibilityVerdict.counts``)."""
        for k, c in counts.items():
            self.check_counts[k] = self.check_counts.get(k, 0) + int(c)
