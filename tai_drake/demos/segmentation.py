"""Automatic segmentation of a demonstration into actions from co-occurring motion of an object and the hand.

No labels are used. An action on object o is an interval in which o moves (smoothed speed above a threshold
for longer than a minimum duration, with hysteresis, and far enough that it is not a bump) *with* the hand:
the hand-object relative pose stays nearly constant. Its phases (paper Sec. III):

* reach: from the onset of the hand's motion toward the object (after the previous action's retreat or the
  demonstration's start) to the grasp;
* manipulate: [grasp, release] = the object's motion interval;
* release: from the release to the end of the hand's retreat (it comes to rest, or the next reach starts).

Boundaries are first found on smoothed speeds (blurred by the smoothing window) and displacements from the
rest pose (late: a smooth human start stays inside the tracking noise for a while), then refined by fitting
minimum-jerk strokes (rest, a smooth motion with zero velocity and acceleration at both ends, rest) jointly to
every stream that moves at the boundary, by weighted least squares (weights 1/noise^2, noise estimated from
the data):

* reach start: the hand's pose (position and orientation) until it got ``hand_fit_rise`` from rest, and the
  torso's, which walks with it (a walk is one stroke; a person who does not step adds nothing);
* grasp / release of a carried object: the grasped point of the object until ``fit_rise`` from rest, and
  the hand, which holds still at it from its arrival (its speed minimum) to the object's first motion and
  after the object stopped until it accelerates away;
* grasp / release of a door (an object turned about a fixed axis, found from its rests before and after):
  one stroke fitted over the whole swing to the door's angle about the axis and to the hand's angle about
  it (the hand is rigidly attached and its position is tracked better than a 1-degree orientation, which at
  the handle's radius is over a centimetre), so a slowly starting swing does not hide in the noise;
* retreat end: the hand's pose from ``hand_fit_rise`` before it came to rest.

The states here hold objects only: ``State.base``/``torso`` are the *robot's*, so they are left at defaults.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter
from scipy.spatial.transform import Rotation

from tai_drake.demos.format import Demonstration
from tai_drake.poses import (
    invert,
    mean_pose,
    min_jerk,
    quat_wxyz_from_matrices,
    rotation_angle,
    to_rigid_transform,
)
from tai_drake.state import State

PHASE_NAMES = ("reach", "manipulate", "release")


class SegmentationError(ValueError):
    """A demonstration that cannot be segmented (no action found, inconsistent motion)."""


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


@dataclass(frozen=True, eq=False)
class PhaseData:
    """One phase: ``times`` (F,), world poses (F, 4, 4) of the hand, the torso and the manipulated object."""

    times: np.ndarray
    hand: np.ndarray
    torso: np.ndarray
    object: np.ndarray


@dataclass(frozen=True, eq=False)
class SegmentedAction:
    """One action: the object moved, its phase boundaries (s), the states around it and the phase data."""

    object: str
    reach_start: float
    grasp: float
    release: float
    retreat_end: float
    state_before: State
    state_after: State
    phases: Mapping[str, PhaseData]


@dataclass(frozen=True, eq=False)
class SegmentedDemonstration:
    """A demonstration cut into its actions, with the states before the first and after the last (what learning reads)."""
    demo: Demonstration
    actions: tuple[SegmentedAction, ...]
    initial_state: State
    final_state: State


# ------------------------------------------------------------------------------ signals


def _odd(n: int) -> int:
    return max(5, n | 1)


def continuous_quaternions(T: np.ndarray) -> np.ndarray:
    """(F, 4) quaternions with the sign flipped where needed so consecutive ones agree (smoothable)."""
    q = quat_wxyz_from_matrices(T[:, :3, :3])
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    return q


@dataclass(frozen=True, eq=False)
class _Track:
    """Smoothed position, rotation and speed of one stream."""

    p: np.ndarray  # (F, 3)
    R: np.ndarray  # (F, 3, 3)
    speed: np.ndarray  # (F,) m/s (angular part scaled by the lever)


def _track(T: np.ndarray, dt: float, window: int, lever: float | None, fine_window: int) -> _Track:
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
    return _Track(p, R, speed)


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


def _deviation(tr: _Track, rest: slice, lever: float | None, point: np.ndarray | None = None) -> np.ndarray:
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


def _refine(times: np.ndarray, tr: _Track, lever: float | None, a: int, limit: int, forward: bool,
            s: SegmentationSettings, dt: float, point: np.ndarray | None = None) -> float:
    """Refined start (forward) or end (not forward) of a motion whose speed interval begins/ends at frame ``a``.

    ``limit`` is the frame the rest window may not cross (the previous/next event); ``point`` the body-frame
    point whose displacement counts (the grasp point of an object)."""
    if not forward:  # an end is the onset of the time-reversed motion
        rev = _Track(tr.p[::-1], tr.R[::-1], tr.speed[::-1])
        n = len(times)
        return -_refine(-times[::-1], rev, lever, n - 1 - a, n - 1 - limit, True, s, dt, point)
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


@dataclass(frozen=True, eq=False)
class _Evidence:
    """One stream's signal (F, k) for a stroke fit, used on frames [lo, hi), per-axis weights (k,) 1/noise^2."""

    x: np.ndarray
    lo: int
    hi: int
    weight: np.ndarray
    curved: bool = False  # the path may bulge sideways (a hand's retreat): amplitude times f (1 - f) too


