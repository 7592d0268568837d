"""The moving attractor of a phase and the critically damped pursuit that follows it.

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

Fusion: each frame's GMR prediction, mapped to the world, is combined with the others by a product of
Gaussians (``product_of_frames``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from tai_drake.learning.trajectory import PhaseTrajectory
from tai_drake.poses import left_jacobian, left_jacobian_inv, rotation_vector, so3_exp, so3_log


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
    would drag the fused gripper position.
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

_NEAR_PI = math.pi - 1e-3  # nearer pi than this, a rotation's log is taken by scipy (its axis from the matrix)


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


def pursue(cfg: GenerationSettings, g0: np.ndarray, b0: np.ndarray, pos: np.ndarray, rot: np.ndarray,
           base: np.ndarray, n_sub: int, h: float) -> PhaseTrajectory:
    """Follow the reference sampled every ``h`` s (output every ``n_sub`` steps) from gripper ``g0``, base ``b0``."""
    if cfg.lead_compensation:
        (d_pos, dd_pos), (w, dw), (d_base, dd_base) = _derivatives(pos, h), _angular_velocity(rot, h), _derivatives(base, h)
    else:
        d_pos = dd_pos = np.zeros_like(pos)
        w = dw = np.zeros((len(rot), 3))
        d_base = dd_base = np.zeros_like(base)
    return _integrate(cfg, g0, b0, pos, rot, base, d_pos, dd_pos, w, dw, d_base, dd_base, n_sub, h)


def _integrate(cfg: GenerationSettings, g0, b0, pos, rot, base, d_pos, dd_pos, w_ref, dw_ref, d_base, dd_base,
               n_sub: int, h: float) -> PhaseTrajectory:
    """Semi-implicit Euler of the critically damped pursuit, then a bounded settle at the final attractor.

    In plain Python floats, each 3-vector as three names: thousands of steps of 3-vectors, where numpy's
    per-call overhead (and then list building) was most of the time of a plan's motion generation."""
    kp, kv = float(cfg.kp), float(cfg.kv)
    P, Rr, B = pos.tolist(), rot.tolist(), base.tolist()
    dP, ddP, W, dW, dB, ddB = (np.asarray(a, float).tolist() for a in (d_pos, dd_pos, w_ref, dw_ref, d_base, dd_base))
    x0, x1, x2 = (float(c) for c in g0[:3, 3])
    R = tuple(float(c) for c in np.asarray(g0, float)[:3, :3].ravel())  # row-major, as the helpers take it
    xb0, xb1, yaw = float(b0[0]), float(b0[1]), float(b0[2])
    v0 = v1 = v2 = w0 = w1 = w2 = vb0 = vb1 = wy = 0.0
    g_speed, g_rate, b_speed, b_rate = (float(cfg.max_gripper_speed), float(cfg.max_gripper_rate),
                                        float(cfg.max_base_speed), float(cfg.max_base_rate))
    times, grip, bases = [0.0], [np.asarray(g0, float).copy()], [np.asarray(b0, float).reshape(3).copy()]
    n = len(P)
    n_settle = int(np.ceil(cfg.settle_max / h))
    zero = (0.0, 0.0, 0.0)
    sqrt = math.sqrt
    for k in range(1, n + n_settle):
        i = min(k, n - 1)
        moving = k < n
        dp, ddp = (dP[i], ddP[i]) if moving else (zero, zero)
        p = P[i]
        v0 = v0 + (kp * (p[0] - x0) + kv * (dp[0] - v0) + ddp[0]) * h
        v1 = v1 + (kp * (p[1] - x1) + kv * (dp[1] - v1) + ddp[1]) * h
        v2 = v2 + (kp * (p[2] - x2) + kv * (dp[2] - v2) + ddp[2]) * h
        nv = sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if nv > g_speed:
            f = g_speed / nv
            v0, v1, v2 = v0 * f, v1 * f, v2 * f
        x0, x1, x2 = x0 + v0 * h, x1 + v1 * h, x2 + v2 * h
        e0, e1, e2 = _log_times_transposed(Rr[i], R)
        wr, dwr = (W[i], dW[i]) if moving else (zero, zero)
        w0 = w0 + (kp * e0 + kv * (wr[0] - w0) + dwr[0]) * h
        w1 = w1 + (kp * e1 + kv * (wr[1] - w1) + dwr[1]) * h
        w2 = w2 + (kp * e2 + kv * (wr[2] - w2) + dwr[2]) * h
        nw = sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        if nw > g_rate:
            f = g_rate / nw
            w0, w1, w2 = w0 * f, w1 * f, w2 * f
        R = _exp_times(w0 * h, w1 * h, w2 * h, R)
        db, ddb = (dB[i], ddB[i]) if moving else (zero, zero)
        bk = B[i]
        vb0 = vb0 + (kp * (bk[0] - xb0) + kv * (db[0] - vb0) + ddb[0]) * h
        vb1 = vb1 + (kp * (bk[1] - xb1) + kv * (db[1] - vb1) + ddb[1]) * h
        nb = sqrt(vb0 * vb0 + vb1 * vb1)
        if nb > b_speed:
            f = b_speed / nb
            vb0, vb1 = vb0 * f, vb1 * f
        xb0, xb1 = xb0 + vb0 * h, xb1 + vb1 * h
        wy = min(max(wy + (kp * (bk[2] - yaw) + kv * (db[2] - wy) + ddb[2]) * h, -b_rate), b_rate)
        yaw = yaw + wy * h
        if k % n_sub:
            continue
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = (R[0:3], R[3:6], R[6:9]), (x0, x1, x2)
        times.append(k * h)
        grip.append(T)
        bases.append(np.array([xb0, xb1, yaw]))
        if k >= n - 1 and _converged(cfg, np.array([x0, x1, x2]), T[:3, :3].copy(), np.array([xb0, xb1]), yaw,
                                     np.array([v0, v1, v2]), np.array([w0, w1, w2]), np.array([vb0, vb1]), wy,
                                     pos[-1], rot[-1], base[-1]):
            break
    return PhaseTrajectory(np.asarray(times), np.asarray(grip), np.asarray(bases))


