"""The intention likelihood Psi(s) of a task (paper Sec. IV-A).

Psi scores how well a state matches the teacher's intended goal, from the pairwise relations between task objects
at the end of the demonstrations::

    Psi(s) = eta * sum_{k != l} w_(k,l) * p(lT_k),      p(lT_k) = 1/N sum_n k(lT_k^(n), lT_k)

* ``lT_k = X_Wl^-1 X_Wk`` is the pose of o_k in o_l's frame, so Psi is invariant to moving the whole scene.
* The kernel is Gaussian in ``d^2 = |dp|^2 / s_t^2 + theta^2 / s_r^2`` (``dp`` the position difference in o_l's
  frame, ``theta`` the geodesic angle between the two relative rotations), scaled to 1 at zero distance, so
  ``p`` and hence Psi lie in [0, 1].
* ``w = 1 / (eps_H + H)``, ``eps_H = 0.01 - min(0, H_min)``, ``eta = 1 / sum(w)`` as the paper; ``H`` is the
  Monte-Carlo entropy of the relation's KDE read as a normalised Gaussian mixture in R^3 x (rotation tangent R^3),
  measured in units of the demonstrations' tracking noise (the bandwidth floors, 1.5 cm and 5 deg:
  ``H = H_SI - log(s_t^3 s_r^3)``; ``entropies_`` keeps ``H_SI`` in nats of metres and radians). Differential
  entropy depends on the units. In metres and radians our tight relations have H ~ -11 nats, and the
  ``eps_H`` shift then gives the single most consistent relation weight 100 and one 0.8 nats less consistent
  weight 1.2 (a relation that decides the task would then move Psi by less than an action's cost). In noise units every entropy is positive (no relation can be observed tighter than
  the noise), ``eps_H`` is the small safeguard the paper meant, and weights fall ~1/H: a tight relation weighs
  2-3x a free one. Entropy noise: see :func:`mixture_entropy`.

Pairs where neither object ever moved (furniture vs furniture) are excluded: their relation is identical in every
demonstration *because nothing touched them*, so it would get the lowest entropy, the largest weight and a constant,
planner-independent score that only compresses the range of the informative relations.

Bandwidths (:class:`BandwidthRule`): per relation (and per action template), Silverman's multivariate rule of thumb
``h_N * spread`` with ``h_N = (4 / (d + 2))^(1/(d+4)) N^(-1/(d+4))``, ``d = 6``, where the spread is the smaller of
the per-axis standard deviation and a nearest-neighbour spread (median nearest-neighbour distance / sqrt(6)). The
nearest-neighbour term keeps a bimodal relation (lid left OR right of the box) from being smoothed into one wide
bump centred on the box. Floors of 1.5 cm and 5 deg are the pose-tracking noise of the demonstrations: a relation
cannot be more precise than it was observed. Ceilings of 10 cm and 30 deg keep a freely varying relation from
scoring every placement ~1 (no discrimination left) and keep the rotation noise well inside the tangent chart
(|theta| << pi) where the entropy estimate and goal sampling are valid.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.special import logsumexp

from tai_drake.poses import invert, relative, rotation_angle, symmetric_relative
from tai_drake.state import State

#: Monte-Carlo samples per relation for the entropy; the standard error is ~1.7 / sqrt(n) nats (6-D Gaussian),
#: i.e. ~0.03 nats, far below the entropy differences between relations that matter for the weights.
DEFAULT_ENTROPY_SAMPLES = 4096
#: Dimension of a pose relation (3 translation + 3 rotation tangent), used by the bandwidth rule and entropy.
POSE_DIM = 6
_CHUNK = 2048  # states per vectorised block in score_matrices: bounds memory at ~(chunk * R * N * 3) floats


# ---------------------------------------------------------------- kernel and bandwidths


@dataclass(frozen=True)
class Bandwidth:
    """Kernel widths of one relation: translation (m) and rotation (rad)."""

    translation: float
    rotation: float


@dataclass(frozen=True)
class BandwidthRule:
    """Silverman-like bandwidth on a multi-modality-robust spread, clipped to [floor, ceiling] (see module doc)."""

    min_translation: float = 0.015
    min_rotation: float = float(np.deg2rad(5.0))
    max_translation: float = 0.10
    max_rotation: float = float(np.deg2rad(30.0))

    def log_noise_volume(self) -> float:
        """``log`` of the pose-noise cell ``s_t^3 s_r^3`` at the floors: subtracted from an entropy (nats in
        metres and radians) it gives the entropy in units of the demonstrations' tracking noise."""
        return float(3.0 * np.log(self.min_translation) + 3.0 * np.log(self.min_rotation))

    def __call__(self, T: np.ndarray) -> Bandwidth:
        """Bandwidth for a demonstrated set of relative poses ``(N, 4, 4)``; N = 1 gives the floors."""
        T = np.asarray(T, float).reshape(-1, 4, 4)
        n = len(T)
        if n < 2:
            return Bandwidth(self.min_translation, self.min_rotation)
        h = (4.0 / (POSE_DIM + 2)) ** (1.0 / (POSE_DIM + 4)) * n ** (-1.0 / (POSE_DIM + 4))
        p = T[:, :3, 3]
        R = T[:, :3, :3]
        r = Rotation.from_matrix(R)
        tangent = (r.mean().inv() * r).as_rotvec()  # rotations in the chart of their mean
        s_t = min(_axis_std(p), _nn_spread(np.linalg.norm(p[:, None] - p[None], axis=-1)))
        s_r = min(_axis_std(tangent), _nn_spread(rotation_angle(np.swapaxes(R, -1, -2)[:, None] @ R[None])))
        return Bandwidth(
            float(np.clip(h * s_t, self.min_translation, self.max_translation)),
            float(np.clip(h * s_r, self.min_rotation, self.max_rotation)),
        )


