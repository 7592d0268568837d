"""What moved when in a demonstration: smoothed tracks of the hand and the objects, motion intervals found on
their speeds with hysteresis, the objects that moved together with the hand, onsets refined on displacements
from rest, and the fixed axis a door turned about; with the thresholds segmentation uses (SI units).

Speeds come from a wide smoothing window (low noise) and so blur a boundary; displacements from the rest pose
sharpen it but are late (a smooth human start stays inside the tracking noise for a while), which the stroke
fits of ``demos.stroke_fit`` then correct.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter
from scipy.spatial.transform import Rotation

from tai_drake.demos.format import Demonstration
from tai_drake.poses import invert, quat_wxyz_from_matrices, rotation_angle


@dataclass(frozen=True)
class SegmentationSettings:
    """Thresholds (SI units). The lever turns an object's angular speed into the speed of a point 20 cm off
    its frame, so a door turning about its own (unmoving) origin still registers as motion."""

    smoothing_s: float = 0.5  # Savitzky-Golay window for speeds
    pose_smoothing_s: float = 0.3  # ... and for the poses whose displacements refine the boundaries
    lever: float = 0.2  # m
    object_speed_high: float = 0.08  # m/s: an object is moving above this ...
    object_speed_low: float = 0.035  # ... until it drops below this (hysteresis)
    min_motion_s: float = 0.3  # the speed must stay above ``high`` this long
    merge_gap_s: float = 0.4  # motion intervals closer than this are one
    min_travel: float = 0.03  # m: the object must get at least this far from where it rested
    hand_speed_high: float = 0.12
    hand_speed_low: float = 0.05
    hand_merge_gap_s: float = 0.15
    max_relative_motion: float = 0.05  # m: hand-object relative pose spread while moving together
    max_relative_rotation_deg: float = 20.0
    rest_window_s: float = 0.4
    onset_displacement: float = 0.02  # m: a motion has begun once this far from rest (or 6 noise sigmas) ...
    fit_rise: float = 0.04  # m: stroke fits of a carried object use its motion until this far from rest ...
    hand_fit_rise: float = 0.2  # ... and of the hand (reach start, retreat end)


def continuous_quaternions(T: np.ndarray) -> np.ndarray:
    """(F, 4) quaternions with the sign flipped where needed so consecutive ones agree (smoothable)."""
    q = quat_wxyz_from_matrices(T[:, :3, :3])
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    return q


@dataclass(frozen=True, eq=False)
class Track:
    """Smoothed position, rotation and speed of one stream."""

    p: np.ndarray  # (F, 3)
    R: np.ndarray  # (F, 3, 3)
    speed: np.ndarray  # (F,) m/s (angular part scaled by the lever)


def smoothed_track(T: np.ndarray, dt: float, window: int, lever: float | None, fine_window: int) -> Track:
    """Speeds from a wide Savitzky-Golay window (low noise); poses from a narrow one (sharp onsets)."""
    w = min(window, len(T) - (1 - len(T) % 2))
    wf = min(fine_window, w)
    p = savgol_filter(T[:, :3, 3], wf, 2, axis=0)
    v = savgol_filter(T[:, :3, 3], w, 2, deriv=1, delta=dt, axis=0)
    speed = np.linalg.norm(v, axis=1)
    q = continuous_quaternions(T)
    qs = savgol_filter(q, min(2 * w + 1, len(q) - (1 - len(q) % 2)), 2, axis=0)  # noise matters at a lever: smooth more
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    R = Rotation.from_quat(qs[:, [1, 2, 3, 0]]).as_matrix()
    if lever is not None:
        dq = savgol_filter(q, w, 2, deriv=1, delta=dt, axis=0)
        speed = speed + lever * 2.0 * np.linalg.norm(dq, axis=1)
    return Track(p, R, speed)


def hysteresis_intervals(speed: np.ndarray, high: float, low: float, min_frames: int,
                         merge_frames: int) -> list[tuple[int, int]]:
    """Frame intervals [a, b] where ``speed`` exceeds ``high`` for ``min_frames``, extended while above ``low``."""
    above = speed > high
    runs = _runs(above)
    runs = [(a, b) for a, b in runs if b - a + 1 >= min_frames]
    out: list[tuple[int, int]] = []
    n = len(speed)
    for a, b in runs:
        while a > 0 and speed[a - 1] > low:
            a -= 1
        while b < n - 1 and speed[b + 1] > low:
            b += 1
        if out and a - out[-1][1] <= merge_frames:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    idx = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [(int(a), int(b) - 1) for a, b in zip(idx[::2], idx[1::2], strict=True)]


def _deviation(tr: Track, rest: slice, lever: float | None, point: np.ndarray | None = None) -> np.ndarray:
    """Distance of every frame from the mean pose over ``rest``: of ``point`` (body frame) if given, else of
    the origin plus lever times angle."""
    R_rest = Rotation.from_matrix(tr.R[rest]).mean().as_matrix()
    if point is not None:
        x = tr.p + tr.R @ point
        return np.linalg.norm(x - (tr.p[rest].mean(axis=0) + R_rest @ point), axis=1)
    p_rest = tr.p[rest].mean(axis=0)
    d = np.linalg.norm(tr.p - p_rest, axis=1)
    if lever is not None:
        d = d + lever * rotation_angle(np.swapaxes(R_rest, -1, -2)[None] @ tr.R)
    return d


def displacement_onset(t: np.ndarray, d: np.ndarray, low: float, high: float, t_motion: float) -> float:
    """When a motion from rest began: the last time ``d`` was below ``low`` before it rose above ``high``
    for good (three frames) after ``t_motion``, a time known to lie in the motion; linear between frames."""
    i_m = int(np.clip(np.searchsorted(t, t_motion), 0, len(d) - 1))
    above = d > high
    k = None
    for i in range(i_m, len(d) - 2):
        if above[i:i + 3].all():
            k = i
            break
    if k is None:
        k = i_m
    j = k
    while j > 0 and d[j] > low:
        j -= 1
    if j == k or d[j + 1] == d[j]:
        return float(t[j])
    f = (low - d[j]) / (d[j + 1] - d[j])
    return float(t[j] + np.clip(f, 0.0, 1.0) * (t[j + 1] - t[j]))


def refine_boundary(times: np.ndarray, tr: Track, lever: float | None, a: int, limit: int, forward: bool,
                    s: SegmentationSettings, dt: float, point: np.ndarray | None = None) -> float:
    """Refined start (forward) or end (not forward) of a motion whose speed interval begins/ends at frame ``a``.

    ``limit`` is the frame the rest window may not cross (the previous/next event); ``point`` the body-frame
    point whose displacement counts (the grasp point of an object)."""
    if not forward:  # an end is the onset of the time-reversed motion
        rev = Track(tr.p[::-1], tr.R[::-1], tr.speed[::-1])
        n = len(times)
        return -refine_boundary(-times[::-1], rev, lever, n - 1 - a, n - 1 - limit, True, s, dt, point)
    w = max(3, int(round(s.rest_window_s / dt)))
    edge, t0 = a - 1, float(times[a])
    for _ in range(4):  # a slow start leaks into a rest window placed at the speed onset: move it back
        hi = max(edge, limit + 1)
        lo = max(limit, hi - w)
        if hi - lo < 3:
            return t0
        rest = slice(lo, hi)
        d = _deviation(tr, rest, lever, point)
        floor, sigma = float(np.median(d[rest])), float(np.std(d[rest]))
        low = floor + max(2.0 * sigma, 1e-3)  # noise-free data: not the last float rounding
        high = max(s.onset_displacement, floor + 6.0 * sigma)
        t0 = displacement_onset(times[lo:], d[lo:], low, high, float(times[a]))
        new_edge = int(np.searchsorted(times, t0)) - 2
        if new_edge >= edge - 1:
            break
        edge = new_edge
    return t0


def revolute_axis(tr: Track, a: int, b: int, rest: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The fixed axis (unit direction, a point) an object turned about over frames [a, b], or None if it did not
    (it was carried: its frame did not keep its distance from and height along one axis)."""
    n = len(tr.p)
    before = slice(max(0, a - rest), max(a, 1))
    after = slice(min(b + 1, n - 1), min(b + 1 + rest, n))
    R0 = Rotation.from_matrix(tr.R[before]).mean()
    R1 = Rotation.from_matrix(tr.R[after]).mean()
    rv = (R1 * R0.inv()).as_rotvec()  # world frame
    angle = float(np.linalg.norm(rv))
    if angle < np.radians(15.0):
        return None
    w = rv / angle
    p0, p1 = tr.p[before].mean(axis=0), tr.p[after].mean(axis=0)
    R = (R1 * R0.inv()).as_matrix()
    # a point c on the axis: p1 - c = R (p0 - c)  (least squares; the component along w is free)
    M = np.vstack([np.eye(3) - R, w[None]])
    c = np.linalg.lstsq(M, np.concatenate([p1 - R @ p0, [float(w @ p0)]]), rcond=None)[0]
    rel = tr.p[a:b + 1] - c
    along = rel @ w
    radial = np.linalg.norm(rel - along[:, None] * w, axis=1)
    if np.ptp(along) > 0.03 or np.ptp(radial) > 0.03:
        return None
    return w, c