def noise_sigma(x: np.ndarray) -> np.ndarray:
    """Per-axis white-noise level of an (F, k) track, robustly from its third differences."""
    d3 = np.diff(x.reshape(len(x), -1), 3, axis=0)
    if len(d3) < 3:
        return np.full(d3.shape[1], 1e-3)
    mad = np.median(np.abs(d3 - np.median(d3, axis=0)), axis=0)
    return np.maximum(1.4826 * mad / np.sqrt(20.0), 1e-4)


def _stroke_sse(times: np.ndarray, evidence: Sequence[_Evidence], anchors: np.ndarray, durations: np.ndarray,
                end: bool) -> np.ndarray:
    """(A, D) summed weighted residuals of the stroke model for every anchor time and duration."""
    sse = np.zeros((len(anchors), len(durations)))
    for ev in evidence:
        t, x = times[ev.lo:ev.hi], ev.x[ev.lo:ev.hi].reshape(ev.hi - ev.lo, -1)
        if len(t) < 6:
            continue
        start = anchors[:, None, None] - (durations[None, :, None] if end else 0.0)
        f = min_jerk((t[None, None, :] - start) / durations[None, :, None])  # (A, D, n)
        basis = [f, f * (1.0 - f)] if ev.curved else [f]
        B = np.stack([g - g.mean(axis=2, keepdims=True) for g in basis], axis=2)  # (A, D, m, n), rest removed
        xc = x - x.mean(axis=0)
        r = B @ xc  # (A, D, m, k)
        if len(basis) == 1:
            fit = r[:, :, 0] ** 2 / np.maximum(np.sum(B[:, :, 0] ** 2, axis=-1), 1e-12)[..., None]
        else:
            G = B @ np.swapaxes(B, -1, -2) + 1e-12 * np.eye(len(basis))
            fit = np.sum(np.linalg.solve(G, r) * r, axis=2)
        w = np.broadcast_to(np.asarray(ev.weight, float), (x.shape[1],))
        sse += np.sum(xc * xc * w) - fit @ w
    return sse


