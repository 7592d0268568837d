"""PR2 parallel-gripper grasp candidates from an object's primitive geometry, and the human-to-robot grasp map.

The teacher's hand is not a PR2 gripper: a palm over a box is a grasp the robot can only imitate by choosing
one of its own grasps of the same part from (nearly) the same side. The candidates are enumerated from the
object's collision primitives (``world.shapes.object_primitives``), so a new object model needs no grasp
annotation:

- box primitive: for each face whose outward normal ``n`` does not point into the support (``n_z >= -0.5`` in the
  object frame: no approaches from below), approach along ``-n`` (tool x = -n); fingers close along one of the
  two face-parallel box axes whose extent is at most ``max_opening`` (tool y = +-that axis, both finger
  orientations); the tool point sits on the primitive's centre line at a few depths behind the face (each
  keeping the palm outside the part), and for long parts also at a few positions along the third axis.
- cylinder primitive (diameter <= ``max_opening``): side grasps toward the axis at ``cylinder_angles`` discrete
  angles (closing across the diameter) and, for the upper cap, grasps along the axis.
- every candidate is checked against the gripper's own collision boxes (read from the PR2 model, hand open):
  no gripper box may overlap any primitive of the object (other parts of it included) nor dip below the
  object's support plane (``z = 0`` of the object frame), with ``clearance`` of margin.

Frames: ``X_OG`` is the PR2 tool frame (x = approach, fingers close along y) in the object's body frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box
from pydrake.math import RigidTransform, RotationMatrix

from tai_drake.poses import rotation_distance
from tai_drake.world.shapes import Primitive, object_primitives

#: Pose distance scale: 0.1 m of position weigh as much as 1 rad of rotation (~1.7 mm per degree).
ROTATION_WEIGHT = 0.1


@dataclass(frozen=True)
class GraspCandidate:
    """One robot grasp: tool frame in the object frame, the primitive it holds, approach axis, finger gap."""

    X_OG: RigidTransform
    primitive: int
    approach: np.ndarray  # unit vector in the object frame (= tool x)
    width: float  # extent of the part between the pads (m)

    def matrix(self) -> np.ndarray:
        return self.X_OG.GetAsMatrix4()


@dataclass(frozen=True)
class GripperBox:
    """One collision box of the open PR2 gripper in the tool frame."""

    size: np.ndarray
    X_TB: RigidTransform


@dataclass(frozen=True)
class HandModel:
    """How a tracked human hand frame H corresponds to a PR2 tool frame G: ``X_HG`` (fixed).

    Convention of the hand frame (what the demonstration format records): origin at the palm centre, z = palm
    normal pointing out of the palm toward what is grasped, x = along the fingers (the direction they wrap
    around a part, i.e. the closing direction of a palm-over grasp), y = z x x. The matching tool frame
    approaches along the palm normal (tool x = hand z), closes along the fingers (tool y = hand x) and sits
    ``grip_depth`` in front of the palm, where a part held under the palm is.
    """

    grip_depth: float = 0.04

    def X_HG(self) -> RigidTransform:
        R = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # columns: tool x, y, z in H
        return RigidTransform(RotationMatrix(R), [0.0, 0.0, self.grip_depth])


def gripper_boxes(world, side: str | None = None) -> list[GripperBox]:
    """The gripper's collision boxes in its tool frame, with the fingers as the world's nominal q sets them."""
    side = side or world.arm
    plant = world.plant
    q_saved = world.robot_positions()
    world.set_robot_positions(world.q_nominal)
    try:
        X_WT = world.tool_frames[side].CalcPoseInWorld(world.plant_context)
        inspector = world.scene_graph.model_inspector()
        out: list[GripperBox] = []
        for body in world.gripper_bodies[side]:
            X_WB = plant.EvalBodyPoseInWorld(world.plant_context, body)
            for gid in plant.GetCollisionGeometriesForBody(body):
                shape = inspector.GetShape(gid)
                if not isinstance(shape, Box):
                    continue
                X_TG = X_WT.inverse() @ X_WB @ inspector.GetPoseInFrame(gid)
                out.append(GripperBox(np.array([shape.width(), shape.depth(), shape.height()]), X_TG))
        return out
    finally:
        world.set_robot_positions(q_saved)


# ---------------------------------------------------------------------------------------------- geometry


def _box_of(prim: Primitive) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, rotation and half extents of a primitive's bounding box (cylinders: their tight box)."""
    if prim.kind == "box":
        h = 0.5 * np.asarray(prim.size, float)
    elif prim.kind == "sphere":
        h = np.full(3, prim.size[0])
    else:
        h = np.array([prim.size[0], prim.size[1], 0.5 * prim.size[2]])
    return prim.X_BG.translation(), prim.X_BG.rotation().matrix(), h


