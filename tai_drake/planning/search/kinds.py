"""The tree's node kinds and the one table of rules the search reads for each of them.

Growth (``growth``), backup and inspection (``tree``) and retrieval (``retrieval``) never branch on a
node's kind: they look its :class:`KindRule` up in :data:`KIND_RULES`. Adding a node kind therefore takes:

1. a member of :class:`NodeKind` and its entry in :data:`KIND_RULES` (what its children are, how it is
   expanded, selected, backed up and recommended, whether it carries a state reached by an action);
2. if it expands in a new way, an :class:`Expansion` member and its expansion function, registered in
   ``TreeGrowth.expansions`` (a generator that adds the node's children one by one); and the kind that
   is to have it as a child lists it in its ``children`` and creates it in its expansion function.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from types import MappingProxyType


class NodeKind(str, Enum):
    """The tree's node kinds (Fig. 4 of the paper) plus the no-op terminal."""
    ACTION = "action"
    TEMPLATE = "template"
    GOAL = "goal"
    NOOP = "noop"


class Expansion(str, Enum):
    """What a node's children are drawn from when it is expanded."""
    ACTIONS = "actions"  # the problem's actions in the node's state, plus the no-op
    TEMPLATES = "templates"  # the action's templates
    GOAL_OPTIONS = "goal_options"  # the sampled, clustered goals of the action under the template


class Selection(str, Enum):
    """How leaf selection weighs a node's live children."""
    BOLTZMANN = "boltzmann"  # exp(value / temperature(visits))
    PROBABILITY = "probability"  # the children's goal probabilities


class TieBreak(str, Enum):
    """Which of a node's children retrieval takes among those of equal value (within the tolerance)."""
    PREFER_TERMINAL = "prefer_terminal"  # the no-op: the shorter plan
    CREATION = "creation"  # the first created
    PROBABILITY = "probability"  # the higher goal probability


@dataclass(frozen=True)
class KindRule:
    """How the search treats the nodes of one kind.

    ``step``: the node carries the state an action reached (an action-selection node, the end of a plan
    step); it adds one to the depth, is checked lazily and is what plans and branches are made of.
    ``eager``: expanded as soon as it is created (otherwise only when selected as a leaf).
    ``terminal``: never expanded; choosing it means stopping where its parent's state is.
    ``charges_action``: its backed-up value is its best child's minus the action cost (the node that
    commits to one move). ``empty_prune``: (stage, reason) it is pruned with when its eager expansion
    gave it no children. ``label``: format of its label, from the node's fields.
    """

    children: tuple[NodeKind, ...]
    expansion: Expansion | None
    selection: Selection
    tie_break: TieBreak
    label: str
    step: bool = False
    eager: bool = False
    terminal: bool = False
    charges_action: bool = False
    empty_prune: tuple[str, str] | None = None


KIND_RULES: Mapping[NodeKind, KindRule] = MappingProxyType({
    NodeKind.ACTION: KindRule(
        children=(NodeKind.NOOP, NodeKind.TEMPLATE), expansion=Expansion.ACTIONS,
        selection=Selection.BOLTZMANN, tie_break=TieBreak.PREFER_TERMINAL,
        label="{action}@{template}#{id}", step=True,
    ),
    NodeKind.TEMPLATE: KindRule(
        children=(NodeKind.GOAL,), expansion=Expansion.TEMPLATES,
        selection=Selection.BOLTZMANN, tie_break=TieBreak.CREATION,
        label="move {action}", eager=True, empty_prune=("templates", "no templates"),
    ),
    NodeKind.GOAL: KindRule(
        children=(NodeKind.ACTION,), expansion=Expansion.GOAL_OPTIONS,
        selection=Selection.PROBABILITY, tie_break=TieBreak.PROBABILITY,
        label="{action} rel {template}", eager=True, charges_action=True,
        empty_prune=("sample_goals", "no goal options"),
    ),
    NodeKind.NOOP: KindRule(
        children=(), expansion=None, selection=Selection.BOLTZMANN, tie_break=TieBreak.CREATION,
        label="no-op", terminal=True,
    ),
})


def rule(kind: NodeKind) -> KindRule:
    """The rule of one node kind."""
    return KIND_RULES[kind]
