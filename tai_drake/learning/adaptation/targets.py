"""Per node targets of one grasp's program: the mapped human gripper pose, its fixed orientation, ring bands,
the base nominal.

The gripper ORIENTATION is not a variable: it is fixed per node to the mapped human orientation
(``R_WH_i R_HG``), blended toward the grasp (reach) or release (release phase) orientation where the node
checks demand it. Fixed orientations keep the heading constraint linear and the program small. Release nodes
turn at most ``max_turn`` from the release orientation (the teacher's hand turns as it lets go; the gripper
retreats without copying that). Free nodes within 0.2 m of the grasp / release pose start blended toward its
orientation and approach line by their proximity (``_APPROACH_BLEND``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from tai_drake.learning.adaptation.config import (
    HEADING_MIN_HORIZONTAL,
    RING,
    AdaptationConfig,
    RingModel,
)
from tai_drake.learning.adaptation.graph import Nodes
from tai_drake.learning.adaptation.scene import Footprint
from tai_drake.poses import (
    invert,
    min_jerk,
    rotation_distance,
    slerp_matrices,
    wrap_angle,
)


@dataclass(frozen=True, eq=False)
class Targets:
    """Per node: gripper target pose, which nodes are fixed, orientation, ring bands and the base nominal."""

    gripper: np.ndarray  # (N, 4, 4) position target + the (fixed) orientation used
    fixed: np.ndarray  # (N,) bool: position fixed (grasp, manipulation, release start)
    r_min: np.ndarray
    r_max: np.ndarray
    base_nom: np.ndarray  # (N, 3)
    heading: np.ndarray  # (N,) gripper approach heading (unwrapped near base_nom yaw), nan = unconstrained
    X_HG_reach: np.ndarray
    X_HG_release: np.ndarray
    torso_floor: float = 0.0
    cuts: tuple[tuple[int, np.ndarray, float], ...] = ()
    ready_start: tuple[np.ndarray, float] | None = None  # ready tool (x, y) in the base frame, z above the torso
    footprints: tuple[Footprint, ...] = ()
    torso_xy: np.ndarray | None = None  # (N, 2) the teacher's torso
    base_ik: np.ndarray | None = None  # (N, 3) IK-verified base poses of repaired nodes (nan elsewhere)
    grip_ik: np.ndarray | None = None  # (N, 3) the gripper positions those solutions reach
    torso_fixed: float | None = None  # the torso the repairs were verified at

    def repaired(self) -> np.ndarray:
        """(N,) bool: nodes whose base comes from a verified IK solution (the ring model does not bind there)."""
        if self.base_ik is None:
            return np.zeros(len(self.fixed), bool)
        return np.all(np.isfinite(self.base_ik), axis=1)


@dataclass
class Tightening:
    """What the node checks have taught one grasp's program so far (mutable, per grasp, across rounds)."""

    blend: np.ndarray  # (N,) orientation (and approach-line) blend toward the grasp / release pose, 0..1
    dr_min: np.ndarray  # (N,) m added to r_min
    dr_max: np.ndarray  # (N,) m taken off r_max
    torso_floor: float = 0.0  # lower bound of the torso
    cuts: list[tuple[int, np.ndarray, float]] = field(default_factory=list)  # node, u, bound: u . b_xy <= bound
    base_ik: np.ndarray | None = None  # (N, 3) base of a collision-free IK solution found by ``repair_nodes`` (nan: none)
    grip_ik: np.ndarray | None = None  # (N, 3) the gripper position it was solved for
    rot_ik: np.ndarray | None = None  # (N, 3, 3) a deviated free node's tool orientation (nan: as targeted)
    q_hint: dict[tuple[str, int], np.ndarray] = field(default_factory=dict)  # (phase, index) -> that solution's q
    torso_fixed: float | None = None  # the torso the repairs were solved at (held from then on)

    @staticmethod
    def zero(n: int) -> Tightening:
        return Tightening(np.zeros(n), np.zeros(n), np.zeros(n), base_ik=np.full((n, 3), np.nan),
                           grip_ik=np.full((n, 3), np.nan), rot_ik=np.full((n, 3, 3), np.nan))


