"""Human hand poses on objects (how a person, not the robot, grasps), and the frame helper they are built with.

Hand frame (documented in ``scenarios/demos/README.md``): origin at the palm centre, +z out of the palm
(toward what is grasped), +x along the fingers.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from tai_drake.demos.teacher_scene import SceneKnowledge
from tai_drake.demos.teacher_settings import GenerationError

UP = np.array([0.0, 0.0, 1.0])


def frame_with_z(z_axis: np.ndarray, x_hint: np.ndarray, p: np.ndarray) -> np.ndarray:
    """4x4 with the given z axis and x as close as possible to ``x_hint``."""
    z = z_axis / np.linalg.norm(z_axis)
    x = x_hint - np.dot(x_hint, z) * z
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = p
    return T


def _rot(rotvec) -> np.ndarray:
    return Rotation.from_rotvec(rotvec).as_matrix()


def human_grasp(kind: str, name: str, X_WO: np.ndarray, torso_xy: np.ndarray, scene: SceneKnowledge,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A human hand pose ``X_OH`` on the object, and the unit direction the hand backs off along (world).

    top: palm down over the handle (or the top face), fingers pointing away from the person, offsets of
    a few cm and a 10-20 deg twist; side: palm flat on the face turned toward the person; handle: hand
    wrapped round a door handle, palm toward the door.
    """
    lo, hi = scene.bounds[name]
    R_WO = X_WO[:3, :3]
    to_obj = X_WO[:2, 3] - torso_xy
    fwd = np.array([*to_obj / max(np.linalg.norm(to_obj), 1e-9), 0.0])  # world, horizontal, person -> object
    fwd_O = R_WO.T @ fwd
    twist = np.radians(rng.uniform(10.0, 20.0)) * rng.choice([-1.0, 1.0])
    tilt = np.radians(rng.uniform(-6.0, 6.0, 2))
    if kind == "handle":
        X_OHd = scene.handles[name]
        p = X_OHd[:3, 3] + X_OHd[:3, 0] * 0.03 + X_OHd[:3, 2] * rng.uniform(-0.015, 0.015)
        T = frame_with_z(-X_OHd[:3, 0], X_OHd[:3, 1], p)
        T[:3, :3] = T[:3, :3] @ _rot([0.0, 0.0, np.radians(rng.uniform(-8.0, 8.0))]) @ _rot([*tilt, 0.0])
        return T, X_WO[:3, :3] @ X_OHd[:3, 0]
    if kind == "top":
        if name in scene.handles:
            base = scene.handles[name][:3, 3] + np.array([0.0, 0.0, 0.035])
        else:
            base = np.array([0.0, 0.0, hi[2] + 0.025])
        axes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], float)
        x_hint = axes[int(np.argmax(axes @ fwd_O))]
        p = base + np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.006, 0.006), rng.uniform(0.0, 0.01)])
        T = frame_with_z(np.array([0.0, 0.0, -1.0]), x_hint, p)
        T[:3, :3] = _rot([0.0, 0.0, twist]) @ T[:3, :3] @ _rot([*tilt, 0.0])
        return T, UP.copy()
    if kind == "side":
        axes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], float)
        n = axes[int(np.argmax(axes @ -fwd_O))]  # face normal pointing at the person
        k = int(np.argmax(np.abs(n)))
        face = hi[k] if n[k] > 0 else lo[k]
        p = np.zeros(3)
        p[k] = face + np.sign(n[k]) * 0.025
        p[1 - k] = 0.5 * (lo[1 - k] + hi[1 - k]) + rng.uniform(-0.02, 0.02)
        p[2] = lo[2] + (hi[2] - lo[2]) * rng.uniform(0.45, 0.6)
        side = np.cross(UP, n)  # fingers round the left edge (a right hand)
        T = frame_with_z(-n, side, p)
        T[:3, :3] = T[:3, :3] @ _rot([0.0, 0.0, np.radians(rng.uniform(-10.0, 10.0))]) @ _rot(
            [np.radians(rng.uniform(-6, 6)), twist * 0.5, 0.0])
        return T, R_WO @ n
    raise GenerationError(f"unknown human grasp kind {kind!r} (known: top, side, handle)")


