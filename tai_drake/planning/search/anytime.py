"""Algorithm 1 end to end: grow the tree, retrieve, and grow again while the plan is incomplete."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from tai_drake.planning.plan import Plan
from tai_drake.planning.problem import TaskProblem
from tai_drake.planning.search.config import SearchConfig
from tai_drake.planning.search.growth import ProgressFn
from tai_drake.planning.search.retrieval import TreeSearch
from tai_drake.planning.search.stats import SearchStats
from tai_drake.planning.search.tree import SearchTree
from tai_drake.planning.time_cap import TimeCap


@dataclass(frozen=True)
class SearchResult:
    """What ``solve`` returns: the plan, the tree to inspect and the counters."""
    plan: Plan
    tree: SearchTree
    stats: SearchStats


def solve(
    problem: TaskProblem,
    *,
    iterations: int = 500,
    rng: np.random.Generator,
    config: SearchConfig | None = None,
    progress: ProgressFn | None = None,
    time_cap: TimeCap | None = None,
    status: Callable[[str], None] | None = None,
) -> SearchResult:
    """Run Algorithm 1: grow the tree (K iterations or a solved root), then retrieve; while the plan is
    incomplete, grow the same tree again and retrieve again (``config.regrow_rounds`` times), keeping the
    best plan by objective. A ``time_cap`` (started here) bounds all of it and is recorded in the stats.
    ``status`` hears of each retrieval attempt."""
    if time_cap is not None:
        time_cap.start()
    search = TreeSearch(problem, rng=rng, config=config)
    search.run(iterations, time_cap=time_cap, progress=progress)
    plan = search.retrieve(time_cap, status)
    for _ in range(search.config.regrow_rounds):
        if plan.complete or (search.tree.root.solved and not search.resample_exhausted()):
            break
        if time_cap is not None and time_cap.stops("regrow"):
            break
        search.stats.regrows += 1
        reason = search.stats.stop_reason
        search.run(iterations, time_cap=time_cap, progress=progress)
        search.stats.stop_reason = f"{reason}+regrow:{search.stats.stop_reason}"
        again = search.retrieve(time_cap, status)
        if again.complete or again.objective > plan.objective + search.config.tie_tolerance:
            plan = again
    if time_cap is not None:
        search.stats.time_cap_cut = list(time_cap.cut)
    plan = replace(plan, stats=search.stats.as_dict(timings=False))
    return SearchResult(plan, search.tree, search.stats)
