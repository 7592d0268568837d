"""Retrieving plans from the tree (Algorithm 1, lines 12-16): recommend, realize, prune the failure, repeat.

Recommendation descends by value with each kind's tie-break (``kinds.KIND_RULES``) from step node to step
node; retrieval realizes each recommended step's trajectory, and on a failure marks that step's node -inf
and retrieves again, so the result is the best *feasible* plan, partial plans included.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from tai_drake.planning.plan import Plan, PlanStep
from tai_drake.planning.problem import StepRealization, TaskProblem
from tai_drake.planning.search.config import SearchConfig
from tai_drake.planning.search.growth import TreeGrowth
from tai_drake.planning.search.kinds import TieBreak, rule
from tai_drake.planning.search.tree import NEG_INF, Node
from tai_drake.planning.time_cap import TimeCap


class TreeSearch(TreeGrowth):
    """Algorithm 1 as an object, so a tutorial can run iterations, inspect the tree, then retrieve."""

    def __init__(self, problem: TaskProblem, *, rng: np.random.Generator, config: SearchConfig | None = None):
        super().__init__(problem, rng=rng, config=config)
        self._realized: dict[int, tuple[Any, StepRealization]] = {}

    def recommend(self) -> tuple[Node, ...]:
        """RecommendBestPlan: greedy descent by value until the no-op (or a leaf) is best."""
        node = self.tree.root
        path = []
        while node.children:
            nxt = self._next_step(node)
            if nxt is None:
                break
            path.append(nxt)
            node = nxt
        return tuple(path)

    def _next_step(self, node: Node) -> Node | None:
        """The best step node below step node ``node`` (each hop by its kind's tie-break); None when
        stopping at ``node`` is best, or nothing below it is feasible."""
        tol = self.config.tie_tolerance
        while True:
            node = _best(node.children, tol, rule(node.kind).tie_break)
            if rule(node.kind).terminal or node.value == NEG_INF:
                return None
            if rule(node.kind).step:
                return node

    def retrieve(self, time_cap: TimeCap | None = None, status: Callable[[str], None] | None = None) -> Plan:
        """Best feasible plan: realize the recommended steps, prune the first failure, repeat.

        Terminates because every failed attempt sets one more node to -inf and the root's no-op (the
        empty plan) can never fail. A ``time_cap`` that runs out ends it with the best prefix proven so far.
        ``status`` hears of each attempt.
        """
        t0 = time.perf_counter()
        check_before, refine_before = self.stats.time_s["check"], self.stats.time_s["refine"]
        best_prefix: tuple[float, tuple[Node, ...], list[PlanStep]] | None = None
        budget, hard = self.config.retrieve_attempts, self.config.retrieve_attempts_max
        attempts = 0
        try:
            while True:
                if time_cap is not None and time_cap.stops("retrieval"):  # before any more checks or goals
                    self.stats.stop_reason = f"{self.stats.stop_reason}+time_cap"
                    chosen = self._fallback(best_prefix)
                    break
                path = self.recommend()
                if any([self.refine(n) for n in path if n.pending is not None]):
                    continue  # sharpened goals have new values: recommend again
                self.stats.retrievals += 1
                attempts += 1
                if status is not None:
                    status(f"retrieval attempt {attempts}" + (f" (of up to {hard})" if hard is not None else "")
                           + f": checking and realising a {len(path)}-step plan")
                steps, failed = self.realize_path(path, time_cap)
                if failed is None:
                    chosen = (path, steps)
                    break
                if steps:  # a feasible prefix: remember the best one as the fall-back partial plan
                    prefix = path[:len(steps)]
                    value = prefix[-1].psi - self.cost * len(steps)
                    if best_prefix is None or value > best_prefix[0]:
                        best_prefix = (value, prefix, steps)
                self.tree.backup(failed)
                if budget is not None and attempts >= budget:
                    fallback = self._fallback(best_prefix)
                    completing = bool(fallback[0]) and bool(self.problem.is_complete(fallback[0][-1].state))
                    if completing or (hard is not None and attempts >= hard):
                        self.stats.stop_reason = f"{self.stats.stop_reason}+retrieve_attempts"
                        chosen = fallback
                        break
        finally:
            elapsed = (time.perf_counter() - t0 - (self.stats.time_s["check"] - check_before)
                       - (self.stats.time_s["refine"] - refine_before))
            self.stats.time_s["retrieve"] += elapsed
            self.sync_stats()
        return self._make_plan(*chosen)  # after the bookkeeping: the plan's stats include this retrieval

    def _fallback(self, best_prefix) -> tuple[tuple[Node, ...], list[PlanStep]]:
        """The plan retrieval returns when it stops early: the best proven prefix if it improves on the
        start, else the empty plan."""
        if best_prefix is not None and best_prefix[0] > self.tree.root.psi:
            return best_prefix[1], best_prefix[2]
        return (), []

    def realize_path(self, path: tuple[Node, ...], time_cap: TimeCap | None = None
                     ) -> tuple[list[PlanStep], Node | None]:
        """Check, then realise the steps of ``path`` in order: the steps realised and the node where it stopped
        (None: the whole path realised). A node that fails its check or realisation is pruned; one the time
        cap reached first is not."""
        # every lazy check of the path before any realisation: a path whose last goal fails its check then
        # costs no re-realisation of the steps before it (each retrieval would otherwise realise the same
        # first steps anew for every other goal of a later step)
        for node in path:
            if time_cap is not None and time_cap.stops("retrieval"):
                return [], node  # not checked, not pruned: the caller stops retrieving
            if not node.checked and not self.check(node):
                return [], node
        steps: list[PlanStep] = []
        context = None
        prev = self.tree.root
        for node in path:
            step = PlanStep(node.action, node.template, node.goal_pose, prev.state, node.state, None)
            cached = self._realized.get(node.id)
            if cached is not None and cached[0] is context:
                real = cached[1]
                self.stats.realize_cache_hits += 1
            else:
                if time_cap is not None and time_cap.stops("retrieval"):
                    return steps, node  # not realised, not pruned: the caller stops retrieving
                real = self.problem.realize_step(context, step)
                self.stats.realize_step_calls += 1
                if real.feasible:
                    self._realized[node.id] = (context, real)
            if not real.feasible:
                if time_cap is not None and time_cap.expired():
                    return steps, node  # the cap cut the realisation: no verdict on the node
                self.prune(node, "realize_step", real.reason or "infeasible trajectory", real.label)
                return steps, node
            steps.append(replace(step, payload=real.payload))
            context = real.end_context
            prev = node
        return steps, None

    def _make_plan(self, path: tuple[Node, ...], steps: list[PlanStep]) -> Plan:
        root = self.tree.root
        psi_final = path[-1].psi if path else root.psi
        self.sync_stats()
        return Plan(
            steps=tuple(steps),
            psi_start=root.psi,
            psi_final=psi_final,
            total_cost=self.cost * len(steps),
            feasible=True,
            complete=bool(self.problem.is_complete(path[-1].state if path else root.state)),
            stats=self.stats.as_dict(timings=False),
        )


def _best(nodes: list[Node], tol: float, tie_break: TieBreak) -> Node:
    """Highest value; within ``tol``: a terminal node (for ``PREFER_TERMINAL``), the highest probability
    (for ``PROBABILITY``), else the first created."""
    top = max(n.value for n in nodes)
    tied = [n for n in nodes if n.value >= top - tol] if top > NEG_INF else list(nodes)
    if tie_break is TieBreak.PREFER_TERMINAL:
        for n in tied:
            if rule(n.kind).terminal:
                return n
    elif tie_break is TieBreak.PROBABILITY:
        return max(tied, key=lambda n: n.probability)  # max() keeps the first of equal keys
    return tied[0]
