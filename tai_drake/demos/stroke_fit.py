"""Segment boundaries refined by fitting minimum-jerk strokes (rest, a smooth motion with zero velocity and
acceleration at both ends, rest) jointly to every stream that moves at the boundary, by weighted least
squares (weights 1/noise^2, noise estimated from the data):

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
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from tai_drake.demos.format import Demonstration
from tai_drake.demos.motion_events import ObjectMotion, SegmentationSettings, Track, frame_at, revolute_axis
from tai_drake.poses import min_jerk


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


def _angle_about(x: np.ndarray, w: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(F,) unwrapped angle of positions ``x`` about the axis (w, c)."""
    u = np.cross(w, [1.0, 0.0, 0.0] if abs(w[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    r = x - c
    return np.unwrap(np.arctan2(r @ v, r @ u))


def refine_manipulation(demo: Demonstration, tr: Track, hand: Track, c: ObjectMotion, grasp: float,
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
    fr = lambda t: frame_at(times, t)  # noqa: E731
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
    axis = revolute_axis(tr, c.a, c.b, sec(s.rest_window_s))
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


def refine_hand(times: np.ndarray, hand: np.ndarray, torso: np.ndarray | None, t: float, lim_lo: int, lim_hi: int,
                end: bool, dt: float, s: SegmentationSettings) -> float:
    """The start (``end``: the end) of a hand motion near ``t`` from a stroke fit of the hand's pose over its
    rest and its motion until ``fit_rise`` away from rest, and of the torso's over [rest, ``lim_hi``]: the
    torso walks with the hand at the start of a reach (a walk is one stroke; if it stands, it adds nothing)."""
    n = len(times)
    sec = lambda x: int(round(x / dt))  # noqa: E731
    if end:  # an end is the start of the time-reversed motion
        return -refine_hand(-times[::-1], hand[::-1], None if torso is None else torso[::-1], -t,
                            n - 1 - lim_hi, n - 1 - lim_lo, False, dt, s)
    f = frame_at(times, t)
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