def frame_at(times: np.ndarray, t: float) -> int:
    return int(np.clip(np.searchsorted(times, t), 0, len(times) - 1))


@dataclass(frozen=True, eq=False)
class ObjectMotion:
    """An interval [a, b] (frames) in which ``object`` moved together with the hand."""

    object: str
    a: int
    b: int
    grasp_point: np.ndarray  # the hand's position in the object frame while they move together


def object_motions(demo: Demonstration, tracks: Mapping[str, Track], hand: Track, dt: float,
                   s: SegmentationSettings) -> list[ObjectMotion]:
    """The candidate actions, by start: intervals in which an object moved beyond a bump, rigidly with the hand."""
    out = []
    for name in demo.object_names:
        tr = tracks[name]
        for a, b in hysteresis_intervals(tr.speed, s.object_speed_high, s.object_speed_low,
                                         int(round(s.min_motion_s / dt)), int(round(s.merge_gap_s / dt))):
            rest = slice(max(0, a - int(round(s.rest_window_s / dt))), max(a - 1, 1))
            if _deviation(tr, rest, s.lever)[a:b + 1].max() < s.min_travel:
                continue  # a bump, not an action
            m = max(1, (b - a) // 6)
            inner = slice(a + m, b - m + 1)
            X_OH = invert(_poses(tr)[inner]) @ _poses(hand)[inner]
            spread = np.linalg.norm(X_OH[:, :3, 3] - np.median(X_OH[:, :3, 3], axis=0), axis=1)
            R_mean = Rotation.from_matrix(X_OH[:, :3, :3]).mean().as_matrix()
            ang = np.degrees(rotation_angle(R_mean.T[None] @ X_OH[:, :3, :3]))
            if np.percentile(spread, 80) > s.max_relative_motion or np.percentile(ang, 80) > s.max_relative_rotation_deg:
                continue  # moved, but not by the hand
            out.append(ObjectMotion(name, a, b, np.median(X_OH[:, :3, 3], axis=0)))
    return sorted(out, key=lambda c: c.a)


def _poses(tr: Track) -> np.ndarray:
    T = np.tile(np.eye(4), (len(tr.p), 1, 1))
    T[:, :3, :3] = tr.R
    T[:, :3, 3] = tr.p
    return T
