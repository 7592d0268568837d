"""What a teach-and-improvise planning problem offers the search (the description, not the algorithm).

The search (``planning.search``) knows nothing about Drake, learned models or the robot: it only calls the
members of :class:`TaskProblem`. The Drake-side implementation binds the learned intention score Psi, the
learned action goal distributions and the kinematic / collision / trajectory checks behind these calls; a
test can bind a kinematics-free point world instead. This mirrors PDDLStream's ``language/`` (what a
problem is) versus ``algorithms/`` (how it is solved) split.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    import numpy as np
    from pydrake.math import RigidTransform

    from tai_drake.planning.plan import PlanStep
    from tai_drake.state import State


@dataclass(frozen=True)
class GoalOption:
    """One clustered goal of an action under a template: the resulting state and its goal probability.

    ``goal_pose`` is the world pose of the moved object in ``state`` (the cluster's mean pose); it is kept
    separately so a plan step can say where the object goes without diffing states. ``pending``: not None
    when the problem left the goal to be sharpened once the search first selects it
    (``TaskProblem.refine_goal``, given the option back); the problem's own data, opaque to the search.
    """

    state: State
    probability: float
    goal_pose: RigidTransform
    pending: Any = None


@dataclass(frozen=True)
class FeasibilityVerdict:
    """Outcome of the lazy goal check; ``counts`` are the problem's own diagnostics (IK calls, ...).

    ``reason`` says why a goal is infeasible in full (depths, distances included: it is kept on the pruned
    node); ``label``, set by the problem, is that reason without its numbers, so that the search's prune
    counts add up equal causes. Empty: the search counts by the reason.
    """

    feasible: bool
    reason: str = ""
    counts: Mapping[str, int] = field(default_factory=dict)
    label: str = ""


@dataclass(frozen=True)
class StepRealization:
    """Outcome of generating one plan step's full trajectory.

    ``payload`` is opaque to the search (the joint trajectory, later) and ends up in ``PlanStep.payload``;
    ``end_context`` (e.g. the robot configuration where the step ended) is handed to the next step.
    ``label``: the reason without its numbers, as for :class:`FeasibilityVerdict`.
    """

    feasible: bool
    reason: str = ""
    payload: Any = None
    end_context: Any = None
    label: str = ""


@runtime_checkable
class TaskProblem(Protocol):
    """The interface the anytime tree search consumes.

    Actions are object names (``actions`` never needs to list the no-op: the search adds it). Templates
    are reference object names, the action's own object included (the self template). Every call gets
    states the problem produced itself (``initial_state`` or a ``GoalOption.state``).
    """

    @property
    def initial_state(self) -> State:
        """The start state s0 (the root of the tree)."""
        ...

    @property
    def action_cost(self) -> float:
        """The constant cost(a) of every non-no-op action; it makes shorter plans win ties in Psi."""
        ...

    @property
    def noop(self) -> str:
        """Name of the special no-op action a0 (never moves anything, never costs)."""
        ...

    def is_complete(self, state: State) -> bool:
        """Does a plan ending in ``state`` accomplish the learned task (as opposed to a partial solution)?"""
        ...

    def actions(self, state: State) -> Sequence[str]:
        """Objects that may be moved in ``state``."""
        ...

    def templates(self, action: str) -> Sequence[str]:
        """Reference objects of the action's templates (including ``action`` itself for the self template)."""
        ...

    def sample_goals(
        self, state: State, action: str, template: str, rng: np.random.Generator
    ) -> Sequence[GoalOption]:
        """Clustered goal options of moving ``action`` relative to ``template`` from ``state``.

        Probabilities need not be normalised (the search normalises them per goal-selection node); all
        randomness must come from ``rng`` so the search is reproducible.
        """
        ...

    def refine_goal(self, parent_state: State, action: str, template: str, option: GoalOption) -> GoalOption:
        """The final form of an option ``sample_goals`` returned with ``pending`` set, asked for when the
        search first selects it (most sampled goals never are): its state, pose and probability, ``pending``
        None. A problem whose options are final as sampled returns ``option`` unchanged."""
        ...

    def score(self, state: State) -> float:
        """Intention likelihood Psi(state) in [0, 1]."""
        ...

    def check_goal(
        self, parent_state: State, action: str, template: str, child_state: State
    ) -> FeasibilityVerdict:
        """Lazy check of a goal state, run when its leaf is selected for expansion (or retrieved).

        Objects collision free and supported; the object reachable for grasping in ``parent_state`` and
        for placing in ``child_state``. Never called twice for the same tree node.
        """
        ...

    def realize_step(self, context: Any, step: PlanStep) -> StepRealization:
        """Generate and check the full trajectory of one plan step.

        ``context`` is the previous step's ``end_context`` (``None`` for the first step: the problem knows
        the start). ``step.payload`` is ``None`` on the way in. Never called twice for the same node and
        the same context object.
        """
        ...
