"""The learned task T = <O, A, Psi>: the intention likelihood and the action library, saved as one JSON file.

Objects declared symmetric about their z axis (``symmetric``) enter every state spin-free
(:func:`tai_drake.poses.without_spin`): a bowl's arbitrary heading in the demonstrations would otherwise
be learned as part of "next to the bowl" and turn every goal around with it. Psi goes further
(:func:`tai_drake.poses.symmetric_relative`): relative to a symmetric object only the distance, height and
orientation toward it count, not the bearing round it, which a handful of demonstrations would otherwise
pin to a few spots on a ring (a cereal box set 30 deg round the bowl from every demonstration scored ~0).

``extras`` is a hook for the action motion models (learned elsewhere): JSON-able dicts stored verbatim under their
key, so they travel with the task model without this module knowing their structure.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from tai_drake.atomic_files import write_json_atomic
from tai_drake.learning.intention import (
    DEFAULT_BANDWIDTH_RULE,
    DEFAULT_ENTROPY_SAMPLES,
    BandwidthRule,
    IntentionModel,
    stack_states,
)
from tai_drake.learning.templates import (
    DEFAULT_CLUSTERING,
    DEFAULT_N_GOAL_SAMPLES,
    NOOP,
    ActionExample,
    ActionExampleLike,
    ActionLibrary,
    Goal,
    GoalClustering,
    Template,
)
from tai_drake.poses import to_rigid_transform, without_spin
from tai_drake.state import State

FORMAT = "tai_drake.task_model"
FORMAT_VERSION = 1


class TaskModel:
    """Psi plus the action library, fitted from the demonstrations' final states and their segmented actions."""

    def __init__(self, bandwidth_rule: BandwidthRule = DEFAULT_BANDWIDTH_RULE,
                 n_entropy_samples: int = DEFAULT_ENTROPY_SAMPLES, clustering: GoalClustering = DEFAULT_CLUSTERING,
                 symmetric: Sequence[str] = ()):
        self.bandwidth_rule = bandwidth_rule
        self.n_entropy_samples = int(n_entropy_samples)
        self.clustering = clustering
        self.symmetric = tuple(sorted(symmetric))
        self.extras: dict[str, dict] = {}

    def canonical(self, state: State) -> State:
        """``state`` with the symmetric objects' spin removed (the state every model method sees)."""
        out = state
        for name in self.symmetric:
            if name in state.objects:
                out = out.with_object(name, to_rigid_transform(without_spin(state.pose(name).GetAsMatrix4())))
        return out

    def fit(
        self,
        final_states: Sequence[State],
        action_examples: Sequence[ActionExampleLike],
        initial_states: Sequence[State] | None = None,
        *,
        rng: np.random.Generator,
    ) -> TaskModel:
        """Objects of the action examples count as moved (plus any seen moving from ``initial_states``)."""
        c = self.canonical
        final_states = [c(s) for s in final_states]
        initial_states = None if initial_states is None else [c(s) for s in initial_states]
        action_examples = [ActionExample(a.object, c(a.state_before), c(a.state_after)) for a in action_examples]
        self.library = ActionLibrary.fit(action_examples, self.bandwidth_rule, self.clustering)
        self.intention = IntentionModel(self.bandwidth_rule, self.n_entropy_samples).fit(
            final_states, initial_states, moved=self.library.manipulated or None, symmetric=self.symmetric, rng=rng)
        # References by leave-one-out: each demonstration scored by the kernels of the others. Scored with
        # its own kernel included, every demonstration is at a peak of every relation at once, which no new
        # state can be (a cereal box perfectly beside a bowl elsewhere on the table got ~0.5 of that).
        iw = self.intention
        p = iw.relation_scores_matrices(stack_states(final_states, iw.names_))  # (N, R)
        n = len(final_states)
        if n > 1:
            p = np.clip((n * p - 1.0) / (n - 1), 0.0, None)  # the kernel is 1 at its own centre
        w = np.array([iw.weights_[r] for r in iw.relations_])
        self._reference = float(np.median(iw.eta_ * (p @ w)))
        part = {o: np.array([o in r for r in iw.relations_]) for o in self.library.manipulated}
        self._object_reference = {o: float(np.median(p[:, m] @ w[m])) for o, m in part.items()}
        return self

    # -- planner-facing API

    @property
    def actions(self) -> tuple[str, ...]:
        """Manipulated objects (one action each, named after the object), then :data:`NOOP`."""
        return self.library.actions

    @property
    def noop(self) -> str:
        return NOOP

    def templates(self, action: str) -> tuple[Template, ...]:
        return self.library.templates(action)

    def sample_goals(self, state: State, action: str, template: Template | str,
                     n_samples: int = DEFAULT_N_GOAL_SAMPLES, *, rng: np.random.Generator) -> list[Goal]:
        return self.library.sample_goals(self.canonical(state), action, template, n_samples, rng=rng)

    def score(self, state: State) -> float:
        return float(self.score_many([state])[0])

    def score_many(self, states: Sequence[State]) -> np.ndarray:
        """Psi of many states in one call; the symmetric objects' spin is removed on the stacked matrices."""
        names = self.intention.names_
        T = stack_states(states, names)
        for name in self.symmetric:
            if name in names:
                k = names.index(name)
                T[:, k] = without_spin(T[:, k])
        return self.intention.score_matrices(T)

    def score_placements(self, state: State, obj: str, X_WO: np.ndarray) -> np.ndarray:
        """Psi of ``state`` with ``obj`` at each of the poses ``(M, 4, 4)``, in one vectorised call (a goal
        search scores hundreds of candidate placements of one object at a time)."""
        return self.placement_scorer(state, obj)(X_WO)

    def placement_scorer(self, state: State, obj: str) -> Callable[[np.ndarray], np.ndarray]:
        """``score_placements`` for one state and object as a function of the poses: what does not depend on
        them (the other objects' canonical poses, the relations ``obj`` has no part in) is computed once,
        for a search that scores round after round of placements in the same state."""
        iw = self.intention
        names = iw.names_
        if obj not in names:  # an object the demonstrations' final states did not record: Psi ignores it
            psi = self.score(state)
            return lambda X_WO: np.full(len(np.asarray(X_WO)), psi)
        T0 = self.canonical(state).matrices(names)
        w = np.array([iw.weights_[r] for r in iw.relations_])
        mine = np.array([i for i, r in enumerate(iw.relations_) if obj in r], int)
        # only the relations of ``obj`` change: the others' part of Psi is scored once
        rest = iw.score_matrices(T0[None])[0] - iw.eta_ * float(iw.relation_scores_matrices(T0[None], mine)[0] @ w[mine])
        k = names.index(obj)
        symmetric = obj in self.symmetric

        def score(X_WO: np.ndarray) -> np.ndarray:
            X = np.asarray(X_WO, float)
            if symmetric:
                X = without_spin(X)
            T = np.repeat(T0[None], len(X), axis=0)
            T[:, k] = X
            return rest + iw.eta_ * (iw.relation_scores_matrices(T, mine) @ w[mine])

        return score

    def _object_sums(self, state: State) -> dict[str, float]:
        p = self.intention.relation_scores(state)
        return {o: float(sum(w * p[r] for r, w in self.intention.weights_.items() if o in r))
                for o in self.library.manipulated}

    def object_scores(self, state: State) -> dict[str, float]:
        """Per manipulated object, the weighted density of the relations it takes part in, as a share of the
        demonstrations' median of the same: how far each action's part of the intention is met. Psi alone
        is a sum, and a state that fully meets the heavier relations (a door opened) can pass a Psi
        threshold while an object's relations (the cereal by the bowl) are not met at all."""
        sums = self._object_sums(self.canonical(state))
        return {o: (v / self._object_reference[o] if self._object_reference.get(o, 0.0) > 0.0 else 1.0)
                for o, v in sums.items()}

    def reference_score(self) -> float:
        """Median Psi of the demonstrations' own final states, each scored by the other demonstrations' kernels
        (leave-one-out): a plan scoring about this much is as complete as a demonstration; far below it is
        partial (the threshold is the planner's choice)."""
        return self._reference

    # -- persistence

    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "intention": self.intention.to_dict(),
            "library": self.library.to_dict(),
            "reference_score": self._reference,
            "object_reference": self._object_reference,
            "n_entropy_samples": self.n_entropy_samples,
            "symmetric": list(self.symmetric),
            "extras": self.extras,
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> TaskModel:
        if d.get("format") != FORMAT or d.get("version") != FORMAT_VERSION:
            raise ValueError(f"not a {FORMAT} v{FORMAT_VERSION} document: {d.get('format')!r} v{d.get('version')!r}")
        intention = IntentionModel.from_dict(d["intention"])
        library = ActionLibrary.from_dict(d["library"])
        m = cls(intention.bandwidth_rule, int(d["n_entropy_samples"]), library.clustering,
                symmetric=[str(n) for n in d.get("symmetric", [])])
        m.intention, m.library = intention, library
        m._reference = float(d["reference_score"])
        m._object_reference = {str(k): float(v) for k, v in d.get("object_reference", {}).items()}
        m.extras = {str(k): dict(v) for k, v in d["extras"].items()}
        return m

    def save(self, path: str | os.PathLike) -> Path:
        """Write JSON atomically (``atomic_files``: temp file in the same directory, then ``os.replace``)."""
        return write_json_atomic(path, self.to_dict(), allow_nan=False)

    @classmethod
    def load(cls, path: str | os.PathLike) -> TaskModel:
        return cls.from_dict(json.loads(Path(path).read_text()))
