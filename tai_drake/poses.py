"""Rigid-pose math shared by every layer.

Poses are Drake ``RigidTransform`` objects where one pose crosses an API, and stacks of 4x4 homogeneous
matrices (shape ``(N, 4, 4)``) where many poses are processed at once (scoring thousands of states,
clustering goal samples). Quaternions are always ``(w, x, y, z)``, as Drake and the demonstration format use.
Rotations as rotation vectors (``so3_exp`` / ``so3_log``, the SO(3) left Jacobians) serve the learned motion
models, whose orientations are small left perturbations of a reference.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from scipy.spatial.transform import Rotation


def from_xyz_rpy_deg(xyz: Sequence[float], rpy_deg: Sequence[float]) -> RigidTransform:
    """The pose a scenario file writes as ``xyz`` (m) and ``rpy`` (degrees, Drake's roll-pitch-yaw)."""
    return RigidTransform(RollPitchYaw(np.deg2rad(np.asarray(rpy_deg, float))), np.asarray(xyz, float))


def to_xyz_rpy_deg(X: RigidTransform) -> tuple[np.ndarray, np.ndarray]:
    """Position and roll-pitch-yaw in degrees: the scenario files' and reports' convention."""
    return X.translation().copy(), np.rad2deg(RollPitchYaw(X.rotation()).vector())


def from_pq(p: Sequence[float], q_wxyz: Sequence[float]) -> RigidTransform:
    """Pose from a position and a (w, x, y, z) quaternion; the quaternion is normalised."""
    q = np.asarray(q_wxyz, float)
    q = q / np.linalg.norm(q)
    R = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    return RigidTransform(RotationMatrix(R), np.asarray(p, float))


def to_pq(X: RigidTransform) -> tuple[np.ndarray, np.ndarray]:
    """Position and (w, x, y, z) quaternion with w >= 0."""
    return X.translation().copy(), quat_wxyz_from_matrices(X.rotation().matrix()[None])[0]


def planar(x: float, y: float, yaw: float, z: float = 0.0) -> RigidTransform:
    """A pose turned ``yaw`` about the world z axis at (x, y, z): furniture, bases, sampled placements."""
    return RigidTransform(RotationMatrix.MakeZRotation(yaw), [x, y, z])


def planar_rotation(yaw: float) -> np.ndarray:
    """The 2x2 rotation by ``yaw``: planar base offsets turned into or out of an object's frame."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def planar_matrix(x: float, y: float, yaw: float) -> np.ndarray:
    """The 4x4 transform of a planar pose (x, y, yaw): how robot bases are stored relative to objects."""
    T = np.eye(4)
    T[:2, :2] = planar_rotation(yaw)
    T[:2, 3] = [x, y]
    return T


def min_jerk(tau):
    """Minimum-jerk progress in [0, 1] for ``tau`` clipped to [0, 1]: zero velocity and acceleration at both
    ends, as a human point-to-point motion from rest to rest (Flash & Hogan); peak rate 1.875."""
    t = np.clip(np.asarray(tau, float), 0.0, 1.0)
    return t**3 * (10.0 - 15.0 * t + 6.0 * t * t)


def yaw_of(X: RigidTransform) -> float:
    """Heading of the pose's x axis projected on the ground plane."""
    R = X.rotation().matrix()
    return float(np.arctan2(R[1, 0], R[0, 0]))


def wrap_angle(a):
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


# ---------------------------------------------------------------- stacks of 4x4 matrices


def as_matrices(poses: Sequence[RigidTransform] | RigidTransform) -> np.ndarray:
    """``(N, 4, 4)`` homogeneous matrices of a pose or a sequence of poses."""
    if isinstance(poses, RigidTransform):
        return poses.GetAsMatrix4()[None]
    if len(poses) == 0:
        return np.zeros((0, 4, 4))
    return np.stack([X.GetAsMatrix4() for X in poses])


def to_rigid_transform(T: np.ndarray) -> RigidTransform:
    """One 4x4 matrix to a RigidTransform; the rotation block is re-orthonormalised."""
    R = Rotation.from_matrix(T[:3, :3]).as_matrix()
    return RigidTransform(RotationMatrix(R), T[:3, 3].copy())


def to_rigid_transforms(T: np.ndarray) -> list[RigidTransform]:
    """``to_rigid_transform`` of a stack ``(N, 4, 4)``, the rotations re-orthonormalised in one call."""
    T = np.asarray(T, float).reshape(-1, 4, 4)
    if not len(T):
        return []
    R = Rotation.from_matrix(T[:, :3, :3]).as_matrix()
    return [RigidTransform(RotationMatrix(Ri), Ti[:3, 3].copy()) for Ri, Ti in zip(R, T, strict=True)]


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a stack of rigid transforms without a general matrix inverse."""
    T = np.asarray(T, float)
    R = T[..., :3, :3]
    p = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, p)
    out[..., 3, 3] = 1.0
    return out


def relative(T_WA: np.ndarray, T_WB: np.ndarray) -> np.ndarray:
    """Pose of B in A's frame, ``X_AB = X_WA^-1 X_WB``, broadcast over leading dimensions."""
    return invert(T_WA) @ np.asarray(T_WB, float)


def without_spin(T: np.ndarray) -> np.ndarray:
    """The pose of a body symmetric about its own z axis (a bowl, a cylinder) with that spin removed.

    Such a body has no heading of its own: any rotation about its z axis describes it equally well, and a
    tracker's arbitrary choice must not end up in relative poses. The canonical frame keeps the origin and
    the z axis and turns x toward the world's x axis (toward its y axis when z is along world x).
    Broadcast over leading dimensions; idempotent and invariant to ``T @ Rz(theta)``.
    """
    T = np.array(T, float)
    z = T[..., :3, 2]
    ref = np.zeros_like(z)
    ref[..., 0] = 1.0
    along_x = np.abs(z[..., 0]) > 0.9
    ref[along_x] = [0.0, 1.0, 0.0]
    x = ref - np.sum(ref * z, axis=-1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    T[..., :3, 0], T[..., :3, 1] = x, y
    return T


def symmetric_relative(rel: np.ndarray, reference_symmetric: bool, object_symmetric: bool,
                       on_axis: float = 0.01) -> np.ndarray:
    """A relative pose ``rel = X_l^-1 X_k`` (o_k in o_l's frame) with what a z-symmetric body leaves undefined
    taken out, so that relations to a bowl say what the teacher meant: "0.2 m from it, broad side facing it".

    * o_l symmetric (about its own z): its frame is turned about z so that o_k lies on its +x half-plane. The
      relation then keeps the distance, height and o_k's orientation toward o_l, and drops *where round* o_l
      o_k stands, which neither o_l's (arbitrary) spin nor the world's axes can define. Within ``on_axis`` m
      of o_l's axis the direction is undefined too; o_k's own x axis takes its place there.
    * o_k symmetric: its spin relative to (the turned) o_l is removed (:func:`without_spin` in that frame).
    Broadcast over leading dimensions; invariant to ``X_l Rz(a)`` (o_l symmetric), to ``X_k Rz(b)`` (o_k
    symmetric) and, for a symmetric o_l, to o_k orbiting o_l's axis.
    """
    T = np.array(rel, float)
    if reference_symmetric:  # first: o_k's spin is then taken relative to this turned frame
        p = T[..., :3, 3]
        far = np.hypot(p[..., 0], p[..., 1]) > on_axis
        phi = np.where(far, np.arctan2(p[..., 1], p[..., 0]), np.arctan2(T[..., 1, 0], T[..., 0, 0]))
        c, s = np.cos(phi), np.sin(phi)
        Rz_inv = np.zeros(phi.shape + (3, 3))
        Rz_inv[..., 0, 0], Rz_inv[..., 0, 1], Rz_inv[..., 1, 0], Rz_inv[..., 1, 1] = c, s, -s, c
        Rz_inv[..., 2, 2] = 1.0
        T[..., :3, :3] = Rz_inv @ T[..., :3, :3]
        T[..., :3, 3] = np.einsum("...ij,...j->...i", Rz_inv, p)
    if object_symmetric:
        T = without_spin(T)
    return T


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Geodesic angle (rad) of rotation matrices ``(..., 3, 3)``."""
    tr = np.trace(R, axis1=-2, axis2=-1)
    return np.arccos(np.clip((tr - 1.0) * 0.5, -1.0, 1.0))


def rotation_distance(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Geodesic angle between two stacks of rotations."""
    return rotation_angle(np.swapaxes(R_a, -1, -2) @ R_b)


def translation_distance(T_a: np.ndarray, T_b: np.ndarray) -> np.ndarray:
    """Distances between the positions of two (stacks of) 4x4 transforms."""
    return np.linalg.norm(np.asarray(T_a)[..., :3, 3] - np.asarray(T_b)[..., :3, 3], axis=-1)


def quat_wxyz_from_matrices(R: np.ndarray) -> np.ndarray:
    """``(N, 4)`` unit quaternions (w, x, y, z), sign chosen so that w >= 0."""
    q = Rotation.from_matrix(np.asarray(R).reshape(-1, 3, 3)).as_quat()  # x, y, z, w
    q = q[:, [3, 0, 1, 2]]
    q[q[:, 0] < 0] *= -1.0
    return q


def matrices_from_pq(p: np.ndarray, q_wxyz: np.ndarray) -> np.ndarray:
    """``(N, 4, 4)`` from ``(N, 3)`` positions and ``(N, 4)`` (w, x, y, z) quaternions (normalised here)."""
    p = np.asarray(p, float).reshape(-1, 3)
    q = np.asarray(q_wxyz, float).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    T = np.tile(np.eye(4), (len(p), 1, 1))
    T[:, :3, :3] = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    T[:, :3, 3] = p
    return T


def mean_pose(T: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted mean of poses: arithmetic mean of positions, chordal L2 mean of rotations.

    The rotation mean is scipy's ``Rotation.mean`` (the rotation closest in Frobenius norm to the
    weighted sum of the matrices), the proper average on SO(3) for clusters of nearby rotations.
    """
    T = np.asarray(T, float).reshape(-1, 4, 4)
    w = np.ones(len(T)) if weights is None else np.asarray(weights, float)
    out = np.eye(4)
    out[:3, 3] = np.average(T[:, :3, 3], axis=0, weights=w)
    out[:3, :3] = Rotation.from_matrix(T[:, :3, :3]).mean(weights=w).as_matrix()
    return out


def slerp_matrices(R_a: np.ndarray, R_b: np.ndarray, s: float) -> np.ndarray:
    """Rotation ``s`` of the way from ``R_a`` to ``R_b`` along the geodesic."""
    d = Rotation.from_matrix(R_a.T @ R_b).as_rotvec()
    return R_a @ Rotation.from_rotvec(s * d).as_matrix()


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


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vector of one matrix; exact away from pi, falls back to scipy near it (cheaper than
    ``so3_log`` for a single matrix in a loop)."""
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
