"""Actions, their templates and goal distributions (paper Sec. IV-B1 and IV-C "Node Expansion").

* One action per manipulated object (named after the object) plus :data:`NOOP`, which leaves the state unchanged
  and ends a plan (it has no templates; the planner handles it directly).
* A template gamma of the action on o_k is one reference object o_l: the demonstrated poses of o_k after the action
  relative to o_l before it (o_l did not move). The SELF template (``reference == action``) is o_k after relative to
  o_k before: a door opening is a fixed motion in the door's own frame wherever the cabinet stands.
* Goal sampling draws S relative poses from a template's kernel mixture, maps them through the reference's current
  pose (``T_k(t+1) = T_l(t) lT_k``; self: ``T_k(t) kT_k'``), and discretises them by agglomerative clustering
  (:class:`GoalClustering`) into goals with probability proportional to cluster size.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Protocol

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.cluster.hierarchy import linkage
from scipy.spatial.distance import squareform

from tai_drake.learning.intention import DEFAULT_BANDWIDTH_RULE, Bandwidth, BandwidthRule, sample_kernel
from tai_drake.poses import as_matrices, mean_pose, relative
from tai_drake.state import State

#: The no-op action: the state stays as it is and the node is terminal.
NOOP = "noop"
#: Goal samples per expansion; the paper does not give S, 30 is enough for ~15 samples per mode of a bimodal
#: template (cluster-mean error ~ bandwidth / 4) while keeping one expansion around a millisecond.
DEFAULT_N_GOAL_SAMPLES = 30
_MONOTONE_LINKAGES = ("average", "complete", "single", "weighted")


class ActionExampleLike(Protocol):
    """Anything with the three fields of :class:`ActionExample` (e.g. the segmenter's ``SegmentedAction``)."""

    @property
    def object(self) -> str: ...

    @property
    def state_before(self) -> State: ...

    @property
    def state_after(self) -> State: ...


@dataclass(frozen=True)
class ActionExample:
    """One demonstrated action: ``object`` moved from its pose in ``state_before`` to that in ``state_after``."""

    object: str
    state_before: State
    state_after: State


@dataclass(frozen=True, eq=False)
class Template:
    """Goal distribution of the action on ``action`` relative to ``reference`` (self when they are equal)."""

    action: str
    reference: str
    relative: np.ndarray  # (N_a, 4, 4) demonstrated poses of o_k in the reference frame
    bandwidth: Bandwidth

    @property
    def is_self(self) -> bool:
        return self.reference == self.action

    def to_dict(self) -> dict:
        return {"action": self.action, "reference": self.reference, "relative": self.relative.tolist(),
                "bandwidth": [self.bandwidth.translation, self.bandwidth.rotation]}

    @staticmethod
    def from_dict(d: Mapping) -> Template:
        t, r = d["bandwidth"]
        return Template(str(d["action"]), str(d["reference"]), np.array(d["relative"], float).reshape(-1, 4, 4),
                        Bandwidth(float(t), float(r)))


@dataclass(frozen=True)
class Goal:
    """One clustered goal: o_k (``action``) at ``pose`` in the world, giving ``state``; ``probability`` is the
    fraction of the S samples in the cluster (goals of one expansion sum to 1)."""

    action: str
    reference: str
    pose: RigidTransform
    state: State
    probability: float
    n_members: int


@dataclass(frozen=True)
class GoalClustering:
    """Agglomerative clustering of goal poses.

    Distance = translation (m) + ``length_scale`` * geodesic angle (rad): 0.1 m/rad makes 10 deg count like
    ~1.7 cm, about the size ratio of the hand-held objects. Average linkage (no chaining through stragglers,
    unlike single; not split by one outlier, unlike complete). The cut is
    ``max(min_threshold, bandwidth_factor * (s_t + length_scale * s_r))``: at the bandwidth floors the average
    distance between two samples of one kernel bump is ~5.5 cm, so 10 cm never splits a demonstrated mode, while
    modes further apart than ~3 kernel widths (the lid left vs right of the box, 0.5 m) stay separate goals.
    """

    length_scale: float = 0.1
    method: str = "average"
    min_threshold: float = 0.10
    bandwidth_factor: float = 3.0

    def __post_init__(self):
        if self.method not in _MONOTONE_LINKAGES:
            raise ValueError(f"linkage {self.method!r} is not monotone; use one of {_MONOTONE_LINKAGES}")

    def threshold(self, bandwidth: Bandwidth) -> float:
        return max(self.min_threshold,
                   self.bandwidth_factor * (bandwidth.translation + self.length_scale * bandwidth.rotation))


DEFAULT_CLUSTERING = GoalClustering()


# ---------------------------------------------------------------- learning templates


def fit_templates(
    examples: Sequence[ActionExampleLike], rule: BandwidthRule = DEFAULT_BANDWIDTH_RULE
) -> dict[str, tuple[Template, ...]]:
    """Templates of every demonstrated action: the self template first, then one per other object (in the
    examples' object order) present in all of that action's examples."""
    by_object: dict[str, list[ActionExampleLike]] = {}
    for ex in examples:
        if ex.object == NOOP:
            raise ValueError(f"an object may not be called {NOOP!r}")
        by_object.setdefault(ex.object, []).append(ex)
    out: dict[str, tuple[Template, ...]] = {}
    for k in sorted(by_object):
        exs = by_object[k]
        common = [n for n in exs[0].state_before.names if all(n in e.state_before.objects for e in exs)]
        after = as_matrices([e.state_after.pose(k) for e in exs])
        templates = []
        for ref in [k] + [n for n in common if n != k]:
            before = as_matrices([e.state_before.pose(ref) for e in exs])
            rel = relative(before, after)
            templates.append(Template(k, ref, rel, rule(rel)))
        out[k] = tuple(templates)
    return out


# ---------------------------------------------------------------- sampling goals


def cluster_poses(T: np.ndarray, threshold: float, clustering: GoalClustering = DEFAULT_CLUSTERING) -> np.ndarray:
    """Cluster labels ``0..C-1`` of poses ``(S, 4, 4)``, numbered by decreasing size (ties: first member)."""
    T = np.asarray(T, float)
    if len(T) == 1:
        return np.zeros(1, int)
    D = np.linalg.norm(T[:, None, :3, 3] - T[None, :, :3, 3], axis=-1)
    tr = np.einsum("aij,bij->ab", T[:, :3, :3], T[:, :3, :3])  # trace(R_a^T R_b)
    D = D + clustering.length_scale * np.arccos(np.clip((tr - 1.0) * 0.5, -1.0, 1.0))
    Z = linkage(squareform(0.5 * (D + D.T), checks=False), method=clustering.method)
    raw = _cut(Z, threshold)
    ids, first, counts = np.unique(raw, return_index=True, return_counts=True)
    order = np.lexsort((first, -counts))  # by size desc, then by first appearance
    remap = np.empty(ids.max() + 1, int)
    remap[ids[order]] = np.arange(len(ids))
    return remap[raw]


def _cut(Z: np.ndarray, threshold: float) -> np.ndarray:
    """Flat clusters of a monotone linkage: the merges at height <= threshold (``fcluster(..., "distance")``
    without its validation passes, which cost more than the clustering itself at S = 30)."""
    n = len(Z) + 1
    parent = np.arange(2 * n - 1)
    for i, (a, b, h, _) in enumerate(Z):
        if h > threshold:
            break
        parent[int(a)] = parent[int(b)] = n + i
    root = np.arange(n)
    while True:
        up = parent[root]
        if np.array_equal(up, root):
            return root
        root = up


def sample_goals(
    state: State,
    action: str,
    template: Template,
    n_samples: int = DEFAULT_N_GOAL_SAMPLES,
    *,
    rng: np.random.Generator,
    clustering: GoalClustering = DEFAULT_CLUSTERING,
) -> list[Goal]:
    """Clustered goal states of ``action`` under ``template`` from ``state``, most probable first.

    Deterministic for a given Generator state: S demonstrated poses are picked uniformly with replacement, each
    perturbed by the template's kernel, mapped to the world through the reference's pose in ``state``.
    """
    if action == NOOP:
        raise ValueError("the no-op action has no goals to sample: its successor is the state itself")
    if template.action != action:
        raise ValueError(f"template for {template.action!r} used with action {action!r}")
    idx = rng.integers(0, len(template.relative), size=int(n_samples))
    rel = sample_kernel(template.relative, template.bandwidth, idx, rng)
    T_ref = state.pose(template.reference).GetAsMatrix4()
    T_goal = T_ref[None] @ rel
    labels = cluster_poses(T_goal, clustering.threshold(template.bandwidth), clustering)
    goals = []
    for c in range(labels.max() + 1):
        members = T_goal[labels == c]
        # scipy's rotation mean is orthonormal to rounding: no re-projection needed; a singleton is its own mean
        M = members[0] if len(members) == 1 else mean_pose(members)
        X = RigidTransform(RotationMatrix(M[:3, :3]), M[:3, 3])
        goals.append(Goal(action, template.reference, X, state.with_object(action, X),
                          len(members) / len(T_goal), len(members)))
    return goals


# ---------------------------------------------------------------- the library


class ActionLibrary:
    """The actions of a task and their templates; ``actions`` lists the manipulated objects, then :data:`NOOP`."""

    def __init__(self, templates: Mapping[str, Sequence[Template]], clustering: GoalClustering = DEFAULT_CLUSTERING):
        self._templates = {k: tuple(v) for k, v in templates.items()}
        self.clustering = clustering

    @classmethod
    def fit(cls, examples: Sequence[ActionExampleLike], rule: BandwidthRule = DEFAULT_BANDWIDTH_RULE,
            clustering: GoalClustering = DEFAULT_CLUSTERING) -> ActionLibrary:
        return cls(fit_templates(examples, rule), clustering)

    @property
    def actions(self) -> tuple[str, ...]:
        return (*self._templates, NOOP)

    @property
    def manipulated(self) -> tuple[str, ...]:
        return tuple(self._templates)

    def templates(self, action: str) -> tuple[Template, ...]:
        """Gamma^a (self first); empty for :data:`NOOP`. ``p(gamma | s, a)`` is uniform over them (paper)."""
        if action == NOOP:
            return ()
        return self._templates[action]

    def template(self, action: str, reference: str) -> Template:
        for t in self.templates(action):
            if t.reference == reference:
                return t
        raise KeyError(f"no template of {action!r} relative to {reference!r}")

    def sample_goals(self, state: State, action: str, template: Template | str,
                     n_samples: int = DEFAULT_N_GOAL_SAMPLES, *, rng: np.random.Generator) -> list[Goal]:
        """:func:`sample_goals` with the template given as object or by its reference name."""
        if action == NOOP:
            raise ValueError("the no-op action has no goals to sample: its successor is the state itself")
        if isinstance(template, str):
            template = self.template(action, template)
        return sample_goals(state, action, template, n_samples, rng=rng, clustering=self.clustering)

    def to_dict(self) -> dict:
        return {"clustering": asdict(self.clustering),
                "templates": {k: [t.to_dict() for t in v] for k, v in self._templates.items()}}

    @classmethod
    def from_dict(cls, d: Mapping) -> ActionLibrary:
        return cls({k: [Template.from_dict(t) for t in v] for k, v in d["templates"].items()},
                   GoalClustering(**d["clustering"]))
