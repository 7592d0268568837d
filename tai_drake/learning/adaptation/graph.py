"""The adaptation graph: the demonstration's phases subsampled to nodes.

Each phase (reach, manipulate, release) is subsampled to nodes ``node_spacing`` apart (at most
``MAX_NODES_PER_PHASE`` per phase; phase boundaries are shared nodes). Per node the program's decision variables
are the gripper position ``p_i`` (3) and the base pose ``x_i, y_i, yaw_i`` (bounded), plus one torso height per
action.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from tai_drake.learning.adaptation.config import (
    AdaptationConfig,
    SegmentedActionLike,
)
from tai_drake.poses import invert

_MIN_NODES_PER_PHASE = 3
MAX_NODES_PER_PHASE = 25


@dataclass(frozen=True, eq=False)
class Nodes:
    """The graph's nodes over the whole action; phase boundaries are shared nodes."""

    times: np.ndarray  # (N,)
    phase_slices: Mapping[str, slice]
    hand: np.ndarray  # (N, 4, 4)
    torso_xy: np.ndarray  # (N, 2)
    torso_yaw: np.ndarray  # (N,) unwrapped
    object: np.ndarray  # (N, 4, 4)
    phase_of: np.ndarray  # (N,) index into PHASES (boundary nodes: manipulate)


def interp_poses(t_src: np.ndarray, T: np.ndarray, t: np.ndarray) -> np.ndarray:
    t_src = np.asarray(t_src, float)
    T = np.asarray(T, float)
    out = np.tile(np.eye(4), (len(t), 1, 1))
    if len(t_src) == 1:
        out[:] = T[0]
        return out
    tc = np.clip(t, t_src[0], t_src[-1])
    for k in range(3):
        out[:, k, 3] = np.interp(tc, t_src, T[:, k, 3])
    out[:, :3, :3] = Slerp(t_src, Rotation.from_matrix(T[:, :3, :3]))(tc).as_matrix()
    return out


def _phase_times(times: np.ndarray, cfg: AdaptationConfig) -> np.ndarray:
    t0, t1 = float(times[0]), float(times[-1])
    n = int(np.clip(round((t1 - t0) / cfg.node_spacing) + 1, _MIN_NODES_PER_PHASE, MAX_NODES_PER_PHASE))
    return np.linspace(t0, t1, n)


def build_nodes(action: SegmentedActionLike, cfg: AdaptationConfig) -> Nodes:
    """Subsample the three phases to nodes and interpolate the human streams onto them.

    The two boundary nodes (grasp, release) belong to the manipulate phase and take its data and times; the
    reach ends and the release starts there.
    """
    man = action.phases["manipulate"]
    t_man = _phase_times(man.times, cfg)
    reach, rel = action.phases["reach"], action.phases["release"]
    t_reach = _phase_times(np.array([reach.times[0], t_man[0]]), cfg)[:-1]
    t_rel = _phase_times(np.array([t_man[-1], rel.times[-1]]), cfg)[1:]
    parts = [(reach, t_reach), (man, t_man), (rel, t_rel)]
    times = np.concatenate([t for _, t in parts])
    hand = np.concatenate([interp_poses(ph.times, ph.hand, t) for ph, t in parts])
    torso = np.concatenate([interp_poses(ph.times, ph.torso, t) for ph, t in parts])
    obj = np.concatenate([interp_poses(ph.times, ph.object, t) for ph, t in parts])
    n_r, n_m = len(t_reach), len(t_man)
    slices = {"reach": slice(0, n_r + 1), "manipulate": slice(n_r, n_r + n_m),
              "release": slice(n_r + n_m - 1, len(times))}
    phase_of = np.concatenate([np.zeros(n_r, int), np.ones(n_m, int), np.full(len(t_rel), 2)])
    yaw = np.unwrap(np.arctan2(torso[:, 1, 0], torso[:, 0, 0]))
    return Nodes(times, slices, hand, torso[:, :2, 3].copy(), yaw, obj, phase_of)


def human_grasp(action: SegmentedActionLike) -> np.ndarray:
    """``X_OH`` (4x4): the teacher's hand in the object frame at the grasp (end of the reach)."""
    reach = action.phases["reach"]
    return invert(np.asarray(reach.object[-1])) @ np.asarray(reach.hand[-1])
