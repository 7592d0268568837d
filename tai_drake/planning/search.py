"""Anytime tree search for teach-and-improvise (Algorithm 1 of the paper), problem-agnostic.

The tree has three node kinds (Fig. 4) plus the no-op terminal:

* action-selection nodes hold a state s_t; their children are one template-selection node per action and
  one no-op terminal whose value is Psi(s_t) (stopping here costs nothing);
* template-selection nodes (one action) have one goal-selection child per template;
* goal-selection nodes (one action + template) have one action-selection child per clustered goal option,
  carrying that option's (normalised) goal probability.

Each iteration selects a leaf (Boltzmann exploration at action/template nodes, goal probability at goal
nodes), runs the problem's lazy ``check_goal`` on it, expands it with every action, template and sampled
goal (new leaves valued Psi of their state) and backs the max values up to the root:
``action = max(children)``, ``template = max(children)``, ``goal = max(children) - action_cost``.
Retrieval descends greedily by value, realizes each step's trajectory, and on a failure marks that step's
node -inf and retrieves again, so the result is the best *feasible* plan, partial plans included.

Only ``TaskProblem`` is called: no Drake, no learned model, so the search is testable on a point world.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import TYPE_CHECKING, Any

import numpy as np

from tai_drake.planning.plan import Plan, PlanStep
from tai_drake.planning.problem import FeasibilityVerdict, GoalOption, StepRealization, TaskProblem
from tai_drake.planning.time_cap import TimeCap

if TYPE_CHECKING:
    from tai_drake.state import State

NEG_INF = -math.inf


class NodeKind(str, Enum):
    """The tree's node kinds (Fig. 4 of the paper) plus the no-op terminal."""
    ACTION = "action"
    TEMPLATE = "template"
    GOAL = "goal"
    NOOP = "noop"


@dataclass(frozen=True)
class SearchConfig:
    """Knobs of the search; the defaults suit Psi in [0, 1] and action costs around 0.01-0.1.

    Boltzmann temperature at a node visited N times before: ``tau(N) = max(tau_min, tau0 / (1 + tau_decay*N))``.
    With ``tau0 = 1`` the Psi differences (at most 1) change the odds by at most e: near uniform at first;
    after ~100 visits tau ~ 0.09 and after ~1000 visits tau ~ 0.01, i.e. practically greedy.

    ``max_depth`` bounds the plan length: action-selection nodes with ``max_depth`` actions above them are
    never expanded (they stay valid stopping points). It keeps the tree finite when every goal keeps
    offering moves of equal value.

    ``tie_tolerance``: values closer than this count as equal in retrieval; the no-op wins ties (shorter
    plan), then the higher goal probability, then creation order.
    """

    tau0: float = 1.0
    tau_decay: float = 0.1
    tau_min: float = 1e-3
    max_depth: int = 6
    tie_tolerance: float = 1e-12
    # Moving the object that was just moved again is dominated: a single move straight to the second pose
    # reaches the same state for one action cost (and the goal sampling offers such poses too). Without this
    # the search fills its depth with small re-adjustments of the most heavily weighted object.
    repeat_actions: bool = False
    # Retrieval budgets in attempts (recommend + realise), so that they decide the same plan on any machine.
    # Algorithm 1 retrieves until a feasible plan is found, so after ``retrieve_attempts`` retrieval stops
    # early only with a proven prefix that already completes the task; otherwise it goes on until a path
    # realises whole or ``retrieve_attempts_max`` attempts are spent too, and then returns the best prefix
    # proven feasible (a partial plan that stops where realisation stopped), or the empty plan if none
    # improves on the start. None: no limit.
    retrieve_attempts: int | None = None
    retrieve_attempts_max: int | None = None
    # Rounds of "grow the tree again, retrieve again" that ``solve`` runs while the retrieved plan does not
    # complete the task: realisation failures prune the valuable branches, and the tree may then hold
    # nothing better than a partial plan, though more iterations would find other goals (Task 1's trial 9,
    # evaluation seed 2: the second failed small-box step left a three-step partial plan the best).
    regrow_rounds: int = 0

    def temperature(self, visits: int) -> float:
        return max(self.tau_min, self.tau0 / (1.0 + self.tau_decay * visits))


