"""Pure functions of tool paths, base paths and tracked results: no world, no IK, no configuration.

The realisation composes these into the motions it tracks: straight approaches and retreats, withdrawals,
placing arcs, bases that follow the hand or back off a hinge, and the acceleration-limited timing.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation, Slerp

from tai_drake.poses import rotation_angle, wrap_angle
from tai_drake.state import BasePose
from tai_drake.world.kinematics import TrackResult


def same_place(X_a: RigidTransform, X_b: RigidTransform, tol: float = 0.005, angle: float = 0.05) -> bool:
    d = np.linalg.norm(X_a.translation() - X_b.translation())
    return bool(d <= tol and rotation_angle((X_a.rotation().inverse() @ X_b.rotation()).matrix()) <= angle)


def accel_limited_times(q: np.ndarray, times: np.ndarray, a_max: np.ndarray, passes: int = 3) -> np.ndarray:
    """Waypoint times stretched so no joint's velocity changes between consecutive pieces by more than
    ``a_max`` x the piece's duration: a forward pass stretches a piece faster than the one before it, a
    backward pass one faster than the one after. The speed limits alone let an arm at its elbow stop triple
    its speed within one piece, and the simulated arm fell behind. Times only grow,
    so every speed limit still holds."""
    dq = np.diff(q, axis=0)
    dt = np.diff(times)
    a = np.where(np.isfinite(a_max) & (a_max > 0), a_max, np.inf)
    finite = np.isfinite(a)
    if not finite.any():
        return np.asarray(times, float)
    dq, a = dq[:, finite], a[finite]
    for _ in range(passes):
        for i, j in [(i, i - 1) for i in range(1, len(dt))] + [(i, i + 1) for i in range(len(dt) - 2, -1, -1)]:
            v_n = dq[j] / dt[j]
            d = np.abs(dq[i])
            # |dq_i / dt_i - v_n| <= a dt_i: the smallest dt_i, on the same heading and on a reversal
            same = np.sign(dq[i]) * np.sign(v_n) >= 0
            u = np.abs(v_n)
            need = np.where(same, -u, u) + np.sqrt(u * u + 4.0 * a * d)
            dt[i] = max(dt[i], float(np.max(need / (2.0 * a))))
    return np.concatenate([[times[0]], times[0] + np.cumsum(dt)])


def joint_steps(qa: np.ndarray, qb: np.ndarray, per_step: float, *, at_least: int = 1) -> int:
    """Waypoints for a joint-space move from ``qa`` to ``qb`` with no joint moving more than ``per_step``
    (rad or m) between two of them, and at least ``at_least``."""
    return max(at_least, int(np.ceil(np.max(np.abs(qb - qa)) / per_step)))


def smoothstep(x):
    """3x^2 - 2x^3 of ``x`` clipped to [0, 1]: starts and ends with zero slope."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def interpolated(X_a: RigidTransform, X_b: RigidTransform, a: float) -> RigidTransform:
    """The pose ``a`` of the way from ``X_a`` to ``X_b`` (straight line, same orientation as ``X_b``)."""
    return RigidTransform(X_b.rotation(), (1.0 - a) * X_a.translation() + a * X_b.translation())


def joined(*parts: TrackResult) -> TrackResult:
    """Consecutive tracked segments as one result (empty segments add nothing)."""
    parts = tuple(p for p in parts if len(p.q))
    return TrackResult(np.vstack([p.q for p in parts]), np.concatenate([p.feasible for p in parts]),
                       [f for p in parts for f in p.failures])


def lifted(X: list[RigidTransform], height: float) -> list[RigidTransform]:
    """The same carry path raised by ``height`` in the middle: smooth ramps over the first and last 30 %."""
    n = len(X)
    s = np.linspace(0.0, 1.0, n)
    bump = height * smoothstep(np.minimum(s, 1.0 - s) / 0.3)  # starts and ends with zero slope
    return [RigidTransform(Xi.rotation(), Xi.translation() + [0.0, 0.0, b]) for Xi, b in zip(X, bump, strict=True)]


def retreat(X_grasp: RigidTransform, dt: float, back: float = 0.12, up: float = 0.08, n: int = 30
             ) -> list[RigidTransform]:
    """Back out along the tool's approach axis, then rise: the release when the learned retreat collides."""
    p0 = X_grasp.translation()
    x = X_grasp.rotation().matrix()[:, 0]
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    w = smoothstep(s)
    a = np.clip(2.0 * w, 0.0, 1.0)
    b = np.clip(2.0 * w - 1.0, 0.0, 1.0)
    return [RigidTransform(X_grasp.rotation(), p0 - back * ai * x + [0.0, 0.0, up * bi]) for ai, bi in zip(a, b, strict=True)]