def boxes_overlap(c_a, R_a, h_a, c_b, R_b, h_b, margin: float = 0.0) -> bool:
    """Separating-axis test of two oriented boxes (centres, rotations, half extents), each grown by ``margin``."""
    h_a = np.asarray(h_a) + margin
    h_b = np.asarray(h_b) + margin
    d = np.asarray(c_b) - np.asarray(c_a)
    if d @ d > (np.linalg.norm(h_a) + np.linalg.norm(h_b)) ** 2:  # bounding spheres apart: cheap reject
        return False
    axes = [R_a[:, i] for i in range(3)] + [R_b[:, i] for i in range(3)]
    for i in range(3):
        for j in range(3):
            c = np.cross(R_a[:, i], R_b[:, j])
            if np.linalg.norm(c) > 1e-9:
                axes.append(c / np.linalg.norm(c))
    for u in axes:
        ra = np.sum(h_a * np.abs(R_a.T @ u))
        rb = np.sum(h_b * np.abs(R_b.T @ u))
        if abs(d @ u) > ra + rb:
            return False
    return True


def gripper_collides(X_OG: RigidTransform, prims: Sequence[Primitive], boxes: Sequence[GripperBox],
                     clearance: float = 1e-3, support_z: float | None = 0.0) -> bool:
    """Does the open gripper at ``X_OG`` overlap any primitive, or reach below the support plane?"""
    for gb in boxes:
        X_OB = X_OG @ gb.X_TB
        c, R, h = X_OB.translation(), X_OB.rotation().matrix(), 0.5 * gb.size
        if support_z is not None:
            lowest = c[2] - np.sum(h * np.abs(R[2, :]))
            if lowest < support_z + clearance:
                return True
        for prim in prims:
            cp, Rp, hp = _box_of(prim)
            if boxes_overlap(c, R, h, cp, Rp, hp, margin=0.5 * clearance):
                return True
    return False


def _frame(x: np.ndarray, y: np.ndarray) -> RotationMatrix:
    x = x / np.linalg.norm(x)
    y = y - (y @ x) * x
    y = y / np.linalg.norm(y)
    return RotationMatrix(np.column_stack([x, y, np.cross(x, y)]))


# ---------------------------------------------------------------------------------------------- candidates


@dataclass(frozen=True)
class GraspConfig:
    """Discretisation of the candidate set (documented defaults)."""

    max_opening: float = 0.08  # widest part (m) the pads close on: 9 cm travel minus 5 mm margin per side
    depths: tuple[float, ...] = (0.02, 0.035)  # tool point behind the face (m), capped at the part's half depth
    palm_clearance: float = 0.054  # tool point to the palm's front face (PR2 model): deeper would bury the palm
    long_part: float = 0.12  # parts longer than this along the third axis also get off-centre grasps ...
    long_offset_margin: float = 0.04  # ... this far in from each end
    cylinder_angles: int = 8
    clearance: float = 1e-3
    down_normal: float = -0.5  # faces with outward normal z below this face the support: never approached


def grasp_candidates(world, object_name: str, *, max_opening: float = 0.08,
                     config: GraspConfig | None = None, side: str | None = None) -> list[GraspCandidate]:
    """All collision-free parallel grasps of the object's primitives (see the module docstring)."""
    cfg = config or GraspConfig(max_opening=max_opening)
    if config is not None and max_opening != cfg.max_opening:
        cfg = GraspConfig(**{**cfg.__dict__, "max_opening": max_opening})
    prims = object_primitives(world, object_name)
    boxes = gripper_boxes(world, side)
    out: list[GraspCandidate] = []
    for index, prim in enumerate(prims):
        for X_OG, approach, width in _primitive_grasps(prim, cfg):
            if not gripper_collides(X_OG, prims, boxes, cfg.clearance):
                out.append(GraspCandidate(X_OG, index, approach, width))
    return out


def _depths(extent: float, cfg: GraspConfig) -> list[float]:
    half = 0.5 * extent
    ds = sorted({round(min(d, half, cfg.palm_clearance - cfg.clearance), 4) for d in cfg.depths})
    return [d for d in ds if d > 0.0]


