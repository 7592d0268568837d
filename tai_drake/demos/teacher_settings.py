"""The simulated teacher's settings (human motion, tracker noise) and the error it raises."""

from __future__ import annotations

from dataclasses import dataclass


class GenerationError(ValueError):
    """The teacher cannot produce a valid demonstration (infeasible scenario, bad request)."""


@dataclass(frozen=True)
class TeacherSettings:
    """Human motion and tracker noise. Defaults follow the brief: 30 Hz, mm-level noise, ~1 % dropouts."""

    frame_rate: float = 30.0
    walk_speed: tuple[float, float] = (0.8, 1.0)  # peak torso speed, m/s
    hand_speed: tuple[float, float] = (0.6, 1.0)  # peak hand speed while reaching, m/s
    carry_speed: tuple[float, float] = (0.5, 0.8)  # peak object speed, m/s
    stand_distance: float = 0.45  # torso to grasp point, horizontal
    torso_height: tuple[float, float] = (1.25, 1.40)
    noise: bool = True
    sigma_object: float = 0.003
    sigma_hand: float = 0.005
    sigma_torso: float = 0.004
    sigma_rot_object_deg: float = 1.0
    sigma_rot_hand_deg: float = 1.5
    sigma_rot_torso_deg: float = 1.0
    drift_position: float = 0.0015  # amplitude of the low-frequency jitter, m
    drift_rotation_deg: float = 0.3
    dropout_rate: float = 0.004  # per frame and stream: start of a 1-3 frame dropout (~0.8 % of frames lost)
    max_goal_attempts: int = 60
    max_demo_attempts: int = 20



DEFAULT_SETTINGS = TeacherSettings()  # frozen: one shared default for every function's ``settings``
