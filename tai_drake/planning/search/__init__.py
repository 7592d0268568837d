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

The modules: ``kinds`` (the node kinds and the one table of their rules; how to add a kind is told
there), ``tree`` (nodes, backup, inspection), ``growth`` (select, expand, check, refine), ``retrieval``
(recommend, realize, fall back, make the plan), ``anytime`` (``solve``), ``config`` and ``stats``.
"""

from tai_drake.planning.search.anytime import SearchResult, solve
from tai_drake.planning.search.config import SearchConfig
from tai_drake.planning.search.growth import ProgressFn, TreeGrowth
from tai_drake.planning.search.kinds import KIND_RULES, KindRule, NodeKind
from tai_drake.planning.search.retrieval import TreeSearch
from tai_drake.planning.search.stats import SearchStats
from tai_drake.planning.search.tree import Branch, Node, PrunedNode, SearchTree

__all__ = [
    "KIND_RULES", "Branch", "KindRule", "Node", "NodeKind", "ProgressFn", "PrunedNode", "SearchConfig",
    "SearchResult", "SearchStats", "SearchTree", "TreeGrowth", "TreeSearch", "solve",
]
