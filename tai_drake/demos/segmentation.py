"""Automatic segmentation of a demonstration into actions from co-occurring motion of an object and the hand.

No labels are used. An action on object o is an interval in which o moves (smoothed speed above a threshold
for longer than a minimum duration, with hysteresis, and far enough that it is not a bump) *with* the hand:
the hand-object relative pose stays nearly constant. Its phases (paper Sec. III):

* reach: from the onset of the hand's motion toward the object (after the previous action's retreat or the
  demonstration's start) to the grasp;
* manipulate: [grasp, release] = the object's motion interval;
* release: from the release to the end of the hand's retreat (it comes to rest, or the next reach starts).

Boundaries are first found on smoothed speeds and displacements from the rest pose (``demos.motion_events``),
then refined by minimum-jerk stroke fits to every stream that moves at them (``demos.stroke_fit``).

The states here hold objects only: ``State.base``/``torso`` are the *robot's*, so they are left at defaults.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from tai_drake.demos.format import Demonstration
from tai_drake.demos.motion_events import (
    SegmentationSettings,
    frame_at,
    hysteresis_intervals,
    object_motions,
    refine_boundary,
    smoothed_track,
)
from tai_drake.demos.stroke_fit import refine_hand, refine_manipulation
from tai_drake.poses import mean_pose, to_rigid_transform
from tai_drake.state import State

PHASE_NAMES = ("reach", "manipulate", "release")


class SegmentationError(ValueError):
    """A demonstration that cannot be segmented (no action found, inconsistent motion)."""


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


def _odd(n: int) -> int:
    return max(5, n | 1)


def _mean_state(demo: Demonstration, frames: slice) -> State:
    objects = {}
    for n in demo.object_names:
        T = demo.objects[n][frames]
        if len(T) == 0:
            T = demo.objects[n][frames.start - 1:frames.start]
        objects[n] = to_rigid_transform(mean_pose(T))
    return State(objects)


def segment_demonstration(demo: Demonstration,
                          settings: SegmentationSettings = SegmentationSettings(),  # noqa: B008 (frozen)
                          ) -> SegmentedDemonstration:
    """Find the actions of a demonstration and their reach / manipulate / release phases."""
    s = settings
    times = demo.times
    n = len(times)
    dt = float(np.median(np.diff(times)))
    window = _odd(int(round(s.smoothing_s / dt)))
    fine = _odd(int(round(s.pose_smoothing_s / dt)))
    tracks = {name: smoothed_track(demo.objects[name], dt, window, s.lever, fine) for name in demo.object_names}
    hand = smoothed_track(demo.hand, dt, window, None, fine)
    cands = object_motions(demo, tracks, hand, dt, s)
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
        grasp = refine_boundary(times, tr, s.lever, c.a, prev_end_frame, True, s, dt, c.grasp_point)
        release = refine_boundary(times, tr, s.lever, c.b, next_a, False, s, dt, c.grasp_point)
        g_frame, r_frame = frame_at(times, grasp), frame_at(times, release)
        # boundaries refined by minimum-jerk stroke fits fused over the streams that move at them
        grasp, release = refine_manipulation(demo, tracks[c.object], hand, c, grasp, release, prev_end_frame,
                                             next_a, dt, s)
        # reach: the first hand motion after the previous action that starts before the grasp
        reach_runs = [r for r in hand_runs if prev_end_frame <= r[0] <= g_frame]
        if reach_runs:
            refined = refine_boundary(times, hand, None, reach_runs[0][0], prev_end_frame, True, s, dt)
            reach_start = refine_hand(times, demo.hand, demo.torso, max(prev_end_t, refined), prev_end_frame,
                                      frame_at(times, grasp), False, dt, s)
            reach_start = max(prev_end_t, reach_start)
        else:
            reach_start = prev_end_t
        # retreat: the hand motion going on after the release, until the hand rests (or the next object moves)
        ret_runs = [r for r in hand_runs if r[1] > r_frame + int(round(0.3 / dt)) and r[0] < next_a]
        if ret_runs:
            rb = min(ret_runs[0][1], next_a)
            nxt = [r for r in hand_runs if r[0] > rb]
            limit = min(nxt[0][0] if nxt else n - 1, next_a)
            retreat_end = min(refine_boundary(times, hand, None, rb, limit, False, s, dt), float(times[limit]))
            retreat_end = refine_hand(times, demo.hand, None, retreat_end, frame_at(times, release), limit,
                                      True, dt, s)
        else:
            retreat_end = float(times[min(next_a, n - 1)])
        retreat_end = max(retreat_end, release)
        reach_start = min(reach_start, grasp)
        actions.append((c.object, reach_start, grasp, release, retreat_end))
        prev_end_frame, prev_end_t = frame_at(times, retreat_end), retreat_end
    return _assemble(demo, actions, s)


def _assemble(demo: Demonstration, actions: Sequence[tuple[str, float, float, float, float]],
              s: SegmentationSettings) -> SegmentedDemonstration:
    times = demo.times
    dt = float(np.median(np.diff(times)))
    w = max(2, int(round(s.rest_window_s / dt)))
    out = []
    for name, t_r, t_g, t_l, t_e in actions:
        g, r = frame_at(times, t_g), frame_at(times, t_l)
        before = _mean_state(demo, slice(max(0, g - w), max(g - 1, 1)))
        after = _mean_state(demo, slice(min(r + 2, len(times) - 1), min(r + 2 + w, len(times))))
        phases = {}
        for phase, (t0, t1) in zip(PHASE_NAMES, ((t_r, t_g), (t_g, t_l), (t_l, t_e)), strict=True):
            sel = (times >= t0 - 1e-9) & (times <= t1 + 1e-9)
            if sel.sum() < 2:
                i = frame_at(times, t0)
                sel = np.zeros(len(times), bool)
                sel[max(0, i - 1):i + 1] = True
            phases[phase] = PhaseData(times[sel].copy(), demo.hand[sel].copy(), demo.torso[sel].copy(),
                                      demo.objects[name][sel].copy())
        out.append(SegmentedAction(name, t_r, t_g, t_l, t_e, before, after, phases))
    first = frame_at(times, out[0].reach_start)
    last = frame_at(times, out[-1].retreat_end)
    initial = _mean_state(demo, slice(0, max(2, min(first, w))))
    final = _mean_state(demo, slice(max(last, len(times) - w), len(times)))
    return SegmentedDemonstration(demo, tuple(out), initial, final)
