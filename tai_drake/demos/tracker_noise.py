"""The tracker the simulated teacher is observed through: white and low-frequency pose noise, short
dropouts and per-frame confidences, as a markerless tracking pipeline would record a demonstration."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from tai_drake.demos.format import HAND, MAX_DROPOUT_FRAMES, TORSO, Demonstration
from tai_drake.demos.human_motion import Streams
from tai_drake.demos.teacher_settings import TeacherSettings
from tai_drake.scenario import Scenario


def noisy(T: np.ndarray, times: np.ndarray, sigma: float, sigma_rot: float, drift: float, drift_rot: float,
           rng: np.random.Generator, yaw_only: bool = False) -> np.ndarray:
    """Tracker noise: white position/orientation noise plus a slow sinusoidal wander."""
    n = len(T)
    out = T.copy()

    def wander(amplitude, dims):
        f = rng.uniform(0.15, 0.8, (dims, 2))
        ph = rng.uniform(0, 2 * np.pi, (dims, 2))
        return amplitude * 0.5 * np.sum(np.sin(2 * np.pi * f[None] * times[:, None, None] + ph[None]), axis=2)

    out[:, :3, 3] += rng.normal(0.0, sigma, (n, 3)) + wander(drift, 3)
    if yaw_only:
        dyaw = rng.normal(0.0, sigma_rot, n) + wander(drift_rot, 1)[:, 0]
        rv = np.zeros((n, 3))
        rv[:, 2] = dyaw
    else:
        rv = rng.normal(0.0, sigma_rot, (n, 3)) + wander(drift_rot, 3)
    out[:, :3, :3] = T[:, :3, :3] @ Rotation.from_rotvec(rv).as_matrix()
    return out


def dropouts(n: int, rate: float, rng: np.random.Generator) -> np.ndarray:
    """Untracked frames: runs of 1-3, never merged into a run longer than the loader interpolates."""
    dropped = np.zeros(n, bool)
    starts = np.flatnonzero(rng.random(n) < rate)
    lengths = rng.integers(1, 4, len(starts))
    for a, k in zip(starts, lengths, strict=True):
        if 3 <= a < n - 6:
            lo, hi = a, a + k
            while lo > 0 and dropped[lo - 1]:
                lo -= 1
            while hi < n and dropped[hi]:
                hi += 1
            if hi - lo <= MAX_DROPOUT_FRAMES:
                dropped[a:a + k] = True
    return dropped



def observe(scenario: Scenario, times: np.ndarray, streams: Streams, rng: np.random.Generator,
             s: TeacherSettings, source: str) -> tuple[Demonstration, dict[str, np.ndarray]]:
    names = scenario.object_names
    n = len(times)
    objects, dropped, conf = {}, {}, {}
    deg = np.radians
    for name in (*names, HAND, TORSO):
        T = streams[name]
        if s.noise:
            if name == HAND:
                T = noisy(T, times, s.sigma_hand, deg(s.sigma_rot_hand_deg), s.drift_position,
                           deg(s.drift_rotation_deg), rng)
            elif name == TORSO:
                T = noisy(T, times, s.sigma_torso, deg(s.sigma_rot_torso_deg), s.drift_position,
                           deg(s.drift_rotation_deg), rng, yaw_only=True)
            else:
                T = noisy(T, times, s.sigma_object, deg(s.sigma_rot_object_deg), s.drift_position,
                           deg(s.drift_rotation_deg), rng)
            dropped[name] = dropouts(n, s.dropout_rate, rng)
            conf[name] = np.where(dropped[name], 0.0, np.clip(rng.normal(0.93, 0.03, n), 0.0, 1.0))
        if name in names:
            objects[name] = T
        elif name == HAND:
            hand = T
        else:
            torso = T
    meta = {"source": source, "frame_rate": s.frame_rate, "hand_frame": "palm centre, +z out of the palm, "
            "+x along the fingers", "torso_frame": "chest, upright, +x facing"}
    models = {o.name: o.model for o in scenario.objects}
    demo = Demonstration(scenario.name, names, models, times, objects, hand, torso,
                         conf if s.noise else None, meta)
    return demo, dropped


