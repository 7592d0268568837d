"""Articulation learned from the demonstrations: does the manipulated object turn about a fixed axis?

No hinge model is given to the learner (Section IV-B2), but the demonstrated object poses encode it: while a
door is pulled open one line of its body stays put. For every manipulation phase, the object's pose relative
to its start, ``T_t = X_0^-1 X_t = (R_t, p_t)``, leaves a point ``c`` (object frame) fixed when
``(R_t - I) c = -p_t``; stacking all time steps of all demonstrations gives a linear least-squares problem for
``c`` (the component along the rotation axis is unobservable and taken at the smallest norm). The axis is the
mean rotation axis of the ``R_t``. The action is articulated when the object turned far enough for ``c`` to be
observable (``min_rotation_deg``), the fixed point held to ``max_residual`` (m, RMS) and the axes agree
(90 % of them within ``acos(min_axis_agreement)`` of the mean). An axis within ``snap_deg`` of one of the
object frame's axes is taken as that axis: a door's hinge runs along its frame's z, and the ~1 deg tilt of
the fit is tracking noise that would lift the free edge of a turned door by millimetres.

Generation then keeps a generated object motion on the learned arc (``project``): the GMR path of a door
opening has a centimetre of spread around the hinge circle, and a robot holding a door on its hinge cannot
deviate from that circle without fighting the hinge.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from tai_drake.poses import invert, wrap_angle


@dataclass(frozen=True)
class Articulation:
    """A revolute motion: the object's pose turns about ``axis`` (unit, object frame) through ``pivot``."""

    pivot: np.ndarray  # (3,) m, a point on the axis, in the object's frame
    axis: np.ndarray  # (3,) unit vector, object frame
    residual: float  # m, RMS of the fixed-point fit over the demonstrations
    angle_range: tuple[float, float]  # rad, the demonstrated final angles (min, max)

    @staticmethod
    def fit(object_paths: Sequence[np.ndarray], *, min_rotation_deg: float = 15.0, max_residual: float = 0.015,
            min_axis_agreement: float = 0.95, snap_deg: float = 2.0) -> Articulation | None:
        """``object_paths[i]``: ``(F, 4, 4)`` world poses of the object while it was manipulated."""
        rows, rhs, axes, weights, finals = [], [], [], [], []
        for path in object_paths:
            P = np.asarray(path, float)
            if len(P) < 3:
                return None
            rel = invert(P[0])[None] @ P
            rotvec = Rotation.from_matrix(rel[:, :3, :3]).as_rotvec()
            angle = np.linalg.norm(rotvec, axis=1)
            if angle.max() < np.deg2rad(min_rotation_deg):
                return None  # this demonstration does not turn the object: no evidence of an axis
            turning = angle > np.deg2rad(10.0)  # the axis of a small turn is mostly tracking noise
            axes.append(rotvec[turning] / angle[turning, None])
            weights.append(angle[turning])
            rows.append(rel[:, :3, :3] - np.eye(3)[None])
            rhs.append(-rel[:, :3, 3])
            finals.append(float(angle[-1]))
        A = np.concatenate(rows).reshape(-1, 3)
        b = np.concatenate(rhs).reshape(-1)
        c, *_ = np.linalg.lstsq(A, b, rcond=1e-6)
        residual = float(np.sqrt(np.mean(np.sum((A @ c - b).reshape(-1, 3) ** 2, axis=1))))
        all_axes, w = np.concatenate(axes), np.concatenate(weights)
        ref = all_axes[np.argmax(w)]
        signed = all_axes * np.sign(all_axes @ ref)[:, None]  # an axis and its opposite are one line
        axis = (w[:, None] * signed).sum(0)
        axis /= np.linalg.norm(axis)
        if residual > max_residual or float(np.percentile(signed @ axis, 10)) < min_axis_agreement:
            return None
        # angles are measured about the mean axis: flip the sign convention to the first path's direction
        sign = np.sign(axes[0][-1] @ axis) if len(axes[0]) else 1.0
        axis = axis * sign
        nearest = int(np.argmax(np.abs(axis)))
        if abs(axis[nearest]) > np.cos(np.deg2rad(snap_deg)):  # tracking noise tilts a frame-aligned hinge
            axis = np.sign(axis[nearest]) * np.eye(3)[nearest]
        c = c - axis * (c @ axis)  # the point of the axis nearest the object's origin
        return Articulation(c, axis, residual, (float(min(finals)), float(max(finals))))

    # ----------------------------------------------------------------------------- on the arc

    def pose_at(self, X_start: np.ndarray, angle: float) -> np.ndarray:
        """The object's world pose after turning by ``angle`` (rad) from ``X_start`` about the axis."""
        R = Rotation.from_rotvec(self.axis * angle).as_matrix()
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = self.pivot - R @ self.pivot
        return np.asarray(X_start, float) @ T

    def angle_of(self, X_start: np.ndarray, X: np.ndarray) -> float:
        """The turn about the axis that brings ``X_start`` closest in orientation to ``X`` (rad)."""
        rel = invert(np.asarray(X_start, float)) @ np.asarray(X, float)
        # the twist of the relative rotation about the axis (swing-twist decomposition)
        q = Rotation.from_matrix(rel[:3, :3]).as_quat()  # x, y, z, w
        return float(wrap_angle(2.0 * np.arctan2(float(q[:3] @ self.axis), q[3])))

    def project(self, X_start: np.ndarray, X: np.ndarray) -> np.ndarray:
        """The pose on the arc from ``X_start`` nearest ``X`` in its turning angle."""
        return self.pose_at(X_start, self.angle_of(X_start, X))

    def project_path(self, X_start: np.ndarray, path: np.ndarray) -> np.ndarray:
        return np.stack([self.project(X_start, X) for X in np.asarray(path, float)])

    def arc_error(self, X_start: np.ndarray, X: np.ndarray) -> float:
        """How far ``X`` moved its pivot from where the arc keeps it (m)."""
        p_start = np.asarray(X_start, float) @ np.append(self.pivot, 1.0)
        p_now = np.asarray(X, float) @ np.append(self.pivot, 1.0)
        return float(np.linalg.norm(p_now[:3] - p_start[:3]))

    # ----------------------------------------------------------------------------- storage

    def to_dict(self) -> dict[str, Any]:
        return {"pivot": self.pivot.tolist(), "axis": self.axis.tolist(), "residual": self.residual,
                "angle_range": list(self.angle_range)}

    @staticmethod
    def from_dict(d: Mapping[str, Any] | None) -> Articulation | None:
        if d is None:
            return None
        return Articulation(np.asarray(d["pivot"], float), np.asarray(d["axis"], float), float(d["residual"]),
                            (float(d["angle_range"][0]), float(d["angle_range"][1])))