_APPROACH_ZONE = 0.2  # m around the grasp / release pose where the approach line may replace the human path
# free nodes within _APPROACH_ZONE of the grasp / release pose start blended toward its orientation and approach
# line by a quintic of their proximity (1 at the pose): fingers come in and leave along the approach axis
# instead of sweeping sideways into the object (the tightening blend only adds to this)
_APPROACH_BLEND = True
_HEADING_NOMINAL = True  # base nominal behind the gripper where the teacher faced away (behind_the_gripper)
_SHAPE_PATHS = False  # reach/release targets from _robot_path_targets (ready start, approach line)
_READY_START = True  # with _SHAPE_PATHS: the reach starts at the robot's ready tool pose
_READY_BLEND = 0.5  # share of the reach over which the ready pose blends into the mapped human path
_APPROACH_LENGTH = 0.10  # m: the reach ends / the release starts straight along the tool x axis ...
_APPROACH_SHARE = 0.3  # ... over this share of the phase (pre-grasp reached at 1 - share)


def _toward_line(p: np.ndarray, g: np.ndarray, a: np.ndarray, beta: float) -> np.ndarray:
    """``p`` moved a share ``beta`` toward the approach line through ``g`` (along ``a``), on its outer side."""
    if np.linalg.norm(p - g) > _APPROACH_ZONE:  # far from the grasp the human's path stays
        return p
    s = min(float(a @ (p - g)), 0.0)
    return p + beta * (g + s * a - p)


def _pose_blend(A: np.ndarray, B: np.ndarray, w: float) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = (1.0 - w) * A[:3, 3] + w * B[:3, 3]
    out[:3, :3] = slerp_matrices(A[:3, :3], B[:3, :3], float(w))
    return out


def _planar(b: np.ndarray) -> np.ndarray:
    c, s = np.cos(b[2]), np.sin(b[2])
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = b[:2]
    return T


def _robot_path_targets(G_human: np.ndarray, u: np.ndarray, G_end: np.ndarray,
                        ready: np.ndarray | None) -> np.ndarray:
    """Reach targets a robot can use (``u`` = reach time share 0..1; release: pass the nodes reversed).

    The human's hand starts wherever it hung (mapped: ~160 deg from the robot's ready tool orientation) and
    sweeps in sideways; copying that makes the learned reach start far from where the planner's robot starts
    (the ready arm, ``ready`` = per node ready tool pose at the nominal base) and brush the object. So:

    - ``u`` in [0, _READY_BLEND]: the ready pose blends (quintic) into the mapped human pose;
    - ``u`` in [1 - 2 _APPROACH_SHARE, 1 - _APPROACH_SHARE]: the human pose blends into the pre-grasp pose,
      ``_APPROACH_LENGTH`` back along the grasp's tool x axis, with the grasp orientation;
    - ``u`` in [1 - _APPROACH_SHARE, 1]: straight along the tool x axis from the pre-grasp to the grasp.
    """
    out = G_human.copy()
    pre = G_end.copy()
    pre[:3, 3] = G_end[:3, 3] - _APPROACH_LENGTH * G_end[:3, 0]
    a = _APPROACH_SHARE
    for i, ui in enumerate(u):
        T = G_human[i]
        if ready is not None and _READY_START:
            T = _pose_blend(ready[i], T, float(min_jerk(ui / _READY_BLEND)))
        if ui >= 1.0 - a:
            w = float(min_jerk((ui - (1.0 - a)) / a))
            T = pre.copy()
            T[:3, 3] = (1.0 - w) * pre[:3, 3] + w * G_end[:3, 3]
        else:
            T = _pose_blend(T, pre, float(min_jerk((ui - (1.0 - 2.0 * a)) / a)))
        out[i] = T
    return out


