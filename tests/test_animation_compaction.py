"""Compacting a recorded Meshcat animation: fewer keys, the same playback within the tolerance, still bodies
without tracks only where the scene already places them."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture()
def meshcat():
    """A fresh one per test: a Meshcat keeps its last animation (DeleteRecording does not remove it)."""
    from tai_drake.visualization.live_view import open_meshcat

    return open_meshcat(live=False)


def recorded_page(meshcat, frames: int = 640) -> str:
    """A StaticHtml page whose animation has a body on a curved, turning path ("/mover"), one that never
    moves and sits where the scene puts it ("/still"), and one held still away from its scene pose
    ("/parked")."""
    from pydrake.geometry import Box, MeshcatAnimation, Rgba
    from pydrake.math import RigidTransform, RollPitchYaw

    meshcat.Delete()
    for path in ("/mover", "/still", "/parked"):
        meshcat.SetObject(path, Box(0.1, 0.1, 0.1), Rgba(0.5, 0.5, 0.5, 1))
    X_still = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [1.0, 2.0, 0.5])
    meshcat.SetTransform("/still", X_still)
    meshcat.SetTransform("/parked", RigidTransform([0.0, 0.0, 0.0]))
    animation = MeshcatAnimation(64.0)
    for k in range(frames):
        s = k / (frames - 1)
        X = RigidTransform(RollPitchYaw(0.0, 0.3 * np.sin(3 * s), 2.0 * s), [np.cos(2 * s), np.sin(2 * s), 0.2 * s])
        animation.SetTransform(k, "/mover", X)
        animation.SetTransform(k, "/still", X_still)
        animation.SetTransform(k, "/parked", RigidTransform([0.5, 0.0, 0.0]))
    meshcat.SetAnimation(animation)
    return meshcat.StaticHtml()


def animation_of(page: str) -> dict:
    from tai_drake.visualization.animation_compaction import BLOB, decode_blob

    commands = [decode_blob(m.group(1)) for m in BLOB.finditer(page)]
    (animation,) = [c for c in commands if c.get("type") == "set_animation"]
    return {a["path"]: {t["name"]: t for t in a["clip"]["tracks"]} for a in animation["animations"]}


def played(track: dict, at: np.ndarray, quaternion: bool) -> np.ndarray:
    """The track's value at frames ``at`` as three.js interpolates it (lerp, or slerp the short way)."""
    times = np.array([k["time"] for k in track["keys"]], float)
    values = np.array([k["value"] for k in track["keys"]], float)
    out = []
    for t in at:
        i = min(max(int(np.searchsorted(times, t, side="right")) - 1, 0), len(times) - 2)
        s = (t - times[i]) / (times[i + 1] - times[i])
        a, b = values[i], values[i + 1]
        if quaternion:
            b = -b if a @ b < 0 else b
            w = np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))
            v = a if w < 1e-9 else (np.sin((1 - s) * w) * a + np.sin(s * w) * b) / np.sin(w)
            out.append(v / np.linalg.norm(v))
        else:
            out.append((1 - s) * a + s * b)
    return np.array(out)


def test_compacted_animation_plays_within_the_tolerance_with_far_fewer_keys(meshcat):
    from tai_drake.visualization.animation_compaction import Tolerance, compact_page

    page = recorded_page(meshcat)
    tolerance = Tolerance(position_m=0.001, angle_rad=0.005)
    compacted, stats = compact_page(page, tolerance)
    before, after = animation_of(page), animation_of(compacted)
    assert stats.bodies == 3 and stats.still_bodies == 1
    assert stats.keys_after < stats.keys_before / 5 and stats.bytes_after < stats.bytes_before
    assert "/still" not in after  # the scene's transform already places it
    assert "/parked" in after  # held still, but not where the scene put it: it keeps its (two-key) track
    assert all(len(t["keys"]) == 2 for t in after["/parked"].values())
    frames = np.array([k["time"] for k in before["/mover"][".position"]["keys"]], float)
    recorded_p = np.array([k["value"] for k in before["/mover"][".position"]["keys"]])
    recorded_q = np.array([k["value"] for k in before["/mover"][".quaternion"]["keys"]])
    p = played(after["/mover"][".position"], frames, quaternion=False)
    q = played(after["/mover"][".quaternion"], frames, quaternion=True)
    assert np.linalg.norm(p - recorded_p, axis=1).max() <= tolerance.position_m * 1.01
    angle = 2 * np.arccos(np.clip(np.abs(np.sum(q * recorded_q, axis=1)), 0, 1))
    assert angle.max() <= tolerance.angle_rad * 1.01
    assert len(after["/mover"][".position"]["keys"]) > 5  # a curve needs more than its ends


def test_a_page_without_animation_is_unchanged(meshcat):
    from pydrake.geometry import Rgba, Sphere

    from tai_drake.visualization.animation_compaction import compact_page

    meshcat.SetObject("/ball", Sphere(0.1), Rgba(1, 0, 0, 1))
    page = meshcat.StaticHtml()
    assert compact_page(page) == (page, None)


def test_task_camera_sees_the_robot_and_the_objects():
    """The eye stands back from the target by at least the scene's extent and looks down on it."""
    from tai_drake.visualization.replay_page import task_camera

    points = np.array([[0.85, 0.0, 0.0], [0.72, 0.08, 0.72], [0.7, 0.4, 0.72]])
    view = task_camera((0.0, 0.0), points)
    eye, target = np.array(view.eye), np.array(view.target)
    assert 0.0 < target[0] < 0.85 and target[2] == pytest.approx(0.7)
    assert eye[2] > target[2] + 0.5
    assert np.linalg.norm(eye - target) > np.linalg.norm(points - target, axis=1).max() + 0.6


def test_an_animation_in_another_layout_is_left_alone():
    """A set_animation message this module does not know the layout of (a future Meshcat's) is kept as is."""
    import base64

    import msgpack

    from tai_drake.visualization.animation_compaction import compact_page

    blob = base64.b64encode(msgpack.packb({"type": "set_animation", "clips": [1, 2]})).decode()
    page = f'<html><body><script>fetch("data:application/octet-binary;base64,{blob}")</script></body></html>'
    assert compact_page(page) == (page, None)
