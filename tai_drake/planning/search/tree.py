"""The search tree: its nodes, the max-value backup and read-only inspection (for tutorials and debugging).

How a node is backed up and which nodes are plan steps come from the kind table (``kinds.KIND_RULES``);
growing the tree and retrieving plans from it are ``growth`` and ``retrieval``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from tai_drake.planning.search.kinds import NodeKind, rule

if TYPE_CHECKING:
    from tai_drake.state import State

NEG_INF = -math.inf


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
        """The step node (action-selection node) this step node's step starts from."""
        if not rule(self.kind).step or self.parent is None:
            return None
        node = self.parent
        while not rule(node.kind).step:
            node = node.parent
        return node

    @property
    def label(self) -> str:
        if self.parent is None:
            return "root"
        return rule(self.kind).label.format(action=self.action, template=self.template, id=self.id)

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
    """The tree: adding, pruning and backing up nodes, plus read-only inspection helpers."""

    def __init__(self, root: Node, action_cost: float):
        self.root = root
        self.action_cost = action_cost
        self._nodes: list[Node] = [root]
        self._pruned: list[PrunedNode] = []

    def __len__(self) -> int:
        return len(self._nodes)

    def add(self, parent: Node, kind: NodeKind, state: State, **fields) -> Node:
        """A new child of ``parent``; a step kind is one action deeper than its parent."""
        if kind not in rule(parent.kind).children:
            raise ValueError(f"a {parent.kind.value} node has no {kind.value} children")
        depth = parent.depth + 1 if rule(kind).step else parent.depth
        node = Node(len(self._nodes), kind, depth, state, parent, **fields)
        parent.children.append(node)
        self._nodes.append(node)
        return node

    def prune(self, node: Node, stage: str, reason: str) -> None:
        """Set ``node`` to -inf (solved: nothing below it is searched again), recording why."""
        node.value = NEG_INF
        node.solved = True
        node.pruned = reason
        node.prune_stage = stage
        self._pruned.append(PrunedNode(node, stage, reason))

    def refresh(self, node: Node) -> None:
        """Max-value backup of one node from its children (UpdateValues).

        A node without children keeps its value: a leaf keeps Psi (or is a depth-limited stopping point),
        the no-op is Psi of its parent's state, a pruned node is -inf.
        """
        if node.pruned is not None or not node.children:
            return
        best = max(c.value for c in node.children)
        node.value = best - self.action_cost if rule(node.kind).charges_action else best
        node.solved = all(c.solved for c in node.children)

    def backup(self, node: Node | None) -> None:
        """Refresh ``node`` and every ancestor up to the root."""
        while node is not None:
            self.refresh(node)
            node = node.parent

    @staticmethod
    def ancestors(node: Node) -> Iterator[Node]:
        node = node.parent
        while node is not None:
            yield node
            node = node.parent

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
        """Step nodes (action-selection nodes) from the first step to ``node`` (the root excluded)."""
        out = []
        while node is not None and node.parent is not None:
            if rule(node.kind).step:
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
            if rule(n.kind).step:
                out.append(n)
            stack.extend(c for c in n.children if not rule(c.kind).terminal)
        out.sort(key=lambda n: (-(n.psi - n.depth * self.action_cost), n.depth, n.id))
        return [Branch(n.psi - n.depth * self.action_cost, n.psi, self.path(n)) for n in out[:k]]

    def format(self, max_depth: int = 1) -> str:
        """Indented text dump of the tree down to ``max_depth`` actions (for notebooks)."""
        lines: list[str] = []

        def walk(n: Node, indent: int) -> None:
            step = rule(n.kind).step
            extra = f" p={n.probability:.2f} psi={n.psi:.3f}" if step else ""
            tag = f" PRUNED({n.prune_stage}: {n.pruned})" if n.pruned else ""
            lines.append(f"{'  ' * indent}{n.label} v={n.value:.4f} N={n.visits}{extra}{tag}")
            if step and n.depth >= max_depth:
                return
            for c in n.children:
                walk(c, indent + 1)

        walk(self.root, 0)
        return "\n".join(lines)
