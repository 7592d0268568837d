"""Automatic segmentation of a demonstration into actions from co-occurring motion of an object and the hand.

No labels are used. An action on object o is an interval in which o moves (smoothed speed above a threshold
for longer than a minimum duration, with hysteresis, and far enough that it is not a bump) *with* the hand:
the hand-object relative pose stays nearly constant. Its phases (paper Sec. III):

* reach: from the onset of the hand's motion toward the object (after the previous action's retreat or the
  demonstration's start) to the grasp;
* manipulate: [grasp, release] = the object's motion interval;
* release: from the release to the end of the hand's retreat (it comes to rest, or the next reach starts).

Boundaries are first found on smoothed speeds (blurred by the smoothing window) and then refined on
displacements from the rest pose: the onset is the last time the displacement was within the noise before
it rose past a few centimetres for good (a door's grasped point is followed, not its unmoving hinge origin).

The states here hold objects only: ``State.base``/``torso`` are the *robot's*, so they are left at defaults.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter
from scipy.spatial.transform import Rotation

from tai_drake.demos.format import Demonstration
from tai_drake.poses import invert, mean_pose, quat_wxyz_from_matrices, rotation_angle, to_rigid_transform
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
        low = floor + 2.0 * sigma
        high = max(s.onset_displacement, floor + 6.0 * sigma)
        t0 = displacement_onset(times[lo:], d[lo:], low, high, float(times[a]))
        new_edge = int(np.searchsorted(times, t0)) - 2
        if new_edge >= edge - 1:
            break
        edge = new_edge
    return t0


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
        # reach: the first hand motion after the previous action that starts before the grasp
        reach_runs = [r for r in hand_runs if prev_end_frame <= r[0] <= g_frame]
        if reach_runs:
            refined = _refine(times, hand, None, reach_runs[0][0], prev_end_frame, True, s, dt)
            reach_start = max(prev_end_t, refined)
        else:
            reach_start = prev_end_t
        # retreat: the hand motion going on after the release, until the hand rests (or the next object moves)
        ret_runs = [r for r in hand_runs if r[1] > r_frame + int(round(0.3 / dt)) and r[0] < next_a]
        if ret_runs:
            rb = min(ret_runs[0][1], next_a)
            nxt = [r for r in hand_runs if r[0] > rb]
            limit = min(nxt[0][0] if nxt else n - 1, next_a)
            retreat_end = min(_refine(times, hand, None, rb, limit, False, s, dt), float(times[limit]))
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