def fit_stroke(times: np.ndarray, evidence: Sequence[_Evidence], anchor_range: tuple[float, float],
               duration_range: tuple[float, float], end: bool = False, step: float = 0.02,
               fine_step: float = 0.004, guess: float | None = None) -> tuple[float, float]:
    """A minimum-jerk stroke fitted jointly to several streams: ``(start, duration)`` (``end``: ``(end, duration)``).

    Each stream is modelled as ``c + A * min_jerk((t - start) / T)`` (per-axis rest value ``c`` and
    amplitude ``A``, linear least squares): at rest, a smooth human motion of duration ``T``, at rest again.
    The anchor (start, or end) and ``T`` are shared by all streams and found on a grid minimising the summed
    residuals weighted by 1/noise^2, then on a finer grid round the best. A stream whose window covers only
    the beginning (end) of the motion constrains the anchor through the shape of the smooth start (stop).
    Without usable evidence (windows under six frames) the anchor is ``guess`` (default: mid-range)."""
    lo, hi = anchor_range
    evidence = [ev for ev in evidence if ev.hi - ev.lo >= 6]
    if not evidence or hi <= lo:
        return (0.5 * (lo + hi) if guess is None else guess), float(np.mean(duration_range))
    d_lo, d_hi = max(duration_range[0], 0.2), max(duration_range[1], duration_range[0] + step, 0.2 + step)
    anchors = np.arange(lo, max(hi, lo + step) + 0.5 * step, step)
    durations = np.arange(d_lo, d_hi + 0.5 * step, step)
    sse = _stroke_sse(times, evidence, anchors, durations, end)
    i, j = np.unravel_index(int(np.argmin(sse)), sse.shape)
    a0, d0 = float(anchors[i]), float(durations[j])
    anchors = np.arange(max(lo, a0 - step), min(hi, a0 + step) + 0.5 * fine_step, fine_step)
    durations = np.arange(max(d_lo, d0 - step), min(d_hi, d0 + step) + 0.5 * fine_step, fine_step)
    if len(anchors) and len(durations):
        sse = _stroke_sse(times, evidence, anchors, durations, end)
        i, j = np.unravel_index(int(np.argmin(sse)), sse.shape)
        a0, d0 = float(anchors[i]), float(durations[j])
    return a0, d0


def _revolute(tr: _Track, a: int, b: int, rest: int) -> tuple[np.ndarray, np.ndarray] | None:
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


