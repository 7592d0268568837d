"""Growing the tree (Algorithm 1, lines 2-10): select a leaf, check it lazily, expand it, back up.

Selection, expansion and backup read each node's rule in ``kinds.KIND_RULES``; what is specific to a kind
is only its expansion function in :attr:`TreeGrowth.expansions`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TYPE_CHECKING

import numpy as np

from tai_drake.planning.problem import FeasibilityVerdict, GoalOption, TaskProblem
from tai_drake.planning.search.config import SearchConfig
from tai_drake.planning.search.kinds import Expansion, NodeKind, Selection, rule
from tai_drake.planning.search.stats import SearchStats
from tai_drake.planning.search.tree import NEG_INF, Node, SearchTree
from tai_drake.planning.time_cap import TimeCap

if TYPE_CHECKING:
    from tai_drake.state import State

ProgressFn = Callable[[int, float], None]


class TreeGrowth:
    """The tree, the problem it searches and the anytime loop that grows it."""

    def __init__(self, problem: TaskProblem, *, rng: np.random.Generator, config: SearchConfig | None = None):
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator (the search uses no global RNG)")
        self.problem = problem
        self.rng = rng
        self.config = config or SearchConfig()
        self.cost = float(problem.action_cost)
        self.stats = SearchStats()
        s0 = problem.initial_state
        psi0 = self.score(s0)
        root = Node(0, NodeKind.ACTION, 0, s0, None, psi=psi0, value=psi0, checked=True)
        self.tree = SearchTree(root, self.cost)
        # each expansion adds a node's children one by one, so that an eager child is expanded before
        # its next sibling is made (the order of the problem's calls and of the random draws)
        self.expansions: dict[Expansion, Callable[[Node], Iterable[Node]]] = {
            Expansion.ACTIONS: self._expand_actions,
            Expansion.TEMPLATES: self._expand_templates,
            Expansion.GOAL_OPTIONS: self._expand_goal_options,
        }

    # ------------------------------------------------------------------ anytime loop (lines 2-10)

    def run(
        self, iterations: int, time_cap: TimeCap | None = None, progress: ProgressFn | None = None
    ) -> SearchStats:
        """Grow the tree for up to ``iterations`` more iterations, until solved, or until ``time_cap`` (if
        given; started by the caller) runs out."""
        root = self.tree.root
        done = 0
        longest = 0.0  # the longest iteration so far: one is not started unless it would end within the cap
        self.stats.stop_reason = "iterations"
        while done < iterations:
            if root.solved:
                self.stats.stop_reason = "solved"
                break
            if time_cap is not None and time_cap.stops("search", reserve=longest):
                self.stats.stop_reason = "time_cap"
                break
            t = time.perf_counter()
            self.iterate()
            longest = max(longest, time.perf_counter() - t)
            done += 1
            if progress is not None:
                progress(self.stats.iterations, root.value)
        if root.solved:
            self.stats.stop_reason = "solved"
        self.sync_stats()
        return self.stats

    def iterate(self) -> Node:
        """One iteration: SelectLeafNode, ExpandNode, UpdateValues. Returns the selected leaf."""
        t0 = time.perf_counter()
        leaf = self._select()
        t1 = time.perf_counter()
        self.stats.time_s["select"] += t1 - t0
        check_before, refine_before = self.stats.time_s["check"], self.stats.time_s["refine"]
        self._expand(leaf)
        self.tree.backup(leaf)
        self.stats.time_s["expand"] += (time.perf_counter() - t1 - (self.stats.time_s["check"] - check_before)
                                        - (self.stats.time_s["refine"] - refine_before))
        self.stats.iterations += 1
        return leaf

    def _select(self) -> Node:
        node = self.tree.root
        while node.children:
            live = [c for c in node.children if not c.solved and c.value > NEG_INF]
            if not live:  # an unsolved node always has an unsolved, finite child (see SearchTree.refresh)
                raise RuntimeError(f"search invariant broken at {node!r}")
            if rule(node.kind).selection is Selection.PROBABILITY:
                w = np.array([c.probability for c in live], float)
            else:
                v = np.array([c.value for c in live], float)
                w = np.exp((v - v.max()) / self.config.temperature(node.visits))
            node.visits += 1
            node = live[self._sample(w)]
        node.visits += 1
        return node

    def _sample(self, weights: np.ndarray) -> int:
        total = weights.sum()
        if not total > 0.0:
            return int(self.rng.integers(len(weights)))
        u = self.rng.random() * total
        return min(int(np.searchsorted(np.cumsum(weights), u, side="right")), len(weights) - 1)

    # ------------------------------------------------------------------ expansion

    def _expand(self, leaf: Node) -> None:
        """ExpandNode of a selected leaf: refine and check it, then add its children (below the depth guard)."""
        self.refine(leaf)
        if not leaf.checked and not self.check(leaf):
            return
        if leaf.depth >= self.config.max_depth:
            leaf.solved = True  # a stopping point only: the depth guard
            self.stats.depth_limited += 1
            return
        self._grow(leaf)
        leaf.expanded = True

    def _grow(self, node: Node) -> None:
        """Add ``node``'s children by its kind's expansion; expand the eager ones on the spot and prune
        those left without children."""
        for child in self.expansions[rule(node.kind).expansion](node):
            child_rule = rule(child.kind)
            if not child_rule.eager:
                continue
            self._grow(child)
            if not child.children:
                self.prune(child, *child_rule.empty_prune)
            else:
                self.tree.refresh(child)

    def _expand_actions(self, node: Node) -> Iterator[Node]:
        """The no-op (stopping here, valued Psi of this state) and one template node per action."""
        p = self.problem
        state = node.state
        yield self.tree.add(node, NodeKind.NOOP, state, action=p.noop, psi=node.psi, value=node.psi, solved=True)
        for action in p.actions(state):
            if action == p.noop or (not self.config.repeat_actions and action == node.action):
                continue
            yield self.tree.add(node, NodeKind.TEMPLATE, state, action=action)

    def _expand_templates(self, node: Node) -> Iterator[Node]:
        """One goal node per template of the node's action."""
        for template in self.problem.templates(node.action):
            yield self.tree.add(node, NodeKind.GOAL, node.state, action=node.action, template=template)

    def _expand_goal_options(self, g_node: Node) -> list[Node]:
        """Sample the goal node's action goals into new action-selection children (valued their Psi)."""
        action, template, state = g_node.action, g_node.template, g_node.state
        options = list(self.problem.sample_goals(state, action, template, self.rng))
        probs = np.array([max(float(o.probability), 0.0) for o in options], float)
        if len(options) and probs.sum() > 0.0:
            probs = probs / probs.sum()
        else:  # no usable probabilities: treat the options as equally likely
            probs = np.full(len(options), 1.0 / max(len(options), 1))
        return [
            self.tree.add(g_node, NodeKind.ACTION, option.state, action=action, template=template,
                          probability=float(prob), goal_pose=option.goal_pose, psi=psi, value=psi,
                          pending=option.pending)
            for option, prob, psi in zip(options, probs, self.scores([o.state for o in options]), strict=True)
        ]

    def refine(self, node: Node) -> bool:
        """A goal the problem left to be sharpened when first selected gets its final state now (its value
        then is the new state's Psi, backed up). Returns whether anything changed."""
        if node.pending is None:
            return False
        t0 = time.perf_counter()
        goal = node.parent
        opt = self.problem.refine_goal(goal.state, node.action, node.template,
                                       GoalOption(node.state, node.probability, node.goal_pose, node.pending))
        node.state, node.goal_pose, node.pending = opt.state, opt.goal_pose, None
        node.psi = node.value = self.score(opt.state)
        self.stats.refined_goals += 1
        self.stats.time_s["refine"] += time.perf_counter() - t0
        self.tree.backup(goal)
        return True

    def resample_exhausted(self) -> int:
        """Fresh goal samples for every goal node whose options were all pruned, below live nodes only.

        Goals are sampled once, when their node is expanded; when the lazy checks and realisations have
        pruned a whole subtree the tree is exhausted, although the goal distributions may hold feasible
        goals the first draw missed. Returns the number of goal nodes resampled; the caller runs more
        iterations.
        """
        exhausted = []
        for g in self.tree.nodes(NodeKind.GOAL):
            if g.pruned is not None or not g.children or any(c.pruned is None for c in g.children):
                continue
            if any(a.pruned is not None for a in self.tree.ancestors(g)):
                continue
            exhausted.append(g)
        resampled = 0
        for g in exhausted:
            if self._expand_goal_options(g):
                self.tree.backup(g)
                resampled += 1
        self.sync_stats()
        return resampled

    # ------------------------------------------------------------------ checks, pruning, scores

    def check(self, node: Node) -> bool:
        """Lazy goal check of a non-root step node; prunes it when infeasible."""
        t0 = time.perf_counter()
        prev = node.previous
        verdict: FeasibilityVerdict = self.problem.check_goal(
            prev.state, node.action, node.template, node.state
        )
        node.checked = True
        self.stats.check_goal_calls += 1
        self.stats.add_check_counts(verdict.counts)
        self.stats.time_s["check"] += time.perf_counter() - t0
        if not verdict.feasible:
            self.prune(node, "check_goal", verdict.reason or "infeasible goal", verdict.label)
        return verdict.feasible

    def prune(self, node: Node, stage: str, reason: str, label: str = "") -> None:
        """Set ``node`` to -inf for ``reason``, counted under ``label`` (the reason without its numbers)
        when the problem gave one, else under the reason itself."""
        self.tree.prune(node, stage, reason)
        self.stats.count_pruned(stage, label or reason)

    def score(self, state: State) -> float:
        return self.scores([state])[0]

    def scores(self, states: list[State]) -> list[float]:
        """Psi of several states, in one call when the problem scores many at once (``score_many``)."""
        many = getattr(self.problem, "score_many", None)
        out = [float(v) for v in many(states)] if many is not None else [float(self.problem.score(s)) for s in states]
        if any(math.isnan(v) for v in out):
            raise ValueError("problem.score returned NaN")
        return out

    def sync_stats(self) -> None:
        self.stats.nodes_by_kind = self.tree.counts()
        self.stats.root_value = self.tree.root.value