def _base_nominal(nodes: Nodes, G: np.ndarray, ring: RingModel, man: np.ndarray) -> np.ndarray:
    """The teacher's torso moved by one constant offset (torso frame) so that on average over the manipulate
    phase the gripper sits at the nominal reach straight ahead of the shoulder."""
    N = len(nodes.times)
    _, _, r_nom = ring.bands(G[:, :3, 0])
    c, s = np.cos(nodes.torso_yaw), np.sin(nodes.torso_yaw)
    d = G[:, :2, 3] - nodes.torso_xy
    g_T = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)  # gripper in torso frame
    g_nom = np.stack([ring.shoulder_xy[0] + r_nom, np.full(N, ring.shoulder_xy[1])], axis=1)
    delta = np.mean(g_T[man] - g_nom[man], axis=0)
    base_xy = nodes.torso_xy + np.stack([c * delta[0] - s * delta[1], s * delta[0] + c * delta[1]], axis=1)
    return np.column_stack([base_xy, nodes.torso_yaw])


def behind_the_gripper(base_nom: np.ndarray, G: np.ndarray, head: np.ndarray, ring: RingModel,
                       ease: float = np.deg2rad(20.0)) -> np.ndarray:
    """Base nominals where the teacher faced away from the tool's approach, moved behind the gripper.

    A teacher may carry a box by its end and turn to walk on (Task 2: facing the table, the box still held
    out toward the cabinet): the torso-based nominal then faces up to 90 deg off the approach, beyond the
    ``heading_max`` the robot's arm allows, and the program starts on the wrong side of the table with no way
    round it (the footprint rows keep the side the base is on). Where the heading gap passes
    ``heading_max - ease`` the nominal blends (quintic, over ``ease``) into the base that has the gripper at
    the nominal reach straight ahead of the shoulder, facing the approach.
    """
    gap = np.abs(wrap_angle(base_nom[:, 2] - head))
    w = np.where(np.isfinite(head), min_jerk((np.nan_to_num(gap) - (ring.heading_max - ease)) / ease), 0.0)
    if not np.any(w > 0.0):
        return base_nom
    _, _, r_nom = ring.bands(G[:, :3, 0])
    yaw = np.nan_to_num(head)
    c, s = np.cos(yaw), np.sin(yaw)
    ax, ay = ring.shoulder_xy[0] + r_nom, ring.shoulder_xy[1]
    behind = np.column_stack([G[:, 0, 3] - (c * ax - s * ay), G[:, 1, 3] - (s * ax + c * ay), yaw])
    out = base_nom.copy()
    out[:, :2] = (1.0 - w[:, None]) * base_nom[:, :2] + w[:, None] * behind[:, :2]
    out[:, 2] = base_nom[:, 2] + w * wrap_angle(yaw - base_nom[:, 2])
    return out