def _angle_about(x: np.ndarray, w: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(F,) unwrapped angle of positions ``x`` about the axis (w, c)."""
    u = np.cross(w, [1.0, 0.0, 0.0] if abs(w[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    r = x - c
    return np.unwrap(np.arctan2(r @ v, r @ u))


def _refine_manipulation(demo: Demonstration, tr: _Track, hand: _Track, c: _Candidate, grasp: float,
                         release: float, lim_lo: int, lim_hi: int, dt: float, s: SegmentationSettings
                         ) -> tuple[float, float]:
    """Grasp and release from minimum-jerk stroke fits of the object and the hand holding it.

    A door (an object turned about a fixed axis) swings in one stroke: its angle about the axis and the
    angle of the hand about it are fitted over the whole swing (the hand's window runs between its rests at
    the handle, where it decelerated to before the door moved and from where it accelerates away after the
    release). A carried object's motion is several overlapping strokes (lift, carry, lower): its start and
    its end are fitted separately, on the object's grasped point until it got ``fit_rise`` away from rest and
    on the hand over the same frames after (before) its rest at the object."""
    times = demo.times
    n = len(times)
    sec = lambda x: int(round(x / dt))  # noqa: E731
    fr = lambda t: _frame_at(times, t)  # noqa: E731
    T_o = demo.objects[c.object]
    x_hand = demo.hand[:, :3, 3]
    g_f, r_f = fr(grasp), fr(release)
    lo = max(lim_lo, g_f - sec(1.5))
    hi = min(lim_hi, r_f + sec(1.5)) + 1
    # the hand holds still at the handle before the object moves and after it stopped (grasp, release)
    a_h = min(max(lo, g_f - sec(1.0)), g_f)
    h_lo = a_h + int(np.argmin(hand.speed[a_h:g_f + 1]))
    b_h = max(min(hi - 1, r_f + sec(1.0)), r_f)
    h_hi = r_f + int(np.argmin(hand.speed[r_f:b_h + 1])) + 1
    axis = _revolute(tr, c.a, c.b, sec(s.rest_window_s))
    if axis is not None:
        w, ctr = axis
        R0 = Rotation.from_matrix(T_o[lo:g_f - sec(0.2), :3, :3]).mean()
        theta = (Rotation.from_matrix(T_o[:, :3, :3]) * R0.inv()).as_rotvec() @ w
        phi = _angle_about(x_hand, w, ctr)
        ev = [_Evidence(theta, lo, hi, noise_sigma(theta[lo:hi]) ** -2),
              _Evidence(phi, h_lo, h_hi, noise_sigma(phi[h_lo:h_hi]) ** -2)]
        t0, T = fit_stroke(times, ev, (max(float(times[lo]) + 0.1, grasp - 0.8), grasp + 0.2),
                           (release - grasp - 0.2, release - grasp + 1.6), guess=grasp)
        return t0, t0 + T
    x_obj = T_o[:, :3, 3] + T_o[:, :3, :3] @ c.grasp_point
    rise = _rise_frame(x_obj, slice(lo, max(lo + 3, g_f - sec(0.6))), g_f, s.fit_rise) + 1
    ev = [_Evidence(x_obj, lo, rise, noise_sigma(x_obj[lo:rise]) ** -2),
          _Evidence(x_hand, h_lo, rise, noise_sigma(x_hand[lo:rise]) ** -2)]
    g, _ = fit_stroke(times, ev, (max(float(times[lo]) + 0.1, grasp - 0.8), grasp + 0.1), (0.3, 3.0), guess=grasp)
    fall = n - 1 - _rise_frame(x_obj[::-1], slice(n - hi, max(n - hi + 3, n - 1 - r_f - sec(0.6))),
                               n - 1 - r_f, s.fit_rise)
    ev = [_Evidence(x_obj, fall, hi, noise_sigma(x_obj[fall:hi]) ** -2),
          _Evidence(x_hand, fall, h_hi, noise_sigma(x_hand[fall:hi]) ** -2)]
    r, _ = fit_stroke(times, ev, (release - 0.1, min(float(times[hi - 1]) - 0.1, release + 0.8)), (0.3, 3.0),
                      end=True, guess=release)
    return g, r


def _rotation_signal(T: np.ndarray, rest: slice) -> np.ndarray:
    """(F, 3) rotation vectors of the poses' rotations relative to their mean over ``rest`` (linear in the
    progress of a slerp from or to that rest orientation)."""
    R0 = Rotation.from_matrix(T[rest, :3, :3]).mean()
    return (R0.inv() * Rotation.from_matrix(T[:, :3, :3])).as_rotvec()


def _pose_evidence(T: np.ndarray, rest: slice, lo: int, hi: int) -> list[_Evidence]:
    """Position and orientation of a stream as two pieces of evidence on frames [lo, hi)."""
    out = []
    for x in (T[:, :3, 3], _rotation_signal(T, rest)):
        out.append(_Evidence(x, lo, hi, noise_sigma(x[lo:hi]) ** -2))
    return out


def _refine_hand(times: np.ndarray, hand: np.ndarray, torso: np.ndarray | None, t: float, lim_lo: int, lim_hi: int,
                 end: bool, dt: float, s: SegmentationSettings) -> float:
    """The start (``end``: the end) of a hand motion near ``t`` from a stroke fit of the hand's pose over its
    rest and its motion until ``fit_rise`` away from rest, and of the torso's over [rest, ``lim_hi``]: the
    torso walks with the hand at the start of a reach (a walk is one stroke; if it stands, it adds nothing)."""
    n = len(times)
    sec = lambda x: int(round(x / dt))  # noqa: E731
    if end:  # an end is the start of the time-reversed motion
        return -_refine_hand(-times[::-1], hand[::-1], None if torso is None else torso[::-1], -t,
                             n - 1 - lim_hi, n - 1 - lim_lo, False, dt, s)
    f = _frame_at(times, t)
    lo = max(lim_lo, f - sec(1.0))
    if f - lo < 6:
        return t
    rest = slice(lo, max(lo + 3, f - sec(0.3)))
    rise = min(_rise_frame(hand[:, :3, 3], rest, rest.stop, s.hand_fit_rise) + 1, lim_hi + 1)
    ev = _pose_evidence(hand, rest, lo, rise)
    if torso is not None:
        ev += _pose_evidence(torso, rest, lo, lim_hi + 1)
    t0, _ = fit_stroke(times, ev, (max(float(times[lo]) + 0.1, t - 0.5), t + 0.1), (0.3, 4.0), guess=t)
    return t0


def _rise_frame(x: np.ndarray, rest: slice, start: int, height: float) -> int:
    """First frame from ``start`` on at which ``x`` is ``height`` away from its median over ``rest``."""
    d = np.linalg.norm(x[start:] - np.median(x[rest], axis=0), axis=1)
    k = np.flatnonzero(d > height)
    return start + int(k[0]) if len(k) else len(x) - 1


def _frame_at(times: np.ndarray, t: float) -> int:
    return int(np.clip(np.searchsorted(times, t), 0, len(times) - 1))


def _mean_state(demo: Demonstration, frames: slice) -> State:
    objects = {}
    for n in demo.object_names:
        T = demo.objects[n][frames]
        if len(T) == 0:
            T = demo.objects[n][frames.start - 1:frames.start]
        objects[n] = to_rigid_transform(mean_pose(T))
    return State(objects)


# ------------------------------------------------------------------------------ segmentation


@dataclass(frozen=True, eq=False)
class _Candidate:
    object: str
    a: int
    b: int
    grasp_point: np.ndarray  # the hand's position in the object frame while they move together


def _object_intervals(demo: Demonstration, tracks: Mapping[str, _Track], hand: _Track, dt: float,
                      s: SegmentationSettings) -> list[_Candidate]:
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
            out.append(_Candidate(name, a, b, np.median(X_OH[:, :3, 3], axis=0)))
    return sorted(out, key=lambda c: c.a)


def _poses(tr: _Track) -> np.ndarray:
    T = np.tile(np.eye(4), (len(tr.p), 1, 1))
    T[:, :3, :3] = tr.R
    T[:, :3, 3] = tr.p
    return T


def segment_demonstration(demo: Demonstration, settings: SegmentationSettings = SegmentationSettings()
                          ) -> SegmentedDemonstration:
    """Find the actions of a demonstration and their reach / manipulate / release phases."""
    s = settings
    times = demo.times
    n = len(times)
    dt = float(np.median(np.diff(times)))
    window = _odd(int(round(s.smoothing_s / dt)))
    fine = _odd(int(round(s.pose_smoothing_s / dt)))
    tracks = {name: _track(demo.objects[name], dt, window, s.lever, fine) for name in demo.object_names}
    hand = _track(demo.hand, dt, window, None, fine)
    cands = _object_intervals(demo, tracks, hand, dt, s)
    if not cands:
        raise SegmentationError(f"{demo.meta.get('source', demo.task)}: no object moved together with the hand")
    for c1, c2 in zip(cands, cands[1:], strict=False):
        if c2.a <= c1.b:
            raise SegmentationError(f"{c1.object} and {c2.object} move at the same time (frames {c2.a}-{c1.b}); "
                                    "one hand moves one object at a time")
    hand_runs = hysteresis_intervals(hand.speed, s.hand_speed_high, s.hand_speed_low, 2,
                                     int(round(s.hand_merge_gap_s / dt)))
    actions = []
    prev_end_frame, prev_end_t = 0, float(times[0])
    for k, c in enumerate(cands):
        next_a = cands[k + 1].a if k + 1 < len(cands) else n - 1
        tr = tracks[c.object]
        grasp = _refine(times, tr, s.lever, c.a, prev_end_frame, True, s, dt, c.grasp_point)
        release = _refine(times, tr, s.lever, c.b, next_a, False, s, dt, c.grasp_point)
        g_frame, r_frame = _frame_at(times, grasp), _frame_at(times, release)
        # boundaries refined by minimum-jerk stroke fits fused over the streams that move at them
        grasp, release = _refine_manipulation(demo, tracks[c.object], hand, c, grasp, release, prev_end_frame,
                                              next_a, dt, s)
        # reach: the first hand motion after the previous action that starts before the grasp
        reach_runs = [r for r in hand_runs if prev_end_frame <= r[0] <= g_frame]
        if reach_runs:
            refined = _refine(times, hand, None, reach_runs[0][0], prev_end_frame, True, s, dt)
            reach_start = _refine_hand(times, demo.hand, demo.torso, max(prev_end_t, refined), prev_end_frame,
                                       _frame_at(times, grasp), False, dt, s)
            reach_start = max(prev_end_t, reach_start)
        else:
            reach_start = prev_end_t
        # retreat: the hand motion going on after the release, until the hand rests (or the next object moves)
        ret_runs = [r for r in hand_runs if r[1] > r_frame + int(round(0.3 / dt)) and r[0] < next_a]
        if ret_runs:
            rb = min(ret_runs[0][1], next_a)
            nxt = [r for r in hand_runs if r[0] > rb]
            limit = min(nxt[0][0] if nxt else n - 1, next_a)
            retreat_end = min(_refine(times, hand, None, rb, limit, False, s, dt), float(times[limit]))
            retreat_end = _refine_hand(times, demo.hand, None, retreat_end, _frame_at(times, release), limit,
                                       True, dt, s)
        else:
            retreat_end = float(times[min(next_a, n - 1)])
        retreat_end = max(retreat_end, release)
        reach_start = min(reach_start, grasp)
        actions.append((c.object, reach_start, grasp, release, retreat_end))
        prev_end_frame, prev_end_t = _frame_at(times, retreat_end), retreat_end
    return _assemble(demo, actions, s)


def _assemble(demo: Demonstration, actions: Sequence[tuple[str, float, float, float, float]],
              s: SegmentationSettings) -> SegmentedDemonstration:
    times = demo.times
    dt = float(np.median(np.diff(times)))
    w = max(2, int(round(s.rest_window_s / dt)))
    out = []
    for name, t_r, t_g, t_l, t_e in actions:
        g, r = _frame_at(times, t_g), _frame_at(times, t_l)
        before = _mean_state(demo, slice(max(0, g - w), max(g - 1, 1)))
        after = _mean_state(demo, slice(min(r + 2, len(times) - 1), min(r + 2 + w, len(times))))
        phases = {}
        for phase, (t0, t1) in zip(PHASE_NAMES, ((t_r, t_g), (t_g, t_l), (t_l, t_e)), strict=True):
            sel = (times >= t0 - 1e-9) & (times <= t1 + 1e-9)
            if sel.sum() < 2:
                i = _frame_at(times, t0)
                sel = np.zeros(len(times), bool)
                sel[max(0, i - 1):i + 1] = True
            phases[phase] = PhaseData(times[sel].copy(), demo.hand[sel].copy(), demo.torso[sel].copy(),
                                      demo.objects[name][sel].copy())
        out.append(SegmentedAction(name, t_r, t_g, t_l, t_e, before, after, phases))
    first = _frame_at(times, out[0].reach_start)
    last = _frame_at(times, out[-1].retreat_end)
    initial = _mean_state(demo, slice(0, max(2, min(first, w))))
    final = _mean_state(demo, slice(max(last, len(times) - w), len(times)))
    return SegmentedDemonstration(demo, tuple(out), initial, final)
