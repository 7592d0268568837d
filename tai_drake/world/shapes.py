"""The primitive collision shapes of a task object, in its body frame.

Grasp generation and support checks need an object's geometry, not just its pose; Drake's SceneGraph
inspector has it, so we read it from there instead of duplicating sizes in code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, Capsule, Cylinder, Sphere
from pydrake.math import RigidTransform


@dataclass(frozen=True)
class Primitive:
    """A box (``size`` = full extents), cylinder/capsule (``size`` = radius, radius, length) or sphere."""

    kind: str
    size: np.ndarray
    X_BG: RigidTransform

    def corners(self) -> np.ndarray:
        """Corners of the shape's bounding box in the body frame, ``(8, 3)``."""
        h = 0.5 * self.size if self.kind == "box" else np.array(
            [self.size[0], self.size[1], 0.5 * self.size[2]] if self.kind != "sphere" else self.size)
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        local = signs * h
        return (self.X_BG.rotation().matrix() @ local.T).T + self.X_BG.translation()


def _primitive(shape, X_BG: RigidTransform) -> Primitive | None:
    if isinstance(shape, Box):
        return Primitive("box", np.array([shape.width(), shape.depth(), shape.height()]), X_BG)
    if isinstance(shape, Cylinder):
        r = shape.radius()
        return Primitive("cylinder", np.array([r, r, shape.length()]), X_BG)
    if isinstance(shape, Capsule):
        r = shape.radius()
        return Primitive("capsule", np.array([r, r, shape.length() + 2 * r]), X_BG)
    if isinstance(shape, Sphere):
        r = shape.radius()
        return Primitive("sphere", np.array([r, r, r]), X_BG)
    return None


def object_primitives(world, name: str) -> list[Primitive]:
    """Collision primitives of a task object of a ``PlanningWorld``, posed in the object's body frame."""
    plant = world.plant
    inspector = world.scene_graph.model_inspector()
    body = world.models.object_bodies[name]
    out: list[Primitive] = []
    for gid in plant.GetCollisionGeometriesForBody(body):
        prim = _primitive(inspector.GetShape(gid), inspector.GetPoseInFrame(gid))
        if prim is not None:
            out.append(prim)
    return out


def geometry_bounds_in_body(world, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds of an object's collision primitives in its body frame (min, max corners)."""
    corners = np.vstack([p.corners() for p in object_primitives(world, name)])
    return corners.min(axis=0), corners.max(axis=0)


def shape_points(shape, X_WG: RigidTransform) -> np.ndarray:
    """Points whose convex hull contains a shape posed at ``X_WG``: its bounding box corners for a primitive,
    its convex hull's vertices for a mesh (``(K, 3)``, world frame)."""
    prim = _primitive(shape, RigidTransform())
    if prim is not None:
        local = prim.corners()
    elif hasattr(shape, "GetConvexHull"):
        local = np.asarray(shape.GetConvexHull().vertices(), float).reshape(-1, 3)
    else:
        raise ValueError(f"no bounds for a {type(shape).__name__} shape")
    return (X_WG.rotation().matrix() @ local.T).T + X_WG.translation()