def _primitive_grasps(prim: Primitive, cfg: GraspConfig):
    c, R, h = _box_of(prim)
    tol = 1e-6
    if prim.kind == "box":
        size = 2.0 * h
        for k in range(3):  # face normal axis
            for s in (1.0, -1.0):
                n = s * R[:, k]
                if n[2] < cfg.down_normal:
                    continue
                face = c + n * h[k]
                for j in range(3):  # closing axis
                    if j == k or size[j] > cfg.max_opening + tol:
                        continue
                    m = 3 - j - k  # third axis: along the pads' length
                    along = [0.0]
                    if size[m] > cfg.long_part:
                        off = h[m] - cfg.long_offset_margin
                        along = [0.0, off, -off]
                    for depth in _depths(size[k], cfg):
                        for a in along:
                            p = face - n * depth + a * R[:, m]
                            for sigma in (1.0, -1.0):
                                X = RigidTransform(_frame(-n, sigma * R[:, j]), p)
                                yield X, -n.copy(), float(size[j])
    elif prim.kind in ("cylinder", "capsule"):
        r, length = float(h[0]), 2.0 * float(h[2])
        if 2.0 * r > cfg.max_opening + tol:
            return
        axis = R[:, 2]
        for i in range(cfg.cylinder_angles):
            phi = 2.0 * np.pi * i / cfg.cylinder_angles
            n = np.cos(phi) * R[:, 0] + np.sin(phi) * R[:, 1]
            if n[2] < cfg.down_normal:
                continue
            for depth in _depths(2.0 * r, cfg):
                p = c + n * (r - depth)
                for sigma in (1.0, -1.0):
                    yield RigidTransform(_frame(-n, sigma * np.cross(axis, n)), p), -n, 2.0 * r
        n = axis if axis[2] >= 0 else -axis  # the upper cap
        for depth in _depths(length, cfg):
            for i in range(cfg.cylinder_angles // 2):
                phi = np.pi * i / (cfg.cylinder_angles // 2)
                y = np.cos(phi) * R[:, 0] + np.sin(phi) * R[:, 1]
                yield RigidTransform(_frame(-n, y), c + n * (0.5 * length - depth)), -n, 2.0 * r


# ---------------------------------------------------------------------------------------------- human map


def grasp_distance(X_a: np.ndarray, X_b: np.ndarray, rotation_weight: float = ROTATION_WEIGHT) -> np.ndarray:
    """Pose distance ``|p_a - p_b| + rotation_weight * angle(R_a^T R_b)`` (m), broadcast over stacks."""
    X_a, X_b = np.asarray(X_a, float), np.asarray(X_b, float)
    dp = np.linalg.norm(X_a[..., :3, 3] - X_b[..., :3, 3], axis=-1)
    return dp + rotation_weight * rotation_distance(X_a[..., :3, :3], X_b[..., :3, :3])


def human_to_tool(X_OH: RigidTransform | np.ndarray, hand: HandModel | None = None) -> np.ndarray:
    """The PR2 tool pose (4x4, object frame) that corresponds to a human hand pose ``X_OH``."""
    T = X_OH.GetAsMatrix4() if isinstance(X_OH, RigidTransform) else np.asarray(X_OH, float)
    return T @ (hand or HandModel()).X_HG().GetAsMatrix4()


def rank_grasps(candidates: Sequence[GraspCandidate], X_OH_human: RigidTransform | np.ndarray, *,
                hand: HandModel | None = None, rotation_weight: float = ROTATION_WEIGHT
                ) -> tuple[np.ndarray, np.ndarray]:
    """Candidate indices sorted by ``grasp_distance`` to the mapped human grasp, and those distances."""
    if not candidates:
        return np.zeros(0, int), np.zeros(0)
    target = human_to_tool(X_OH_human, hand)
    d = grasp_distance(np.stack([c.matrix() for c in candidates]), target[None], rotation_weight)
    order = np.argsort(d, kind="stable")
    return order, d[order]


def nearest_grasp(candidates: Sequence[GraspCandidate], X_OH_human: RigidTransform | np.ndarray, *,
                  hand: HandModel | None = None, rotation_weight: float = ROTATION_WEIGHT) -> int:
    """Index of the candidate closest (``grasp_distance``) to the human hand pose mapped by ``hand``."""
    order, _ = rank_grasps(candidates, X_OH_human, hand=hand, rotation_weight=rotation_weight)
    if len(order) == 0:
        raise ValueError("no grasp candidates")
    return int(order[0])


__all__ = [
    "GraspCandidate", "GraspConfig", "HandModel", "GripperBox", "grasp_candidates", "nearest_grasp",
    "rank_grasps", "human_to_tool", "grasp_distance", "gripper_boxes", "gripper_collides", "boxes_overlap",
    "ROTATION_WEIGHT",
]