def build_targets(nodes: Nodes, X_OG: np.ndarray, cfg: AdaptationConfig, tight: Tightening,
             ready_B: np.ndarray | None = None, footprints: Sequence[Footprint] = ()) -> Targets:
    sl = nodes.phase_slices
    i_grasp = sl["reach"].stop - 1
    i_release = sl["release"].start
    # the human's grasp offsets at grasp and at release (the hand may shift on the object meanwhile)
    X_OH_grasp = invert(nodes.object[i_grasp]) @ nodes.hand[i_grasp]
    X_OH_release = invert(nodes.object[i_release]) @ nodes.hand[i_release]
    X_HG_reach = invert(X_OH_grasp) @ X_OG
    X_HG_release = invert(X_OH_release) @ X_OG
    N = len(nodes.times)
    G = np.empty((N, 4, 4))
    fixed = np.zeros(N, bool)
    G_grasp = nodes.object[i_grasp] @ X_OG
    G_release = nodes.object[i_release] @ X_OG
    for i in range(N):
        if i <= i_grasp:
            G[i] = nodes.hand[i] @ X_HG_reach
        elif i >= i_release:
            G[i] = nodes.hand[i] @ X_HG_release
        if i_grasp <= i <= i_release:
            G[i] = nodes.object[i] @ X_OG
            fixed[i] = True
    ring = RING
    man = np.arange(sl["manipulate"].start, sl["manipulate"].stop)
    base_nom = _base_nominal(nodes, G, ring, man)
    ready = None if ready_B is None else np.stack([_planar(b) @ ready_B for b in base_nom])
    t = nodes.times
    reach = np.arange(0, i_grasp + 1)
    rel = np.arange(i_release, N)[::-1]  # the release is a reach backwards in time
    for idx, G_end in ((reach, G_grasp), (rel, G_release)) if _SHAPE_PATHS else ():
        u = (t[idx] - t[idx[0]]) / max(t[idx[-1]] - t[idx[0]], 1e-9)
        r = None if ready is None or idx is rel else ready[idx]
        G[idx] = _robot_path_targets(G[idx], u, G_end, r)
    side_grasp = bool(np.linalg.norm(G_grasp[:2, 0]) >= HEADING_MIN_HORIZONTAL)
    for i in np.flatnonzero(~fixed):
        limit = (cfg.max_turn_reach if side_grasp else None) if i <= i_grasp else cfg.max_turn
        if limit is None:
            continue
        R_end = (G_grasp if i <= i_grasp else G_release)[:3, :3]
        turn = float(rotation_distance(R_end, G[i, :3, :3]))
        if turn > limit:
            G[i, :3, :3] = slerp_matrices(R_end, G[i, :3, :3], limit / turn)
    for i in range(N):
        beta = float(np.clip(tight.blend[i], 0.0, 1.0))
        X_G = G_grasp if i <= i_grasp else G_release
        if _APPROACH_BLEND and not fixed[i]:  # near the grasp / release the gripper keeps to its approach line
            near = 1.0 - float(np.linalg.norm(G[i, :3, 3] - X_G[:3, 3])) / _APPROACH_ZONE
            beta = max(beta, float(min_jerk(near)))
        if beta > 0.0 and not fixed[i]:
            G[i, :3, :3] = slerp_matrices(G[i, :3, :3], X_G[:3, :3], beta)
            G[i, :3, 3] = _toward_line(G[i, :3, 3], X_G[:3, 3], X_G[:3, 0], beta)
    if tight.rot_ik is not None:  # deviated free nodes keep the orientation their repair reached
        dev = np.flatnonzero(np.all(np.isfinite(tight.rot_ik), axis=(1, 2)) & ~fixed)
        G[dev, :3, :3] = tight.rot_ik[dev]
    approach = G[:, :3, 0]
    r_min, r_max, _ = ring.bands(approach)
    r_min = r_min + tight.dr_min
    r_max = np.maximum(r_max - tight.dr_max, r_min + 0.02)
    horiz = np.linalg.norm(approach[:, :2], axis=1)
    head = np.arctan2(approach[:, 1], approach[:, 0])
    head = nodes.torso_yaw + wrap_angle(head - nodes.torso_yaw)
    head = np.where(horiz >= HEADING_MIN_HORIZONTAL, head, np.nan)
    if _HEADING_NOMINAL:
        base_nom = behind_the_gripper(base_nom, G, head, ring)
    ready_start = None
    if ready_B is not None and _READY_START and _SHAPE_PATHS:
        torso = 0.15 if cfg.torso_nominal is None else float(cfg.torso_nominal)  # ready_B was taken at this lift
        ready_start = (ready_B[:2, 3].copy(), float(ready_B[2, 3]) - torso)
    return Targets(G, fixed, r_min, r_max, base_nom, head, X_HG_reach, X_HG_release, tight.torso_floor,
                    tuple(tight.cuts), ready_start, tuple(footprints), nodes.torso_xy,
                    None if tight.base_ik is None else tight.base_ik.copy(),
                    None if tight.grip_ik is None else tight.grip_ik.copy(), tight.torso_fixed)