@dataclass(eq=False)
class Node:
    """One tree node. ``action``/``template`` name the move that leads to this node (None at the root).

    ``depth`` is the number of actions applied to reach the node's state (template/goal nodes share the
    depth of the action-selection node they branch from). ``pruned`` holds the reason a node got -inf.
    """

    id: int
    kind: NodeKind
    depth: int
    state: State
    parent: Node | None
    action: str | None = None
    template: str | None = None
    probability: float = 1.0
    goal_pose: Any = None
    psi: float = math.nan
    value: float = NEG_INF
    visits: int = 0
    children: list[Node] = field(default_factory=list)
    expanded: bool = False
    checked: bool = False
    solved: bool = False
    pruned: str | None = None
    prune_stage: str | None = None
    pending: Any = None  # the problem's goal, to be refined when first selected (``TaskProblem.refine_goal``)

    @property
    def previous(self) -> Node | None:
        """The action-selection node this action-selection node's step starts from."""
        if self.kind is not NodeKind.ACTION or self.parent is None:
            return None
        return self.parent.parent.parent  # goal -> template -> action

    @property
    def label(self) -> str:
        if self.kind is NodeKind.ACTION:
            return "root" if self.parent is None else f"{self.action}@{self.template}#{self.id}"
        if self.kind is NodeKind.TEMPLATE:
            return f"move {self.action}"
        if self.kind is NodeKind.GOAL:
            return f"{self.action} rel {self.template}"
        return "no-op"

    def __repr__(self) -> str:
        return (
            f"Node({self.id}, {self.kind.value}, {self.label}, depth={self.depth}, value={self.value:.4g}, "
            f"visits={self.visits}{', pruned=' + repr(self.pruned) if self.pruned else ''})"
        )


@dataclass(frozen=True)
class Branch:
    """A candidate plan in the tree: the path to an action-selection node, then stop."""

    objective: float
    psi: float
    nodes: tuple[Node, ...]

    @property
    def steps(self) -> tuple[tuple[str, str], ...]:
        return tuple((n.action, n.template) for n in self.nodes)


@dataclass(frozen=True)
class PrunedNode:
    """A node set to -inf, with the stage that pruned it and why (for inspecting the tree)."""
    node: Node
    stage: str  # "check_goal", "realize_step", "sample_goals", "templates"
    reason: str


class SearchTree:
    """The tree plus read-only inspection helpers (for tutorials and debugging)."""

    def __init__(self, root: Node, action_cost: float):
        self.root = root
        self.action_cost = action_cost
        self._nodes: list[Node] = [root]
        self._pruned: list[PrunedNode] = []

    def __len__(self) -> int:
        return len(self._nodes)

    def _add(self, node: Node) -> Node:
        if node.parent is not None:
            node.parent.children.append(node)
        self._nodes.append(node)
        return node

    def nodes(self, kind: NodeKind | str | None = None) -> Iterator[Node]:
        """All nodes in creation order, optionally of one kind."""
        kind = None if kind is None else NodeKind(kind)
        return (n for n in self._nodes if kind is None or n.kind is kind)

    def counts(self) -> dict[str, int]:
        out = {k.value: 0 for k in NodeKind}
        for n in self._nodes:
            out[n.kind.value] += 1
        return out

    def pruned(self) -> list[PrunedNode]:
        """Nodes set to -inf, in pruning order, with the stage and reason."""
        return list(self._pruned)

    def path(self, node: Node) -> tuple[Node, ...]:
        """Action-selection nodes from the first step to ``node`` (the root excluded)."""
        out = []
        while node is not None and node.parent is not None:
            if node.kind is NodeKind.ACTION:
                out.append(node)
            node = node.parent
        return tuple(reversed(out))

    def best_branches(self, k: int = 5) -> list[Branch]:
        """The ``k`` best stop-here candidates: objective Psi(s) - depth * cost, pruned subtrees excluded.

        These are what the root value ranks (before trajectories are checked); leaves not yet checked
        by ``check_goal`` are included. Ties go to shorter plans, then creation order.
        """
        out = []
        stack = [self.root]
        while stack:
            n = stack.pop()
            if n.pruned is not None:
                continue
            if n.kind is NodeKind.ACTION:
                out.append(n)
            stack.extend(c for c in n.children if c.kind is not NodeKind.NOOP)
        out.sort(key=lambda n: (-(n.psi - n.depth * self.action_cost), n.depth, n.id))
        return [Branch(n.psi - n.depth * self.action_cost, n.psi, self.path(n)) for n in out[:k]]

    def format(self, max_depth: int = 1) -> str:
        """Indented text dump of the tree down to ``max_depth`` actions (for notebooks)."""
        lines: list[str] = []

        def walk(n: Node, indent: int) -> None:
            extra = f" p={n.probability:.2f} psi={n.psi:.3f}" if n.kind is NodeKind.ACTION else ""
            tag = f" PRUNED({n.prune_stage}: {n.pruned})" if n.pruned else ""
            lines.append(f"{'  ' * indent}{n.label} v={n.value:.4f} N={n.visits}{extra}{tag}")
            if n.kind is NodeKind.ACTION and n.depth >= max_depth:
                return
            for c in n.children:
                walk(c, indent + 1)

        walk(self.root, 0)
        return "\n".join(lines)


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