DEFAULT_BANDWIDTH_RULE = BandwidthRule()


def _axis_std(x: np.ndarray) -> float:
    """Per-axis standard deviation of 3-D points, averaged over axes in variance."""
    return float(np.sqrt(np.var(x, axis=0, ddof=1).mean()))


def _nn_spread(D: np.ndarray) -> float:
    """Per-axis spread implied by the median nearest-neighbour distance (E|x - y|^2 = 6 s^2 in 3-D)."""
    D = D + np.diag(np.full(len(D), np.inf))
    return float(np.median(D.min(axis=1)) / np.sqrt(6.0))


def relation_kde(T_query: np.ndarray, T_demo: np.ndarray, bandwidth: Bandwidth) -> np.ndarray:
    """KDE ``p`` in [0, 1] of query relative poses ``(M, 4, 4)`` against demonstrated ones ``(N, 4, 4)``."""
    T_query = np.asarray(T_query, float).reshape(-1, 4, 4)
    return _kde(T_query[:, None], np.asarray(T_demo, float)[None], np.array([bandwidth.translation]),
                np.array([bandwidth.rotation]))[:, 0]


def _kde(Tq: np.ndarray, Td: np.ndarray, s_t: np.ndarray, s_r: np.ndarray) -> np.ndarray:
    """Kernel mean for ``Tq (M, R, 4, 4)`` against ``Td (R, N, 4, 4)`` with per-relation widths ``(R,)``."""
    return np.exp(-0.5 * _sq_dist(Tq, Td, s_t, s_r)).mean(axis=-1)


def _sq_dist(Tq: np.ndarray, Td: np.ndarray, s_t: np.ndarray, s_r: np.ndarray) -> np.ndarray:
    """Scaled squared kernel distance ``(M, R, N)`` between every query and every demonstrated pose."""
    dp = Tq[:, :, None, :3, 3] - Td[None, :, :, :3, 3]
    dt2 = np.einsum("mrni,mrni->mrn", dp, dp)
    tr = np.einsum("rnij,mrij->mrn", Td[..., :3, :3], Tq[..., :3, :3])  # trace(R_d^T R_q)
    theta = np.arccos(np.clip((tr - 1.0) * 0.5, -1.0, 1.0))
    return dt2 / s_t[None, :, None] ** 2 + theta**2 / s_r[None, :, None] ** 2