def placing_path(X_from: RigidTransform, X_to: RigidTransform, dt: float, speed: float = 0.1,
                  arc: float = 0.08) -> list[RigidTransform]:
    """From ``X_from`` to ``X_to`` at about ``speed`` m/s, the orientation turned along the geodesic: up by
    ``arc`` m over the first 30 %, across by 70 %, then straight down onto the place. Coming in sideways at
    the final height dragged a cereal box's bottom edge over the rim of the bowl it was to stand beside."""
    p0, p1 = X_from.translation(), X_to.translation()
    n = max(10, int(np.ceil((np.linalg.norm(p1 - p0) + 2.0 * arc) / (speed * dt))))
    R = Rotation.from_matrix(np.stack([X_from.rotation().matrix(), X_to.rotation().matrix()]))
    slerp = Slerp([0.0, 1.0], R)
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    a = smoothstep(s / 0.7)  # across while up
    rise = arc * np.where(s <= 0.7, smoothstep(s / 0.3), 1.0 - smoothstep((s - 0.7) / 0.3))
    Rs = slerp(a).as_matrix()
    return [RigidTransform(RotationMatrix(Ri), (1 - ai) * p0 + ai * p1 + [0.0, 0.0, ri])
            for Ri, ai, ri in zip(Rs, a, rise, strict=True)]


def withdraw(X_grasp: RigidTransform, back: float, rise: float, step: float = 0.005,
             way_out: np.ndarray | None = None) -> list[RigidTransform]:
    """Up by ``rise``, then straight back ``back`` along the tool's approach (x) axis, or along ``way_out``
    (a unit vector, world frame, the way the hand leaves), orientation held."""
    p0 = X_grasp.translation()
    x = X_grasp.rotation().matrix()[:, 0] if way_out is None else -np.asarray(way_out, float)
    n_up = max(2, int(np.ceil(rise / 0.002)))
    n_back = max(2, int(np.ceil(back / step)))
    s_up = np.linspace(0.0, 1.0, n_up + 1)[1:]
    s_back = np.linspace(0.0, 1.0, n_back + 1)[1:]
    s_back = smoothstep(s_back)
    up = [p0 + [0.0, 0.0, rise * a] for a in s_up]
    out = [p0 + [0.0, 0.0, rise] - back * a * x for a in s_back]
    return [RigidTransform(X_grasp.rotation(), p) for p in up + out]


def behind(base: BasePose, d: float) -> BasePose:
    """``base`` moved ``d`` m back along its own heading."""
    return BasePose(base.x - d * np.cos(base.yaw), base.y - d * np.sin(base.yaw), base.yaw)


def backing_bases(X: list[RigidTransform], here: BasePose) -> list[BasePose]:
    """The base translated with the hand's horizontal motion from ``here`` (heading held): the arm keeps
    its shape where it cannot reach back by itself (a box pulled off a shelf, a hand leaving a far place)."""
    p0 = X[0].translation()
    return [BasePose(here.x + Xi.translation()[0] - p0[0], here.y + Xi.translation()[1] - p0[1], here.yaw)
            for Xi in X]


def heading(X: RigidTransform) -> float:
    """Heading of a tool pose in the floor plane: of its x (approach) axis, or of its y axis if x is vertical."""
    R = X.rotation().matrix()
    axis = R[:, 0] if np.hypot(R[0, 0], R[1, 0]) > 0.3 else R[:, 1]
    return float(np.arctan2(axis[1], axis[0]))


def following_bases(X: list[RigidTransform], start: BasePose) -> list[BasePose]:
    """Base poses that keep the base where it is relative to the hand (in the floor plane) along a path:
    the arm stays folded as at the grasp and the base carries the object -- a porter's walk, for carries
    longer than the learned base motion re-anchored to the robot's own start reaches."""
    if not X:
        return []
    h0 = heading(X[0])
    p0 = X[0].translation()
    c, s = np.cos(-h0), np.sin(-h0)
    dx, dy = start.x - p0[0], start.y - p0[1]
    off = np.array([c * dx - s * dy, s * dx + c * dy])  # base position in the hand's planar frame
    dyaw = wrap_angle(start.yaw - h0)
    out = []
    for Xi in X:
        h = heading(Xi)
        p = Xi.translation()
        ch, sh = np.cos(h), np.sin(h)
        out.append(BasePose(p[0] + ch * off[0] - sh * off[1], p[1] + sh * off[0] + ch * off[1],
                            float(wrap_angle(h + dyaw))))
    return out


def reanchored_bases(base: np.ndarray, start: BasePose) -> list[BasePose]:
    """A learned base path (x, y, yaw rows; first row its start) moved rigidly to begin at ``start``."""
    b0 = base[0]
    dyaw = start.yaw - b0[2]
    c, s = np.cos(dyaw), np.sin(dyaw)
    out = []
    for b in base[1:]:
        dx, dy = b[0] - b0[0], b[1] - b0[1]
        out.append(BasePose(start.x + c * dx - s * dy, start.y + s * dx + c * dy, float(wrap_angle(b[2] + dyaw))))
    return out