@dataclass(frozen=True)
class SearchResult:
    """What ``solve`` returns: the plan, the tree to inspect and the counters."""
    plan: Plan
    tree: SearchTree
    stats: SearchStats


ProgressFn = Callable[[int, float], None]


class TreeSearch:
    """Algorithm 1 as an object, so a tutorial can run iterations, inspect the tree, then retrieve."""

    def __init__(self, problem: TaskProblem, *, rng: np.random.Generator, config: SearchConfig | None = None):
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator (the search uses no global RNG)")
        self.problem = problem
        self.rng = rng
        self.config = config or SearchConfig()
        self.cost = float(problem.action_cost)
        self.stats = SearchStats()
        s0 = problem.initial_state
        psi0 = self._score(s0)
        root = Node(0, NodeKind.ACTION, 0, s0, None, psi=psi0, value=psi0, checked=True)
        self.tree = SearchTree(root, self.cost)
        self._realized: dict[int, tuple[Any, StepRealization]] = {}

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
        self._sync_stats()
        return self.stats

    def iterate(self) -> Node:
        """One iteration: SelectLeafNode, ExpandNode, UpdateValues. Returns the selected leaf."""
        t0 = time.perf_counter()
        leaf = self._select()
        t1 = time.perf_counter()
        self.stats.time_s["select"] += t1 - t0
        check_before, refine_before = self.stats.time_s["check"], self.stats.time_s["refine"]
        self._expand(leaf)
        self._backup(leaf)
        self.stats.time_s["expand"] += (time.perf_counter() - t1 - (self.stats.time_s["check"] - check_before)
                                        - (self.stats.time_s["refine"] - refine_before))
        self.stats.iterations += 1
        return leaf

    def _select(self) -> Node:
        node = self.tree.root
        while node.children:
            live = [c for c in node.children if not c.solved and c.value > NEG_INF]
            if not live:  # an unsolved node always has an unsolved, finite child (see _refresh)
                raise RuntimeError(f"search invariant broken at {node!r}")
            if node.kind is NodeKind.GOAL:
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

    def _expand(self, leaf: Node) -> None:
        self._refine(leaf)
        if not leaf.checked and not self._check(leaf):
            return
        if leaf.depth >= self.config.max_depth:
            leaf.solved = True  # a stopping point only: the depth guard
            self.stats.depth_limited += 1
            return
        p = self.problem
        state = leaf.state
        self._add(leaf, NodeKind.NOOP, state, action=p.noop, psi=leaf.psi, value=leaf.psi, solved=True)
        for action in p.actions(state):
            if action == p.noop or (not self.config.repeat_actions and action == leaf.action):
                continue
            t_node = self._add(leaf, NodeKind.TEMPLATE, state, action=action)
            for template in p.templates(action):
                g_node = self._add(t_node, NodeKind.GOAL, state, action=action, template=template)
                if not self._add_goal_options(g_node):
                    self._prune(g_node, "sample_goals", "no goal options")
                else:
                    self._refresh(g_node)
            if not t_node.children:
                self._prune(t_node, "templates", "no templates")
            else:
                self._refresh(t_node)
        leaf.expanded = True

    def _add_goal_options(self, g_node: Node) -> int:
        """Sample the goal node's action goals into new action-selection children; returns how many."""
        action, template, state = g_node.action, g_node.template, g_node.state
        options = list(self.problem.sample_goals(state, action, template, self.rng))
        probs = np.array([max(float(o.probability), 0.0) for o in options], float)
        if len(options) and probs.sum() > 0.0:
            probs = probs / probs.sum()
        else:  # no usable probabilities: treat the options as equally likely
            probs = np.full(len(options), 1.0 / max(len(options), 1))
        for option, prob, psi in zip(options, probs, self._scores([o.state for o in options]), strict=True):
            self._add(g_node, NodeKind.ACTION, option.state, action=action, template=template,
                      probability=float(prob), goal_pose=option.goal_pose, psi=psi, value=psi,
                      depth=g_node.depth + 1, pending=option.pending)
        return len(options)

    def _refine(self, node: Node) -> bool:
        """A goal the problem left to be sharpened when first selected gets its final state now (its value
        then is the new state's Psi, backed up). Returns whether anything changed."""
        if node.pending is None:
            return False
        t0 = time.perf_counter()
        goal = node.parent
        opt = self.problem.refine_goal(goal.state, node.action, node.template,
                                       GoalOption(node.state, node.probability, node.goal_pose, node.pending))
        node.state, node.goal_pose, node.pending = opt.state, opt.goal_pose, None
        node.psi = node.value = self._score(opt.state)
        self.stats.refined_goals += 1
        self.stats.time_s["refine"] += time.perf_counter() - t0
        self._backup(goal)
        return True

    def resample_exhausted(self) -> int:
        """Fresh goal samples for every goal node whose options were all pruned, below live nodes only.

        Goals are sampled once, when their node is expanded; when the lazy checks and realisations have
        pruned a whole subtree the tree is exhausted, although the goal distributions may hold feasible
        goals the first draw missed (Task 1's trial 42, evaluation seed 2: every first-step lid goal was in
        collision, unsupported or out of reach; the fresh draw had feasible lid goals, though no small-box
        goal after them was). Returns the number of goal nodes resampled; the caller runs more iterations.
        """
        exhausted = []
        for g in self.tree.nodes(NodeKind.GOAL):
            if g.pruned is not None or not g.children or any(c.pruned is None for c in g.children):
                continue
            if any(a.pruned is not None for a in self._ancestors(g)):
                continue
            exhausted.append(g)
        resampled = 0
        for g in exhausted:
            if self._add_goal_options(g):
                self._backup(g)
                resampled += 1
        self._sync_stats()
        return resampled

    @staticmethod
    def _ancestors(node: Node) -> Iterator[Node]:
        node = node.parent
        while node is not None:
            yield node
            node = node.parent

    def _add(self, parent: Node, kind: NodeKind, state: State, *, depth: int | None = None, **kw) -> Node:
        depth = parent.depth if depth is None else depth
        return self.tree._add(Node(len(self.tree), kind, depth, state, parent, **kw))

    def _check(self, node: Node) -> bool:
        """Lazy goal check of a non-root action-selection node; prunes it when infeasible."""
        t0 = time.perf_counter()
        prev = node.previous
        verdict: FeasibilityVerdict = self.problem.check_goal(
            prev.state, node.action, node.template, node.state
        )
        node.checked = True
        self.stats.check_goal_calls += 1
        for k, c in verdict.counts.items():
            self.stats.check_counts[k] = self.stats.check_counts.get(k, 0) + int(c)
        self.stats.time_s["check"] += time.perf_counter() - t0
        if not verdict.feasible:
            self._prune(node, "check_goal", verdict.reason or "infeasible goal")
        return verdict.feasible

    def _prune(self, node: Node, stage: str, reason: str) -> None:
        node.value = NEG_INF
        node.solved = True
        node.pruned = reason
        node.prune_stage = stage
        self.tree._pruned.append(PrunedNode(node, stage, reason))
        key = f"{stage}: {reason}"
        self.stats.pruned_by_reason[key] = self.stats.pruned_by_reason.get(key, 0) + 1

    def _refresh(self, node: Node) -> None:
        """Max-value backup of one node from its children (UpdateValues)."""
        if node.pruned is not None or node.kind is NodeKind.NOOP:
            return
        if node.kind is NodeKind.ACTION and not node.expanded:
            return  # leaf: keeps Psi (or is a depth-limited stopping point)
        if not node.children:
            return
        best = max(c.value for c in node.children)
        node.value = best - self.cost if node.kind is NodeKind.GOAL else best
        node.solved = all(c.solved for c in node.children)

    def _backup(self, node: Node | None) -> None:
        while node is not None:
            self._refresh(node)
            node = node.parent

    def _score(self, state: State) -> float:
        return self._scores([state])[0]

    def _scores(self, states: list[State]) -> list[float]:
        """Psi of several states, in one call when the problem scores many at once (``score_many``)."""
        many = getattr(self.problem, "score_many", None)
        out = [float(v) for v in many(states)] if many is not None else [float(self.problem.score(s)) for s in states]
        if any(math.isnan(v) for v in out):
            raise ValueError("problem.score returned NaN")
        return out

    def _sync_stats(self) -> None:
        self.stats.nodes_by_kind = self.tree.counts()
        self.stats.root_value = self.tree.root.value

    # ------------------------------------------------------------------ retrieval (lines 12-16)

    def recommend(self) -> tuple[Node, ...]:
        """RecommendBestPlan: greedy descent by value until the no-op (or a leaf) is best."""
        tol = self.config.tie_tolerance
        node = self.tree.root
        path = []
        while node.children:
            best = _best(node.children, tol, prefer=lambda c: c.kind is NodeKind.NOOP)
            if best.kind is NodeKind.NOOP or best.value == NEG_INF:
                break
            goal = _best(best.children, tol)
            nxt = _best(goal.children, tol, prefer=None, key=lambda c: c.probability)
            if nxt.value == NEG_INF:  # cannot happen with consistent backups; stop rather than loop
                break
            path.append(nxt)
            node = nxt
        return tuple(path)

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
                if any([self._refine(n) for n in path if n.pending is not None]):
                    continue  # sharpened goals have new values: recommend again
                self.stats.retrievals += 1
                attempts += 1
                if status is not None:
                    status(f"retrieval attempt {attempts}" + (f" (of up to {hard})" if hard is not None else "")
                           + f": checking and realising a {len(path)}-step plan")
                steps, failed = self._realize_path(path, time_cap)
                if failed is None:
                    chosen = (path, steps)
                    break
                if steps:  # a feasible prefix: remember the best one as the fall-back partial plan
                    prefix = path[:len(steps)]
                    value = prefix[-1].psi - self.cost * len(steps)
                    if best_prefix is None or value > best_prefix[0]:
                        best_prefix = (value, prefix, steps)
                self._backup(failed)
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
            self._sync_stats()
        return self._make_plan(*chosen)  # after the bookkeeping: the plan's stats include this retrieval

    def _fallback(self, best_prefix) -> tuple[tuple[Node, ...], list[PlanStep]]:
        """The plan retrieval returns when it stops early: the best proven prefix if it improves on the
        start, else the empty plan."""
        if best_prefix is not None and best_prefix[0] > self.tree.root.psi:
            return best_prefix[1], best_prefix[2]
        return (), []

    def _realize_path(self, path: tuple[Node, ...], time_cap: TimeCap | None = None
                      ) -> tuple[list[PlanStep], Node | None]:
        # every lazy check of the path before any realisation: a path whose last goal fails its check then
        # costs no re-realisation of the steps before it (Task 3 from its initial state: 15 retrievals, each
        # realising both doors anew for other door goals, before a cereal goal failed its check)
        for node in path:
            if time_cap is not None and time_cap.stops("retrieval"):
                return [], node  # not checked, not pruned: the caller stops retrieving
            if not node.checked and not self._check(node):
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
                self._prune(node, "realize_step", real.reason or "infeasible trajectory")
                return steps, node
            steps.append(replace(step, payload=real.payload))
            context = real.end_context
            prev = node
        return steps, None

    def _make_plan(self, path: tuple[Node, ...], steps: list[PlanStep]) -> Plan:
        root = self.tree.root
        psi_final = path[-1].psi if path else root.psi
        self._sync_stats()
        return Plan(
            steps=tuple(steps),
            psi_start=root.psi,
            psi_final=psi_final,
            total_cost=self.cost * len(steps),
            feasible=True,
            complete=bool(self.problem.is_complete(path[-1].state if path else root.state)),
            stats=self.stats.as_dict(timings=False),
        )


def _best(
    nodes: list[Node],
    tol: float,
    prefer: Callable[[Node], bool] | None = None,
    key: Callable[[Node], float] | None = None,
) -> Node:
    """Highest value; within ``tol``: a preferred node, else the highest ``key``, else the first created."""
    top = max(n.value for n in nodes)
    tied = [n for n in nodes if n.value >= top - tol] if top > NEG_INF else list(nodes)
    if prefer is not None:
        for n in tied:
            if prefer(n):
                return n
    if key is not None:
        return max(tied, key=key)  # max() keeps the first of equal keys
    return tied[0]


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