def _log_times_transposed(A, R: tuple) -> tuple[float, float, float]:
    """Rotation vector of ``A R^T`` (``A`` as rows, ``R`` row-major), as ``rotation_vector`` takes it."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    m00 = a00 * r00 + a01 * r01 + a02 * r02
    m11 = a10 * r10 + a11 * r11 + a12 * r12
    m22 = a20 * r20 + a21 * r21 + a22 * r22
    m21 = a20 * r10 + a21 * r11 + a22 * r12
    m12 = a10 * r20 + a11 * r21 + a12 * r22
    m02 = a00 * r20 + a01 * r21 + a02 * r22
    m20 = a20 * r00 + a21 * r01 + a22 * r02
    m10 = a10 * r00 + a11 * r01 + a12 * r02
    m01 = a00 * r10 + a01 * r11 + a02 * r12
    th = math.acos(min(max((m00 + m11 + m22 - 1.0) * 0.5, -1.0), 1.0))
    if th < 1e-7:
        return 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)
    if th > _NEAR_PI:
        return tuple(Rotation.from_matrix(np.array([[m00, m01, m02], [m10, m11, m12], [m20, m21, m22]])
                                          ).as_rotvec().tolist())
    f = th / (2.0 * math.sin(th))
    return f * (m21 - m12), f * (m02 - m20), f * (m10 - m01)


def _exp_times(ux: float, uy: float, uz: float, R: tuple) -> tuple:
    """``exp(u) R`` (Rodrigues: I + a K + b K^2, with K^2 = u u^T - |u|^2 I), ``R`` row-major."""
    t2 = ux * ux + uy * uy + uz * uz
    th = math.sqrt(t2)
    if th < 1e-9:
        a, b = 1.0, 0.0
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / t2
    e00, e01, e02 = 1.0 + b * (ux * ux - t2), -a * uz + b * ux * uy, a * uy + b * ux * uz
    e10, e11, e12 = a * uz + b * ux * uy, 1.0 + b * (uy * uy - t2), -a * ux + b * uy * uz
    e20, e21, e22 = -a * uy + b * ux * uz, a * ux + b * uy * uz, 1.0 + b * (uz * uz - t2)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = R
    return (e00 * r00 + e01 * r10 + e02 * r20, e00 * r01 + e01 * r11 + e02 * r21, e00 * r02 + e01 * r12 + e02 * r22,
            e10 * r00 + e11 * r10 + e12 * r20, e10 * r01 + e11 * r11 + e12 * r21, e10 * r02 + e11 * r12 + e12 * r22,
            e20 * r00 + e21 * r10 + e22 * r20, e20 * r01 + e21 * r11 + e22 * r21, e20 * r02 + e21 * r12 + e22 * r22)


def _converged(cfg, x, R, xb, yaw, v, w, vb, wy, p_t, R_t, b_t) -> bool:
    tol_p, tol_a = cfg.settle_position_tol, cfg.settle_angle_tol
    return bool(
        np.linalg.norm(p_t - x) < tol_p and np.linalg.norm(rotation_vector(R_t @ R.T)) < tol_a
        and np.linalg.norm(b_t[:2] - xb) < 2 * tol_p and abs(b_t[2] - yaw) < tol_a
        and np.linalg.norm(v) < 10 * tol_p and np.linalg.norm(w) < 10 * tol_a
        and np.linalg.norm(vb) < 10 * tol_p and abs(wy) < 10 * tol_a
    )
