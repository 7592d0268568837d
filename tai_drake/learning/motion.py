"""Learned motion models for the three phases of an action (reach, manipulate, release).

Representation (why it looks like this)
---------------------------------------
Each phase is a time-driven Gaussian mixture over a 10-D feature, expressed in the frame of a related
object (the paper's action models, Sec. IV-B)::

    [ s | p (3) | r (3) | bx, by | byaw ]     index 0 | 1:4 | 4:7 | 7:9 | 9

* ``s`` in [0, 1] is the normalised phase time (the regression input);
* ``p`` the tool-frame position in the frame (m);
* ``r`` the tool-frame orientation as a rotation vector (rad), a *left* perturbation of a reference
  orientation ``R_ref`` (the chordal mean of the demonstrations in that frame): ``R_FG = exp([r]) R_ref``;
* ``bx, by, byaw`` the base pose in the frame's planar projection (origin x, y and heading of the frame's
  x axis; the base stays upright so only yaw enters), ``byaw`` as a continuous deviation from a reference
  heading.

Why not raw quaternions (the authors' 15-D encoding): q and -q are the same rotation, so a Gaussian over
quaternions splits or averages opposite signs; the unit-norm constraint is ignored by means and regression
(outputs must be re-normalised, covariances are singular along q); and 4 numbers carry 3 DoF.  A rotation
vector relative to a nearby reference is minimal, sign-free, and -- because it is a left perturbation --
rotates like a vector when the frame moves: ``R_WF exp([r]) R_ref = exp([R_WF r]) R_WF R_ref``.  So
re-anchoring a model to a new object pose is one affine map ``x_W = A x_F + b`` with
``A = diag(1, R_WF, R_WF, Rz(yaw_F), 1)`` applied to every mean and covariance (Calinon's task-parameterised
GMM transform): means are translated and rotated, the position / rotation-vector / base-xy blocks and their
cross-covariances are rotated, time and yaw variances are untouched.

Frames per phase (the caller passes them): reach -> the object at its start pose; release -> the object at
its goal pose; manipulate -> both (object start frame, goal frame).  One GMM is fitted per frame on the same
data expressed in that frame; at generation each frame-local GMR prediction is mapped to the world and the
predictions are fused by a product of Gaussians (TP-GMM).  Where a frame's demonstrations agree (small
variance) it dominates: the start frame near s = 0, the goal frame near s = 1.

Generation: GMR over s gives a moving attractor F(s) (mean and covariance).  It is blended convexly (quintic
weights) from the robot's actual pose over the first 30 % of the phase and into the requested target (or, if
none, the learned end) over the last 30 %, so the attractor starts exactly at the current pose, ends exactly
at the target, and is at rest at both ends.  A critically damped
second-order system ``a = K_p (F* - x) - K_v v`` with ``F* = F + (K_v dF/dt + d2F/dt2) / K_p`` (the
attractor placed ahead of the regression mean so the pursuit does not lag it; equivalently
``a = K_p (F - x) + K_v (dF/dt - v) + d2F/dt2``) drives gripper position, base x, y; orientation and base yaw
are driven the same way by the axis-angle / angle error.  Velocities are capped (PR2-like; see
``GenerationSettings``).  After the nominal duration the attractor holds the target and a bounded settle runs
until the pose has converged.  Generation is deterministic.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.special import logsumexp
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from tai_drake.learning.articulation import Articulation
from tai_drake.learning.trajectory import PHASES, Phase, PhaseTrajectory
from tai_drake.poses import invert, mean_pose, min_jerk, planar_rotation, wrap_angle

N_FEATURES = 10
TIME, POS, ROT, BXY, BYAW = slice(0, 1), slice(1, 4), slice(4, 7), slice(7, 9), slice(9, 10)
OUTPUTS = tuple(range(1, N_FEATURES))  # regression outputs (9): p, r, bx, by, byaw


# ------------------------------------------------------------------------------------------ SO(3)


def _hat(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def so3_exp(v: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of rotation vectors ``(..., 3)``."""
    v = np.asarray(v, float)
    return Rotation.from_rotvec(v.reshape(-1, 3)).as_matrix().reshape(v.shape[:-1] + (3, 3))


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` of rotation matrices ``(..., 3, 3)``."""
    R = np.asarray(R, float)
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(R.shape[:-2] + (3,))


def _log1(R: np.ndarray) -> np.ndarray:
    """Rotation vector of one matrix; exact away from pi, falls back to scipy near it."""
    c = np.clip((np.trace(R) - 1.0) * 0.5, -1.0, 1.0)
    th = float(np.arccos(c))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-7:
        return 0.5 * w
    if th > np.pi - 1e-3:
        return Rotation.from_matrix(R).as_rotvec()
    return (th / (2.0 * np.sin(th))) * w


def continuous_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of a sequence of rotations, continuous along the sequence.

    Near a half turn ``so3_log`` flips between ``v`` and the equivalent ``v (1 - 2 pi / |v|)``; a blend
    ``exp(w log R)`` then jumps from one way round to the other. Keeping the branch closest to the previous
    sample makes the blended path continuous (it may then turn more than half a turn, as the regression did).
    """
    v = so3_log(R).reshape(-1, 3)
    n = np.linalg.norm(v, axis=1)
    alt = v * (1.0 - 2.0 * np.pi / np.where(n < 1e-9, 1.0, n))[:, None]
    rows, alts, small = v.tolist(), alt.tolist(), (n < 1e-9).tolist()
    px, py, pz = rows[0]
    for i in range(1, len(rows)):  # plain floats: the branch of each sample depends on the one before
        x, y, z = rows[i]
        if not small[i]:
            ax, ay, az = alts[i]
            if (ax - px) ** 2 + (ay - py) ** 2 + (az - pz) ** 2 < (x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2:
                x, y, z = ax, ay, az
                v[i] = alt[i]
        px, py, pz = x, y, z
    return v.reshape(np.shape(R)[:-2] + (3,))


def left_jacobian(v: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobian: ``exp(v + d) ~= exp(J_l(v) d) exp(v)``."""
    v = np.asarray(v, float)
    th = np.linalg.norm(v, axis=-1)[..., None, None]
    K = _hat(v)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5, (1.0 - np.cos(ths)) / ths**2)
    b = np.where(small, 1.0 / 6.0, (ths - np.sin(ths)) / ths**3)
    return np.eye(3) + a * K + b * (K @ K)


def left_jacobian_inv(v: np.ndarray) -> np.ndarray:
    """Inverse of ``left_jacobian``: ``log(exp(a) exp(v)) ~= v + J_l^-1(v) a``."""
    v = np.asarray(v, float)
    th = np.linalg.norm(v, axis=-1)[..., None, None]
    K = _hat(v)
    small = th < 1e-6
    ths = np.where(small, 1.0, th)
    c = np.where(small, 1.0 / 12.0, 1.0 / ths**2 - (1.0 + np.cos(ths)) / (2.0 * ths * np.sin(ths)))
    return np.eye(3) - 0.5 * K + c * (K @ K)


# ----------------------------------------------------------------------------- Gaussian mixture


@dataclass(frozen=True, eq=False)
class Mixture:
    """Gaussian mixture parameters: ``weights`` (K,), ``means`` (K, D), ``covariances`` (K, D, D)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    @property
    def n_components(self) -> int:
        return len(self.weights)

    def affine(self, A: np.ndarray, b: np.ndarray) -> Mixture:
        """Distribution of ``A x + b``: means mapped, covariances ``A S A^T`` (the re-anchoring map)."""
        return Mixture(self.weights, self.means @ A.T + b, A @ self.covariances @ A.T)

    def log_likelihood(self, X: np.ndarray) -> np.ndarray:
        """``(N,)`` log density of the rows of ``X``."""
        X = np.atleast_2d(np.asarray(X, float))
        return logsumexp(_component_log_pdf(X, self.means, self.covariances) + np.log(self.weights), axis=1)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        ks = rng.choice(self.n_components, size=n, p=self.weights / self.weights.sum())
        L = np.linalg.cholesky(self.covariances)
        z = rng.standard_normal((n, self.means.shape[1]))
        return self.means[ks] + np.einsum("nij,nj->ni", L[ks], z)

    def to_dict(self) -> dict[str, Any]:
        return {"weights": self.weights.tolist(), "means": self.means.tolist(),
                "covariances": self.covariances.tolist()}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> Mixture:
        return Mixture(np.asarray(d["weights"], float), np.asarray(d["means"], float),
                       np.asarray(d["covariances"], float))


def _component_log_pdf(X: np.ndarray, means: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """``(N, K)`` log N(x_n; mu_k, S_k)."""
    L = np.linalg.cholesky(covs)  # (K, D, D)
    diff = X[None, :, :] - means[:, None, :]  # (K, N, D)
    z = np.linalg.solve(L[:, None], diff[..., None])[..., 0]  # (K, N, D)
    logdet = 2.0 * np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)
    d = X.shape[1]
    return (-0.5 * (np.sum(z * z, axis=2) + logdet[:, None] + d * np.log(2.0 * np.pi))).T


@dataclass(frozen=True, eq=False)
class Regression:
    """GMR result at M inputs: mixture ``mean`` (M, O), ``covariance`` (M, O, O), responsibilities (M, K)."""

    mean: np.ndarray
    covariance: np.ndarray
    responsibilities: np.ndarray
    component_means: np.ndarray  # (M, K, O) conditional means
    component_covariances: np.ndarray  # (K, O, O) conditional covariances (independent of the input)


def gmr(mix: Mixture, x_in: np.ndarray, in_idx: Sequence[int], out_idx: Sequence[int]) -> Regression:
    """Gaussian mixture regression p(x_out | x_in).

    Per component: ``mu_o|i = mu_o + S_oi S_ii^-1 (x - mu_i)``, ``S_o|i = S_oo - S_oi S_ii^-1 S_io``;
    responsibilities ``h_k(x) ~ pi_k N(x; mu_i, S_ii)``; mixture mean ``sum h_k mu_k`` and covariance
    ``sum h_k (S_k + mu_k mu_k^T) - mu mu^T`` (law of total variance).
    """
    i, o = np.asarray(in_idx, int), np.asarray(out_idx, int)
    x = np.asarray(x_in, float).reshape(-1, len(i))
    S = mix.covariances
    S_ii, S_oi, S_oo = S[:, i][:, :, i], S[:, o][:, :, i], S[:, o][:, :, o]
    gain = np.linalg.solve(S_ii, np.swapaxes(S_oi, 1, 2)).swapaxes(1, 2)  # (K, O, I) = S_oi S_ii^-1
    dx = x[:, None, :] - mix.means[None, :, i]  # (M, K, I)
    mu_k = mix.means[None, :, o] + np.einsum("koi,mki->mko", gain, dx)  # (M, K, O)
    cov_k = S_oo - gain @ np.swapaxes(S_oi, 1, 2)  # (K, O, O)
    logp = _component_log_pdf(x, mix.means[:, i], S_ii) + np.log(mix.weights)
    h = np.exp(logp - logsumexp(logp, axis=1, keepdims=True))  # (M, K)
    mean = np.einsum("mk,mko->mo", h, mu_k)
    second = np.einsum("mk,koq->moq", h, cov_k) + np.einsum("mk,mko,mkq->moq", h, mu_k, mu_k)
    cov = second - np.einsum("mo,mq->moq", mean, mean)
    return Regression(mean, 0.5 * (cov + np.swapaxes(cov, 1, 2)), h, mu_k, cov_k)


def fit_time_gmm(X: np.ndarray, n_components: int, *, reg_covar: float, seed: int) -> GaussianMixture:
    """Full-covariance EM initialised from K equal time slices (so component times spread over the phase)."""
    edges = np.linspace(0.0, 1.0, n_components + 1)
    bins = np.clip(np.searchsorted(edges, X[:, 0], side="right") - 1, 0, n_components - 1)
    d = X.shape[1]
    w, mu, prec = np.zeros(n_components), np.zeros((n_components, d)), np.zeros((n_components, d, d))
    for k in range(n_components):
        Xk = X[bins == k]
        if len(Xk) < 2:
            Xk = X
        w[k] = len(Xk)
        mu[k] = Xk.mean(0)
        prec[k] = np.linalg.inv(np.cov(Xk.T, bias=True) + (reg_covar + 1e-4) * np.eye(d))
    gm = GaussianMixture(n_components, covariance_type="full", reg_covar=reg_covar, max_iter=200, tol=1e-4,
                         weights_init=w / w.sum(), means_init=mu, precisions_init=prec, random_state=seed)
    return gm.fit(X)


# ---------------------------------------------------------------------------- frames, encoding


def planar_frame(T_WF: np.ndarray) -> np.ndarray:
    """(x, y, yaw) of a frame's projection on the floor (origin and heading of its x axis)."""
    T = np.asarray(T_WF, float)
    return np.array([T[0, 3], T[1, 3], np.arctan2(T[1, 0], T[0, 0])])


def express_in_frame(gripper_W: np.ndarray, base_W: np.ndarray, T_WF: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World gripper poses (N,4,4) and base poses (N,3) in frame F (base: planar projection of F, yaw kept continuous)."""
    g = invert(np.asarray(T_WF, float)) @ np.asarray(gripper_W, float)
    x, y, yaw = planar_frame(T_WF)
    b = np.asarray(base_W, float).reshape(-1, 3)
    xy = (b[:, :2] - [x, y]) @ planar_rotation(yaw)  # = Rz(-yaw) (p - o) row-wise
    return g, np.column_stack([xy, b[:, 2] - yaw])


def express_in_world(gripper_F: np.ndarray, base_F: np.ndarray, T_WF: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of ``express_in_frame``."""
    g = np.asarray(T_WF, float) @ np.asarray(gripper_F, float)
    x, y, yaw = planar_frame(T_WF)
    b = np.asarray(base_F, float).reshape(-1, 3)
    xy = b[:, :2] @ planar_rotation(yaw).T + [x, y]
    return g, np.column_stack([xy, b[:, 2] + yaw])


@dataclass(frozen=True, eq=False)
class FrameModel:
    """The GMM of one phase in one frame, with the references its rotation vector and yaw are relative to."""

    mixture: Mixture
    rotation_ref: np.ndarray  # (3, 3) R_ref, in frame coordinates
    yaw_ref: float  # base heading reference in the frame's planar projection (rad)

    def encode(self, traj: PhaseTrajectory, T_WF: np.ndarray) -> np.ndarray:
        """``(F, 10)`` features of a trajectory in this frame (s from the trajectory's own times)."""
        return encode(traj, T_WF, self.rotation_ref, self.yaw_ref)

    def reanchored(self, T_WF: np.ndarray) -> tuple[Mixture, np.ndarray]:
        """The mixture in world features (rotation vector about ``R_WF R_ref``, absolute yaw) and that reference."""
        A, b = frame_affine(T_WF, self.yaw_ref)
        return self.mixture.affine(A, b), np.asarray(T_WF, float)[:3, :3] @ self.rotation_ref

    def to_dict(self) -> dict[str, Any]:
        return {"mixture": self.mixture.to_dict(), "rotation_ref": self.rotation_ref.tolist(),
                "yaw_ref": float(self.yaw_ref)}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> FrameModel:
        return FrameModel(Mixture.from_dict(d["mixture"]), np.asarray(d["rotation_ref"], float), float(d["yaw_ref"]))


def encode(traj: PhaseTrajectory, T_WF: np.ndarray, rotation_ref: np.ndarray, yaw_ref: float) -> np.ndarray:
    """A phase trajectory as the motion model's features: phase, gripper position and rotation, base x, y, yaw in frame F."""
    g, b = express_in_frame(traj.gripper, traj.base, T_WF)
    s = (traj.times - traj.times[0]) / max(traj.duration, 1e-12)
    r = so3_log(g[:, :3, :3] @ rotation_ref.T)
    dyaw = np.unwrap(np.concatenate([[wrap_angle(b[0, 2] - yaw_ref)], b[1:, 2] - yaw_ref]))
    return np.column_stack([s, g[:, :3, 3], r, b[:, :2], dyaw])


def frame_affine(T_WF: np.ndarray, yaw_ref: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b)`` mapping frame-local features to world features (TP-GMM task parameters)."""
    T = np.asarray(T_WF, float)
    x, y, yaw = planar_frame(T)
    A = np.eye(N_FEATURES)
    A[POS, POS] = T[:3, :3]
    A[ROT, ROT] = T[:3, :3]
    A[BXY, BXY] = planar_rotation(yaw)
    b = np.zeros(N_FEATURES)
    b[POS] = T[:3, 3]
    b[BXY] = [x, y]
    b[BYAW] = yaw + yaw_ref
    return A, b


# ------------------------------------------------------------------------------------- attractor


@dataclass(frozen=True, eq=False)
class Attractor:
    """World-frame regression at phase times ``s`` (M,): gripper position/rotation, base (x, y, yaw), 9x9 covariance.

    The covariance is over (p, r, bx, by, byaw) with r a left perturbation of ``rotation``.
    """

    s: np.ndarray
    position: np.ndarray  # (M, 3)
    rotation: np.ndarray  # (M, 3, 3)
    base: np.ndarray  # (M, 3), yaw continuous in s
    covariance: np.ndarray  # (M, 9, 9)


def _block(M: np.ndarray) -> np.ndarray:
    """9x9 identity with ``M`` (..., 3, 3) on the rotation block (indices 3:6 of the outputs)."""
    G = np.broadcast_to(np.eye(9), M.shape[:-2] + (9, 9)).copy()
    G[..., 3:6, 3:6] = M
    return G


# gripper position, gripper rotation, base: fused separately (see product_of_frames)
_BLOCK_MASK = np.zeros((9, 9))
for _b in (slice(0, 3), slice(3, 6), slice(6, 9)):
    _BLOCK_MASK[_b, _b] = 1.0


def product_of_frames(predictions: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]], iterations: int = 3) -> Attractor:
    """Fuse world-frame GMR predictions ``(mean (M,9), cov (M,9,9), R_ref (3,3))`` by a product of Gaussians.

    Positions and base are Euclidean; each frame's rotation is a perturbation about its own reference, so the
    rotation parts are moved to a common tangent space at ``R0`` (linearised with SO(3) Jacobians) and the
    product re-linearised a few times about its own result (a Gauss-Newton fixpoint).

    The product is taken per block (gripper position, gripper rotation, base), dropping cross-covariances
    between blocks: in adapted demonstrations the base is nearly a function of the gripper pose, so each
    frame's joint covariance is almost singular along those couplings and tiny regression biases there
    would drag the fused gripper position (measured: 3 cm vs 5 mm end error on the manipulate test).
    """
    R_hat, covs, means = [], [], []
    yaw0 = predictions[0][0][:, 8]
    for mu, cov, R_ref in predictions:
        R_hat.append(so3_exp(mu[:, 3:6]) @ R_ref)
        G = _block(left_jacobian(mu[:, 3:6]))
        covs.append(G @ cov @ np.swapaxes(G, 1, 2))
        m = mu.copy()
        m[:, 8] += 2.0 * np.pi * np.round(np.mean(yaw0 - m[:, 8]) / (2.0 * np.pi))  # same yaw branch
        means.append(m)
    if len(predictions) == 1:
        return Attractor(np.empty(0), means[0][:, :3], R_hat[0], means[0][:, 6:9], covs[0])
    tr = np.stack([np.trace(c[:, 3:6, 3:6], axis1=1, axis2=2) for c in covs])  # (J, M)
    R0 = np.stack(R_hat)[np.argmin(tr, axis=0), np.arange(tr.shape[1])]
    for _ in range(iterations):
        lam = 0.0
        eta = 0.0
        for m, c, Rj in zip(means, covs, R_hat, strict=True):
            e = so3_log(Rj @ np.swapaxes(R0, 1, 2))
            H = _block(left_jacobian_inv(e))
            c_t = H @ c @ np.swapaxes(H, 1, 2)
            c_t = c_t * _BLOCK_MASK
            m_t = m.copy()
            m_t[:, 3:6] = e
            P = np.linalg.inv(c_t + 1e-12 * np.eye(9))
            lam = lam + P
            eta = eta + np.einsum("mij,mj->mi", P, m_t)
        cov = np.linalg.inv(lam)
        mean = np.einsum("mij,mj->mi", cov, eta)
        R0 = so3_exp(mean[:, 3:6]) @ R0
    return Attractor(np.empty(0), mean[:, :3], R0, mean[:, 6:9], 0.5 * (cov + np.swapaxes(cov, 1, 2)))


# ------------------------------------------------------------------------------------ generation


@dataclass(frozen=True)
class GenerationSettings:
    """Attractor gains, PR2-like speed caps and blending.

    ``kp`` = 100 s^-2 with ``kv`` = 2 sqrt(kp) = 20 s^-1 (critically damped, natural frequency 10 rad/s:
    a perturbation decays to < 1 % in ~0.66 s, no overshoot).  Caps: gripper 0.5 m/s and 1.5 rad/s, base
    0.5 m/s and 1.0 rad/s.  If ``duration`` is not given the learned mean duration is stretched until the
    attractor needs at most ``speed_margin`` of every cap.  The attractor is blended from the actual start
    over the first ``blend_in`` and into the target over the last ``blend_out`` of the phase with quintic
    weights (zero velocity and acceleration at both ends).  ``substeps`` semi-implicit Euler steps per output step; settle at most ``settle_max`` s.
    """

    kp: float = 100.0
    kv: float = 20.0
    max_gripper_speed: float = 0.5
    max_gripper_rate: float = 1.5
    max_base_speed: float = 0.5
    max_base_rate: float = 1.0
    speed_margin: float = 0.8
    blend_in: float = 0.3
    blend_out: float = 0.3
    substeps: int = 5
    lead_compensation: bool = True
    settle_max: float = 3.0
    settle_position_tol: float = 1e-3
    settle_angle_tol: float = np.deg2rad(0.2)

    def to_dict(self) -> dict[str, Any]:
        return {k: (bool(v) if isinstance(v, bool) else float(v) if isinstance(v, float) else v)
                for k, v in asdict(self).items()}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> GenerationSettings:
        return GenerationSettings(**dict(d))


@dataclass(frozen=True, eq=False)
class _Reference:
    """Blended attractor sampled on a time grid, with first and second time derivatives."""

    pos: np.ndarray
    rot: np.ndarray
    base: np.ndarray
    d_pos: np.ndarray
    dd_pos: np.ndarray
    omega: np.ndarray
    d_omega: np.ndarray
    d_base: np.ndarray
    dd_base: np.ndarray


def _derivatives(x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    if len(x) < 3:
        z = np.zeros_like(x)
        return z, z
    d = np.gradient(x, h, axis=0)
    return d, np.gradient(d, h, axis=0)


def _angular_velocity(R: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """World-frame angular velocity (central differences of ``log(R_k+1 R_k^T)``) and its derivative."""
    if len(R) < 3:
        z = np.zeros((len(R), 3))
        return z, z
    step = so3_log(R[1:] @ np.swapaxes(R[:-1], 1, 2)) / h  # (M-1, 3) at midpoints
    w = np.vstack([step[:1], 0.5 * (step[1:] + step[:-1]), step[-1:]])
    return w, np.gradient(w, h, axis=0)


# ---------------------------------------------------------------------------------- phase model


def _as_frames(frames: Any, n_frames: int | None = None) -> np.ndarray:
    F = np.asarray(frames, float)
    if F.shape == (4, 4):
        F = F[None]
    if n_frames is not None and F.shape != (n_frames, 4, 4):
        raise ValueError(f"expected {n_frames} frame(s) (n,4,4), got shape {F.shape}")
    return F


@dataclass
class PhaseMotionModel:
    """Time-driven (TP-)GMM of one phase; ``fit`` then ``generate`` (sklearn habits: hyper-parameters here,
    fitted state in the trailing-underscore fields).

    ``n_components=None`` picks K by BIC in ``component_range`` (default 5..10, which contains the authors'
    8 and 10) per frame.  ``reg_covar`` = 1e-5 is added to every covariance diagonal: a floor of ~3 mm / 3 mrad
    / 0.003 (phase time) standard deviation, which keeps covariances invertible when all demonstrations agree
    (e.g. the grasp at the end of a reach) without blurring the frame weighting of the product of Gaussians.
    Each demonstration is resampled to ``n_nodes`` nodes so every demonstration weighs the same.
    """

    n_components: int | None = None
    component_range: tuple[int, int] = (5, 10)
    reg_covar: float = 1e-5
    n_nodes: int = 60
    settings: GenerationSettings = field(default_factory=GenerationSettings)
    frame_models_: tuple[FrameModel, ...] = ()
    duration_: float = 0.0

    # ------------------------------------------------------------------ fitting

    @property
    def n_frames(self) -> int:
        return len(self.frame_models_)

    @property
    def is_fitted(self) -> bool:
        return self.n_frames > 0

    def fit(self, trajectories: Sequence[PhaseTrajectory], frames: Any, *, rng: np.random.Generator) -> PhaseMotionModel:
        """Fit on D demonstrations; ``frames`` is (D, 4, 4) for one frame per demo or (D, J, 4, 4) for J frames."""
        F = np.asarray(frames, float)
        if F.ndim == 3:
            F = F[:, None]
        if F.shape[0] != len(trajectories) or F.shape[2:] != (4, 4):
            raise ValueError(f"frames must be (D, 4, 4) or (D, J, 4, 4) with D = {len(trajectories)}; got {F.shape}")
        demos = [t.resampled(self.n_nodes) for t in trajectories]
        self.duration_ = float(np.mean([t.duration for t in trajectories]))
        models = []
        for j in range(F.shape[1]):
            g, b = zip(*(express_in_frame(d.gripper, d.base, F[i, j]) for i, d in enumerate(demos)), strict=True)
            R_ref = mean_pose(np.concatenate(g))[:3, :3]
            yaws = np.concatenate(b)[:, 2]
            yaw_ref = float(np.arctan2(np.sin(yaws).mean(), np.cos(yaws).mean()))
            X = np.concatenate([encode(d, F[i, j], R_ref, yaw_ref) for i, d in enumerate(demos)])
            models.append(FrameModel(self._fit_mixture(X, rng), R_ref, yaw_ref))
        self.frame_models_ = tuple(models)
        return self

    def _fit_mixture(self, X: np.ndarray, rng: np.random.Generator) -> Mixture:
        seed = int(rng.integers(2**31 - 1))
        lo, hi = self.component_range
        ks = [self.n_components] if self.n_components else range(lo, hi + 1)
        ks = [k for k in ks if k * 2 <= len(X)] or [1]
        best, best_bic = None, np.inf
        with threadpool_limits(1, user_api="blas"):  # 10x10 linear algebra: threads only add contention
            for k in ks:
                gm = fit_time_gmm(X, k, reg_covar=self.reg_covar, seed=seed)
                bic = gm.bic(X)
                if bic < best_bic:
                    best, best_bic = gm, bic
        order = np.argsort(best.means_[:, 0])  # components sorted by time
        return Mixture(best.weights_[order].copy(), best.means_[order].copy(), best.covariances_[order].copy())

    def encode(self, trajectory: PhaseTrajectory, frames: Any) -> list[np.ndarray]:
        """Per frame, the (F, 10) features of a trajectory."""
        F = _as_frames(frames, self.n_frames)
        return [fm.encode(trajectory, T) for fm, T in zip(self.frame_models_, F, strict=True)]

    def score(self, trajectories: Sequence[PhaseTrajectory], frames: Any) -> float:
        """Mean per-node log-likelihood, averaged over the frame-local mixtures (higher is better)."""
        F = np.asarray(frames, float)
        if F.ndim == 3 and self.n_frames == 1 and F.shape[0] == len(trajectories):
            F = F[:, None]
        vals = [fm.mixture.log_likelihood(fm.encode(t.resampled(self.n_nodes), F[i, j])).mean()
                for i, t in enumerate(trajectories) for j, fm in enumerate(self.frame_models_)]
        return float(np.mean(vals))

    def sample(self, n_samples: int, *, rng: np.random.Generator, frame: int = 0) -> np.ndarray:
        """``(n, 10)`` feature samples from one frame-local mixture (frame coordinates)."""
        return self.frame_models_[frame].mixture.sample(n_samples, rng)

    # --------------------------------------------------------------- regression

    def attractor(self, frames: Any, s: np.ndarray) -> Attractor:
        """The learned motion re-anchored to ``frames`` (J, 4, 4) at phase times ``s``: GMR per frame, product."""
        if not self.is_fitted:
            raise RuntimeError("PhaseMotionModel is not fitted")
        F = _as_frames(frames, self.n_frames)
        s = np.atleast_1d(np.asarray(s, float))
        preds = []
        for fm, T in zip(self.frame_models_, F, strict=True):
            mix_w, R_ref_w = fm.reanchored(T)
            reg = gmr(mix_w, s[:, None], [0], OUTPUTS)
            preds.append((reg.mean, reg.covariance, R_ref_w))
        a = product_of_frames(preds)
        return Attractor(s, a.position, a.rotation, a.base, a.covariance)

    def _reference(self, frames, s, start_g, start_b, goal_g, goal_b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Attractor at ``s`` blended from the actual start and into the target (exact at s = 0 and s = 1).

        Convex quintic blends, ``x0 + w_in (F - x0)`` then ``+ w_out (target - .)``: besides hitting both end
        poses exactly they make the reference's velocity and acceleration vanish at both ends, so the phase
        starts and ends at rest however the regression's slope looks there.  Rotations blend along geodesics.
        """
        cfg = self.settings
        a = self.attractor(frames, s)
        w_in = min_jerk(s / cfg.blend_in)[:, None]
        w_out = min_jerk((s - (1.0 - cfg.blend_out)) / cfg.blend_out)[:, None]
        pos = start_g[:3, 3] + w_in * (a.position - start_g[:3, 3])
        rot = so3_exp(w_in * continuous_log(a.rotation @ start_g[:3, :3].T)) @ start_g[:3, :3]
        base = a.base.copy()
        base[:, 2] += 2.0 * np.pi * np.round((start_b[2] - base[0, 2]) / (2.0 * np.pi))  # start's yaw branch
        base = start_b + w_in * (base - start_b)
        if goal_g is None or goal_b is None:  # no target given: the learned end, still reached at rest
            end = self.attractor(frames, np.array([1.0]))
            if goal_g is None:
                goal_g = np.eye(4)
                goal_g[:3, :3], goal_g[:3, 3] = end.rotation[0], end.position[0]
            if goal_b is None:
                goal_b = end.base[0]  # yaw branch fixed below
        pos = pos + w_out * (goal_g[:3, 3] - pos)
        rot = so3_exp(w_out * continuous_log(goal_g[:3, :3] @ np.swapaxes(rot, 1, 2))) @ rot
        g_b = np.asarray(goal_b, float).copy()
        g_b[2] = base[-1, 2] + wrap_angle(g_b[2] - base[-1, 2])
        base = base + w_out * (g_b - base)
        return pos, rot, base

    def _duration(self, ref_at) -> float:
        cfg = self.settings
        s = np.linspace(0.0, 1.0, 201)
        pos, rot, base = ref_at(s)
        ds = s[1] - s[0]
        rate_p = np.linalg.norm(np.diff(pos, axis=0), axis=1).max() / ds
        rate_r = np.linalg.norm(so3_log(rot[1:] @ np.swapaxes(rot[:-1], 1, 2)), axis=1).max() / ds
        rate_b = np.linalg.norm(np.diff(base[:, :2], axis=0), axis=1).max() / ds
        rate_y = np.abs(np.diff(base[:, 2])).max() / ds
        m = cfg.speed_margin
        return float(max(self.duration_, rate_p / (m * cfg.max_gripper_speed), rate_r / (m * cfg.max_gripper_rate),
                         rate_b / (m * cfg.max_base_speed), rate_y / (m * cfg.max_base_rate), 1e-3))

    def generate(
        self,
        start_gripper: np.ndarray,
        start_base: np.ndarray,
        frames: Any,
        goal_gripper: np.ndarray | None = None,
        *,
        goal_base: np.ndarray | None = None,
        dt: float = 0.05,
        duration: float | None = None,
        orientation: str = "learned",
    ) -> PhaseTrajectory:
        """Drive the robot from its current gripper pose (4x4) and base (x, y, yaw) along the learned motion.

        Ends at ``goal_gripper`` if given (grasp pose for reach, goal pose for manipulate), else at the
        learned end (release: the retreat).  Output sampled every ``dt`` s, first node exactly the start,
        then a settle of at most ``settings.settle_max`` s until converged.

        ``orientation``: ``learned`` follows the regression's orientation; ``slerp`` turns the gripper along
        the geodesic from the start to the target orientation over the phase (positions still learned) — for
        reaches, whose early orientations are the human hand's, not the robot's; ``hold`` keeps the start
        orientation (a retreat after releasing).
        """
        cfg = self.settings
        F = _as_frames(frames, self.n_frames)
        g0 = np.asarray(start_gripper, float).copy()
        b0 = np.asarray(start_base, float).reshape(3).copy()
        gg = None if goal_gripper is None else np.asarray(goal_gripper, float)

        def ref_at(s):
            pos, rot, base = self._reference(F, s, g0, b0, gg, goal_base)
            if orientation == "hold":
                rot = np.broadcast_to(g0[:3, :3], rot.shape).copy()
            elif orientation == "slerp":
                R_end = gg[:3, :3] if gg is not None else rot[-1]
                v = so3_log(R_end @ g0[:3, :3].T)
                w = min_jerk(np.clip(np.asarray(s, float), 0.0, 1.0))[:, None]
                rot = so3_exp(w * v) @ g0[:3, :3]
            return pos, rot, base

        T = self._duration(ref_at) if duration is None else float(duration)
        n_out = max(int(np.ceil(T / dt - 1e-9)), 1)
        T = n_out * dt
        n_sub = max(int(cfg.substeps), 1)
        h = dt / n_sub
        t = np.arange(n_out * n_sub + 1) * h
        pos, rot, base = ref_at(t / T)
        if cfg.lead_compensation:
            (d_pos, dd_pos), (w, dw), (d_base, dd_base) = _derivatives(pos, h), _angular_velocity(rot, h), _derivatives(base, h)
        else:
            d_pos = dd_pos = np.zeros_like(pos)
            w = dw = np.zeros((len(rot), 3))
            d_base = dd_base = np.zeros_like(base)
        return _integrate(cfg, g0, b0, pos, rot, base, d_pos, dd_pos, w, dw, d_base, dd_base, n_sub, h)

    # ----------------------------------------------------------------- storage

    def to_dict(self) -> dict[str, Any]:
        return {
            "n_components": self.n_components,
            "component_range": list(self.component_range),
            "reg_covar": self.reg_covar,
            "n_nodes": self.n_nodes,
            "settings": self.settings.to_dict(),
            "frame_models": [fm.to_dict() for fm in self.frame_models_],
            "duration": self.duration_,
        }

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> PhaseMotionModel:
        return PhaseMotionModel(
            n_components=d["n_components"],
            component_range=tuple(d["component_range"]),
            reg_covar=float(d["reg_covar"]),
            n_nodes=int(d["n_nodes"]),
            settings=GenerationSettings.from_dict(d["settings"]),
            frame_models_=tuple(FrameModel.from_dict(f) for f in d["frame_models"]),
            duration_=float(d["duration"]),
        )


def _integrate(cfg: GenerationSettings, g0, b0, pos, rot, base, d_pos, dd_pos, w_ref, dw_ref, d_base, dd_base,
               n_sub: int, h: float) -> PhaseTrajectory:
    """Semi-implicit Euler of the critically damped pursuit, then a bounded settle at the final attractor.

    In plain Python floats: thousands of steps of 3-vectors, where numpy's per-call overhead was most of the
    time of a plan's motion generation."""
    kp, kv = float(cfg.kp), float(cfg.kv)
    P, Rr, B = pos.tolist(), rot.tolist(), base.tolist()
    dP, ddP, W, dW, dB, ddB = (np.asarray(a, float).tolist() for a in (d_pos, dd_pos, w_ref, dw_ref, d_base, dd_base))
    x = [float(c) for c in g0[:3, 3]]
    R = [[float(c) for c in row] for row in g0[:3, :3]]
    xb, yaw = [float(b0[0]), float(b0[1])], float(b0[2])
    v, w, vb, wy = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0], 0.0
    g_speed, g_rate, b_speed, b_rate = (float(cfg.max_gripper_speed), float(cfg.max_gripper_rate),
                                        float(cfg.max_base_speed), float(cfg.max_base_rate))
    times, grip, bases = [0.0], [np.asarray(g0, float).copy()], [np.asarray(b0, float).reshape(3).copy()]
    n = len(P)
    n_settle = int(np.ceil(cfg.settle_max / h))
    zero = (0.0, 0.0, 0.0)
    for k in range(1, n + n_settle):
        i = min(k, n - 1)
        moving = k < n
        dp, ddp = (dP[i], ddP[i]) if moving else (zero, zero)
        v = _capf([v[j] + (kp * (P[i][j] - x[j]) + kv * (dp[j] - v[j]) + ddp[j]) * h for j in range(3)], g_speed)
        x = [x[j] + v[j] * h for j in range(3)]
        e = _log_rt(Rr[i], R)
        wr, dwr = (W[i], dW[i]) if moving else (zero, zero)
        w = _capf([w[j] + (kp * e[j] + kv * (wr[j] - w[j]) + dwr[j]) * h for j in range(3)], g_rate)
        R = _exp_times([w[0] * h, w[1] * h, w[2] * h], R)
        db, ddb = (dB[i], ddB[i]) if moving else (zero, zero)
        vb = _capf([vb[j] + (kp * (B[i][j] - xb[j]) + kv * (db[j] - vb[j]) + ddb[j]) * h for j in range(2)], b_speed)
        xb = [xb[0] + vb[0] * h, xb[1] + vb[1] * h]
        wy = min(max(wy + (kp * (B[i][2] - yaw) + kv * (db[2] - wy) + ddb[2]) * h, -b_rate), b_rate)
        yaw = yaw + wy * h
        if k % n_sub:
            continue
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, x
        times.append(k * h)
        grip.append(T)
        bases.append(np.array([xb[0], xb[1], yaw]))
        if k >= n - 1 and _converged(cfg, np.array(x), np.array(R), np.array(xb), yaw, np.array(v), np.array(w),
                                     np.array(vb), wy, pos[-1], rot[-1], base[-1]):
            break
    return PhaseTrajectory(np.asarray(times), np.asarray(grip), np.asarray(bases))


def _capf(v: list[float], vmax: float) -> list[float]:
    n = math.sqrt(sum(c * c for c in v))
    return [c * (vmax / n) for c in v] if n > vmax else v


def _log_rt(A, R) -> list[float]:
    """Rotation vector of ``A R^T`` (lists of rows), as ``_log1`` does it."""
    M = [[A[r][0] * R[c][0] + A[r][1] * R[c][1] + A[r][2] * R[c][2] for c in range(3)] for r in range(3)]
    cth = min(max((M[0][0] + M[1][1] + M[2][2] - 1.0) * 0.5, -1.0), 1.0)
    th = math.acos(cth)
    wv = [M[2][1] - M[1][2], M[0][2] - M[2][0], M[1][0] - M[0][1]]
    if th < 1e-7:
        return [0.5 * c for c in wv]
    if th > math.pi - 1e-3:
        return Rotation.from_matrix(np.array(M)).as_rotvec().tolist()
    f = th / (2.0 * math.sin(th))
    return [f * c for c in wv]


def _exp_times(u: list[float], R) -> list[list[float]]:
    """``exp(u) R`` (Rodrigues) for a rotation vector and a rotation as lists of rows."""
    ux, uy, uz = u
    t2 = ux * ux + uy * uy + uz * uz
    th = math.sqrt(t2)
    if th < 1e-9:
        a, b = 1.0, 0.0
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / t2
    # I + a K + b K^2, with K^2 = u u^T - |u|^2 I
    E = ((1.0 + b * (ux * ux - t2), -a * uz + b * ux * uy, a * uy + b * ux * uz),
         (a * uz + b * ux * uy, 1.0 + b * (uy * uy - t2), -a * ux + b * uy * uz),
         (-a * uy + b * ux * uz, a * ux + b * uy * uz, 1.0 + b * (uz * uz - t2)))
    r0, r1, r2 = R
    return [[e[0] * r0[c] + e[1] * r1[c] + e[2] * r2[c] for c in range(3)] for e in E]


def _converged(cfg, x, R, xb, yaw, v, w, vb, wy, p_t, R_t, b_t) -> bool:
    tol_p, tol_a = cfg.settle_position_tol, cfg.settle_angle_tol
    return bool(
        np.linalg.norm(p_t - x) < tol_p and np.linalg.norm(_log1(R_t @ R.T)) < tol_a
        and np.linalg.norm(b_t[:2] - xb) < 2 * tol_p and abs(b_t[2] - yaw) < tol_a
        and np.linalg.norm(v) < 10 * tol_p and np.linalg.norm(w) < 10 * tol_a
        and np.linalg.norm(vb) < 10 * tol_p and abs(wy) < 10 * tol_a
    )


# --------------------------------------------------------------------------------- action model


def phase_frames(phase: str, object_start: np.ndarray, object_goal: np.ndarray) -> np.ndarray:
    """The frames a phase is expressed in: reach -> start; manipulate -> (start, goal); release -> goal."""
    if phase == Phase.REACH:
        return np.asarray(object_start, float)[None]
    if phase == Phase.MANIPULATE:
        return np.stack([np.asarray(object_start, float), np.asarray(object_goal, float)])
    if phase == Phase.RELEASE:
        return np.asarray(object_goal, float)[None]
    raise ValueError(f"unknown phase {phase!r}")


def estimate_grasp(reaches: Sequence[PhaseTrajectory], object_starts: np.ndarray) -> np.ndarray:
    """Mean tool pose relative to the object at the end of the reaches, ``X_OG`` (4x4)."""
    rel = invert(np.asarray(object_starts, float)) @ np.stack([r.gripper[-1] for r in reaches])
    return mean_pose(rel)


@dataclass
class ActionMotionModel:
    """The three phase models of one action, the robot grasp ``X_OG`` (tool frame in the object frame) and,
    for a door, the axis the demonstrations turned it about (``articulation``, learned, else None)."""

    phases: dict[str, PhaseMotionModel] = field(default_factory=lambda: {p: PhaseMotionModel() for p in PHASES})
    grasp_: np.ndarray = field(default_factory=lambda: np.eye(4))
    articulation: Articulation | None = None

    def fit(
        self,
        demonstrations: Sequence[Mapping[str, PhaseTrajectory]],
        object_starts: np.ndarray,
        object_goals: np.ndarray,
        grasp: np.ndarray,
        *,
        rng: np.random.Generator,
        articulation: Articulation | None = None,
    ) -> ActionMotionModel:
        """``demonstrations[i][phase]`` adapted trajectories; ``object_starts/goals`` (D, 4, 4) world poses."""
        O_s, O_g = np.asarray(object_starts, float), np.asarray(object_goals, float)
        for p in PHASES:
            frames = np.stack([phase_frames(p, s, g) for s, g in zip(O_s, O_g, strict=True)])
            self.phases[p].fit([d[p] for d in demonstrations], frames, rng=rng)
        self.grasp_ = np.asarray(grasp, float).copy()
        self.articulation = articulation
        return self

    def on_arc(self, object_start: np.ndarray, object_pose: np.ndarray) -> np.ndarray:
        """An articulated object's pose moved onto its learned arc (unchanged for a free object)."""
        if self.articulation is None:
            return np.asarray(object_pose, float)
        return self.articulation.project(object_start, object_pose)

    def carried_object(self, manipulate: PhaseTrajectory) -> np.ndarray:
        """``(F, 4, 4)`` object poses while grasped: ``X_WO = X_WG X_OG^-1``."""
        return manipulate.gripper @ invert(self.grasp_)

    def generate_action(
        self,
        object_start: np.ndarray,
        object_goal: np.ndarray,
        start_gripper: np.ndarray,
        start_base: np.ndarray,
        *,
        dt: float = 0.05,
        orientations: Mapping[str, str] | None = None,
    ) -> dict[str, PhaseTrajectory]:
        """Reach to ``object_start @ grasp``, carry to ``object_goal @ grasp``, release; each phase starts where
        the previous one ended.  Every phase's clock starts at 0. ``orientations``: per phase, see
        ``PhaseMotionModel.generate`` (default: all learned). An articulated object's goal and carried path are
        kept on its learned arc."""
        O_s = np.asarray(object_start, float)
        O_g = self.on_arc(O_s, object_goal)
        targets = {Phase.REACH.value: O_s @ self.grasp_, Phase.MANIPULATE.value: O_g @ self.grasp_,
                   Phase.RELEASE.value: None}
        g, b = np.asarray(start_gripper, float), np.asarray(start_base, float)
        out: dict[str, PhaseTrajectory] = {}
        for p in PHASES:
            traj = self.phases[p].generate(g, b, phase_frames(p, O_s, O_g), targets[p], dt=dt,
                                           orientation=(orientations or {}).get(p, "learned"))
            if p == Phase.MANIPULATE.value and self.articulation is not None:
                carried = self.articulation.project_path(O_s, traj.gripper @ invert(self.grasp_))
                traj = replace(traj, gripper=carried @ self.grasp_)
            out[p] = traj
            g, b = traj.gripper[-1], traj.base[-1]
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"grasp": self.grasp_.tolist(), "phases": {p: m.to_dict() for p, m in self.phases.items()},
                "articulation": None if self.articulation is None else self.articulation.to_dict()}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> ActionMotionModel:
        return ActionMotionModel({p: PhaseMotionModel.from_dict(m) for p, m in d["phases"].items()},
                                 np.asarray(d["grasp"], float), Articulation.from_dict(d.get("articulation")))
