"""How an adapted action relates to the demonstration and to the reachable ring (for tests and benchmarks)."""

from __future__ import annotations

import numpy as np

from tai_drake.learning.adaptation.config import (
    RingModel,
    SegmentedActionLike,
)
from tai_drake.learning.adaptation.graph import human_grasp, interp_poses
from tai_drake.learning.adaptation.results import AdaptedAction
from tai_drake.learning.grasps import HandModel
from tai_drake.learning.trajectory import PHASES, PhaseTrajectory
from tai_drake.poses import (
    invert,
    wrap_angle,
)


def adapted_follow_error(action: SegmentedActionLike, adapted: AdaptedAction, *,
                         hand: HandModel | None = None) -> dict[str, np.ndarray]:
    """Per phase: distance (m) of each adapted gripper node from the mapped human hand at that time."""
    X_OH = human_grasp(action)
    out = {}
    for name in PHASES:
        ph = action.phases[name]
        traj = adapted.phases[name]
        H = interp_poses(ph.times, ph.hand, traj.times)
        if name == "release":
            rel = action.phases["release"]
            X_OH_r = invert(np.asarray(rel.object[0])) @ np.asarray(rel.hand[0])
            target = H @ (invert(X_OH_r) @ adapted.X_OG)
        else:
            target = H @ (invert(X_OH) @ adapted.X_OG)
        out[name] = np.linalg.norm(traj.positions - target[:, :3, 3], axis=1)
    return out


def ring_values(traj: PhaseTrajectory, torso: float, ring: RingModel | None = None) -> dict[str, np.ndarray]:
    """Per node: horizontal shoulder distance, bearing, height above the shoulder, approach heading vs base."""
    ring = ring or RingModel()
    b = traj.base
    c, s = np.cos(b[:, 2]), np.sin(b[:, 2])
    e = traj.positions[:, :2] - b[:, :2]
    dx = c * e[:, 0] + s * e[:, 1] - ring.shoulder_xy[0]
    dy = -s * e[:, 0] + c * e[:, 1] - ring.shoulder_xy[1]
    a = traj.gripper[:, :3, 0]
    head = wrap_angle(np.arctan2(a[:, 1], a[:, 0]) - b[:, 2])
    return {"r": np.hypot(dx, dy), "bearing": np.arctan2(dy, dx),
            "dz": traj.positions[:, 2] - ring.shoulder_z0 - torso, "heading": np.asarray(head),
            "horizontal": np.linalg.norm(a[:, :2], axis=1)}