def sample_kernel(T_demo: np.ndarray, bandwidth: Bandwidth, index: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Poses drawn from the kernels centred on ``T_demo[index]``: Gaussian noise in translation and in the
    rotation tangent (applied in the pose's own frame, so the geodesic offset is exactly the drawn angle)."""
    T = np.asarray(T_demo, float)[np.asarray(index)].copy()
    n = len(T)
    T[:, :3, 3] += bandwidth.translation * rng.standard_normal((n, 3))
    T[:, :3, :3] = T[:, :3, :3] @ Rotation.from_rotvec(bandwidth.rotation * rng.standard_normal((n, 3))).as_matrix()
    return T


def mixture_entropy(
    T_demo: np.ndarray,
    bandwidth: Bandwidth,
    rng: np.random.Generator,
    n_samples: int = DEFAULT_ENTROPY_SAMPLES,
    *,
    control_variate: bool = True,
) -> float:
    """Monte-Carlo entropy (nats) of the KDE as a normalised mixture of N equal Gaussians in R^3 x R^3.

    Samples are stratified (the same number from every component n); ``-log p`` uses the same geodesic kernel as
    Psi plus the Gaussian normaliser ``(2 pi)^-3 s_t^-3 s_r^-3``, so the plain estimator is the paper's. For a
    sample x of component n, ``-log p(x) = -log c + d_n^2 / 2 + log N - log sum_j exp(-(d_j^2 - d_n^2) / 2)``;
    with ``control_variate`` the own-component term ``d_n^2 / 2`` is replaced by its exact mean ``6 / 2`` (it
    carries nearly all the variance). The plain estimator's ~0.03 nats of noise matters here: with
    ``eps_H = 0.01`` a 0.03-nat error turns a weight of 100 into 25, so the low-variance form is the default.
    The tangent-chart Jacobian is ignored (exact as s_r -> 0; small at the 30 deg ceiling).
    """
    T_demo = np.asarray(T_demo, float).reshape(-1, 4, 4)
    n = len(T_demo)
    per = max(1, int(np.ceil(n_samples / n)))
    own = np.repeat(np.arange(n), per)
    X = sample_kernel(T_demo, bandwidth, own, rng)
    s_t, s_r = np.array([bandwidth.translation]), np.array([bandwidth.rotation])
    d2 = _sq_dist(X[:, None], T_demo[None], s_t, s_r)[:, 0]  # (M, N)
    d2_own = d2[np.arange(len(X)), own]
    own_term = 0.5 * POSE_DIM if control_variate else 0.5 * d2_own
    mix_term = logsumexp(-0.5 * (d2 - d2_own[:, None]), axis=1)
    return float(gaussian_entropy(bandwidth) - 0.5 * POSE_DIM + np.mean(own_term + np.log(n) - mix_term))


def gaussian_entropy(bandwidth: Bandwidth) -> float:
    """Closed-form entropy of one isotropic kernel (a check for :func:`mixture_entropy`)."""
    return float(0.5 * POSE_DIM * (1.0 + np.log(2.0 * np.pi)) + 3.0 * np.log(bandwidth.translation)
                 + 3.0 * np.log(bandwidth.rotation))


def entropy_weights(entropies: np.ndarray) -> np.ndarray:
    """Paper weights ``1 / (eps_H + H)`` with ``eps_H = 0.01 - min(0, H_min)``: finite and positive."""
    H = np.asarray(entropies, float)
    eps = 0.01 - min(0.0, float(H.min()))
    return 1.0 / (eps + H)


# ---------------------------------------------------------------- which objects moved


def moved_objects(
    final_states: Sequence[State],
    initial_states: Sequence[State] | None = None,
    rule: BandwidthRule = DEFAULT_BANDWIDTH_RULE,
) -> frozenset[str]:
    """Objects that moved by more than tracking noise (the bandwidth floors).

    With start states: start vs end of each demonstration. Without: an object counts as moved when its world pose
    differs between final states (conservative: a scene shifted between demonstrations keeps every relation).
    """
    names = final_states[0].names
    if initial_states is not None:
        if len(initial_states) != len(final_states):
            raise ValueError("initial_states and final_states must pair up one to one")
        pairs = [(a, b) for a, b in zip(initial_states, final_states, strict=True)]
    else:
        pairs = [(final_states[0], b) for b in final_states[1:]]
    moved = set()
    for a, b in pairs:
        for name in names:
            X = a.pose(name).inverse() @ b.pose(name)
            if (np.linalg.norm(X.translation()) > rule.min_translation
                    or rotation_angle(X.rotation().matrix()) > rule.min_rotation):
                moved.add(name)
    return frozenset(moved)


def stack_states(states: Iterable[State], names: Sequence[str]) -> np.ndarray:
    """``(M, len(names), 4, 4)`` object poses of many states (the only per-state Python loop of scoring)."""
    mats = [s.matrices(names) for s in states]
    return np.stack(mats) if mats else np.zeros((0, len(names), 4, 4))


# ---------------------------------------------------------------- the model


Relation = tuple[str, str]


class IntentionModel:
    """Psi(s) learned from the final states of the demonstrations (sklearn-like: ``fit`` then ``score``).

    Fitted attributes (trailing underscore): ``names_`` (object order), ``relations_`` (ordered pairs (k, l) kept),
    ``excluded_`` (static-static pairs dropped), ``bandwidths_``, ``entropies_``, ``weights_`` (dicts keyed by
    relation; weights are the paper's w, ``eta_`` = 1 / sum(w)). Scoring is a pure function of the state.
    """

    def __init__(self, bandwidth_rule: BandwidthRule = DEFAULT_BANDWIDTH_RULE,
                 n_entropy_samples: int = DEFAULT_ENTROPY_SAMPLES):
        self.bandwidth_rule = bandwidth_rule
        self.n_entropy_samples = int(n_entropy_samples)
        self.symmetric_: tuple[str, ...] = ()

    # -- fitting

    def fit(
        self,
        final_states: Sequence[State],
        initial_states: Sequence[State] | None = None,
        *,
        moved: Collection[str] | None = None,
        symmetric: Collection[str] = (),
        rng: np.random.Generator,
    ) -> IntentionModel:
        """Learn relations, bandwidths, entropies and weights.

        ``moved`` (e.g. the objects of the action examples) is joined to the objects seen moving between
        ``initial_states`` and ``final_states``; if both are absent, motion is judged from the final states alone.
        ``symmetric``: objects symmetric about their z axis; their relations are taken through
        :func:`tai_drake.poses.symmetric_relative` (no spin, and no bearing round a symmetric reference).
        """
        if len(final_states) == 0:
            raise ValueError("need at least one final state")
        names = final_states[0].names
        if any(set(s.names) != set(names) for s in final_states):
            raise ValueError("every final state must hold the same objects")
        if moved is None or initial_states is not None:
            found = moved_objects(final_states, initial_states, self.bandwidth_rule)
            moved = found if moved is None else found | frozenset(moved)
        moved = frozenset(moved)
        pairs = [(k, ref) for k in names for ref in names if k != ref]
        relations = [(k, ref) for k, ref in pairs if k in moved or ref in moved]
        if not relations:
            raise ValueError("no object moved in any demonstration: no informative relation")
        T = stack_states(final_states, names)  # (N, n_obj, 4, 4)
        idx = {n: i for i, n in enumerate(names)}
        k_idx = np.array([idx[k] for k, _ in relations])
        l_idx = np.array([idx[ref] for _, ref in relations])
        self.symmetric_ = tuple(sorted(set(symmetric) & set(names)))
        demos = self._canonical(np.swapaxes(relative(T[:, l_idx], T[:, k_idx]), 0, 1), relations)  # (R, N, 4, 4)
        bws = [self.bandwidth_rule(d) for d in demos]
        H = np.array([mixture_entropy(d, b, rng, self.n_entropy_samples) for d, b in zip(demos, bws, strict=True)])
        H_noise = H - self.bandwidth_rule.log_noise_volume()
        self._set(names, relations, [p for p in pairs if p not in relations], demos, bws, H, entropy_weights(H_noise))
        return self

    def _canonical(self, rel: np.ndarray, relations: Sequence[tuple[str, str]]) -> np.ndarray:
        """Relation poses ``(R, ..., 4, 4)`` in relation order, symmetric objects' relations canonicalised."""
        if not self.symmetric_:
            return rel
        rel = np.array(rel, float)
        for r, (k, ref) in enumerate(relations):
            if k in self.symmetric_ or ref in self.symmetric_:
                rel[r] = symmetric_relative(rel[r], ref in self.symmetric_, k in self.symmetric_)
        return rel

    def _set(self, names, relations, excluded, demos, bandwidths, entropies, weights) -> None:
        self.names_ = tuple(names)
        self.relations_ = tuple((str(k), str(ref)) for k, ref in relations)
        self.excluded_ = tuple((str(k), str(ref)) for k, ref in excluded)
        self._demos = np.asarray(demos, float)
        idx = {n: i for i, n in enumerate(self.names_)}
        self._k_idx = np.array([idx[k] for k, _ in self.relations_])
        self._l_idx = np.array([idx[ref] for _, ref in self.relations_])
        self._s_t = np.array([b.translation for b in bandwidths])
        self._s_r = np.array([b.rotation for b in bandwidths])
        self._H = np.asarray(entropies, float)
        self._w = np.asarray(weights, float)
        self.eta_ = float(1.0 / self._w.sum())
        self.bandwidths_ = dict(zip(self.relations_, bandwidths, strict=True))
        self.entropies_ = dict(zip(self.relations_, self._H.tolist(), strict=True))
        self.weights_ = dict(zip(self.relations_, self._w.tolist(), strict=True))

    # -- scoring

    def relation_scores_matrices(self, T: np.ndarray, only: np.ndarray | None = None) -> np.ndarray:
        """``(M, R)`` KDE values of every relation for object poses ``(M, len(names_), 4, 4)``; ``only``
        (relation indices) restricts the columns to those relations, in that order."""
        T = np.asarray(T, float)
        r = np.arange(len(self.relations_)) if only is None else np.asarray(only, int)
        relations = [self.relations_[i] for i in r]
        out = np.empty((len(T), len(r)))
        for a in range(0, len(T), _CHUNK):
            Tc = T[a:a + _CHUNK]
            rel = invert(Tc[:, self._l_idx[r]]) @ Tc[:, self._k_idx[r]]  # (M, R, 4, 4)
            if self.symmetric_:
                rel = np.swapaxes(self._canonical(np.swapaxes(rel, 0, 1), relations), 0, 1)
            out[a:a + _CHUNK] = _kde(rel, self._demos[r], self._s_t[r], self._s_r[r])
        return out

    def score_matrices(self, T: np.ndarray) -> np.ndarray:
        """Psi for object poses ``(M, len(names_), 4, 4)`` in ``names_`` order (for planners holding stacks)."""
        return self.eta_ * (self.relation_scores_matrices(T) @ self._w)

    def score_many(self, states: Iterable[State]) -> np.ndarray:
        return self.score_matrices(stack_states(states, self.names_))

    def score(self, state: State) -> float:
        return float(self.score_many([state])[0])

    def relation_scores(self, state: State) -> dict[Relation, float]:
        """p(lT_k) of every kept relation in one state (to explain a score)."""
        p = self.relation_scores_matrices(stack_states([state], self.names_))[0]
        return dict(zip(self.relations_, p.tolist(), strict=True))

    # -- persistence

    def to_dict(self) -> dict:
        return {
            "names": list(self.names_),
            "relations": [list(r) for r in self.relations_],
            "excluded": [list(r) for r in self.excluded_],
            "demos": self._demos.tolist(),
            "bandwidths": [[b.translation, b.rotation] for b in self.bandwidths_.values()],
            "entropies": self._H.tolist(),
            "weights": self._w.tolist(),
            "bandwidth_rule": asdict(self.bandwidth_rule),
            "n_entropy_samples": self.n_entropy_samples,
            "symmetric": list(self.symmetric_),
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> IntentionModel:
        m = cls(BandwidthRule(**d["bandwidth_rule"]), int(d["n_entropy_samples"]))
        m.symmetric_ = tuple(d.get("symmetric", ()))
        m._set(d["names"], [tuple(r) for r in d["relations"]], [tuple(r) for r in d["excluded"]],
               np.array(d["demos"], float).reshape(-1, len(d["demos"][0]), 4, 4),
               [Bandwidth(float(t), float(r)) for t, r in d["bandwidths"]], d["entropies"], d["weights"])
        return m