def turned_toward(R_from: RotationMatrix, R_to: RotationMatrix, a: float) -> RotationMatrix:
    """``R_from`` turned the share ``a`` of the way to ``R_to`` (about their relative rotation's axis)."""
    dR = RotationMatrix(R_from.matrix().T @ R_to.matrix()).ToAngleAxis()
    return R_from @ RotationMatrix(type(dR)(a * dR.angle(), dR.axis()))


def straight_initial_retreat(X: list[RigidTransform], X_release: RigidTransform, back: float
                              ) -> list[RigidTransform]:
    """The release's first quarter straight back out along the approach axis (``back`` m) with the
    release orientation; the rest is the learned retreat's own motion from there (its positions moved to
    start where the straight part ends, its orientation blended in by half-way). Open fingers still round
    a lid's handle drag it along with any sideways part of the learned retreat: in the simulator a lid so
    released slid and turned, and the next grasp of it pulled the arm off its path."""
    n = len(X)
    if n < 8:
        return X
    R_r = X_release.rotation()
    x = R_r.matrix()[:, 0]
    p_r = X_release.translation()
    i_out, i_blend = int(0.25 * n), int(0.5 * n)
    out = [RigidTransform(R_r, p_r - smoothstep((j + 1) / i_out) * back * x) for j in range(i_out)]
    shift = out[-1].translation() - X[i_out - 1].translation()
    for i in range(i_out, n):
        a = smoothstep((i - i_out + 1) / (i_blend - i_out))
        out.append(RigidTransform(turned_toward(R_r, X[i].rotation(), a), X[i].translation() + shift))
    return out


def straight_final_approach(X: list[RigidTransform], X_grasp: RigidTransform, back: float
                             ) -> list[RigidTransform]:
    """The reach's last quarter straight in along the approach axis, with the grasp orientation.

    A parallel gripper closes on a part only if it arrives along its approach axis; the learned reach
    converges to the grasp but may arrive obliquely. Between 50 % and 75 % of the reach the learned pose is
    blended into the pre-grasp pose (``back`` m out along the approach axis), then the gripper moves in.
    """
    n = len(X)
    if n < 8:
        return X
    R_g = X_grasp.rotation()
    p_g = X_grasp.translation()
    x = R_g.matrix()[:, 0]
    pre = RigidTransform(R_g, p_g - back * x)
    i_blend, i_in = int(0.5 * n), int(0.75 * n)
    out = list(X[:i_blend])
    for i in range(i_blend, i_in):
        a = smoothstep((i - i_blend + 1) / (i_in - i_blend))
        Xi = X[i]
        out.append(RigidTransform(turned_toward(Xi.rotation(), R_g, a),
                                  (1 - a) * Xi.translation() + a * pre.translation()))
    m = n - i_in
    for j in range(1, m + 1):
        a = smoothstep(j / m)
        out.append(RigidTransform(R_g, pre.translation() + a * back * x))
    return out


def away_from(bases: list[BasePose], pivot: np.ndarray, distance: float, share: float = 0.5) -> list[BasePose]:
    """``bases`` moved radially away from ``pivot`` (x, y) by up to ``distance``, eased in over the first
    ``share`` of the path (the hand holds a handle from the first pose: the base cannot jump there)."""
    s = distance * smoothstep(np.arange(1, len(bases) + 1) / max(1.0, share * len(bases)))
    out = []
    for b, si in zip(bases, s, strict=True):
        u = np.array([b.x, b.y]) - pivot
        u = u / max(float(np.linalg.norm(u)), 1e-9)
        out.append(BasePose(b.x + si * u[0], b.y + si * u[1], b.yaw))
    return out


def ease_bases(start: BasePose, end: BasePose, n: int, share: float = 0.6) -> list[BasePose]:
    """``n`` base poses from ``start`` to ``end`` (smoothstep over the first ``share``, then at ``end``)."""
    s = smoothstep(np.arange(1, n + 1) / max(1.0, share * n))
    dyaw = wrap_angle(end.yaw - start.yaw)
    return [BasePose(start.x + si * (end.x - start.x), start.y + si * (end.y - start.y),
                     float(wrap_angle(start.yaw + si * dyaw))) for si in s]


def flipped(carry, model, max_stretch: float) -> bool:
    """A generated carry far longer than the demonstrated one: the frames' orientation predictions
    disagree by about a half turn (a goal turned far from the demonstrated ones) and their product
    flips, so the reference spins the hand; the caller regenerates it along the geodesic."""
    return carry.duration > max_stretch * model.duration_
