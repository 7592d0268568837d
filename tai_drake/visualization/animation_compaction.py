"""A recorded Meshcat animation cut to the keyframes its playback needs.

``MeshcatVisualizer`` records every geometry frame at every publish (1/64 s by default), moving or not, as
double-precision keys. Three.js interpolates between keys (positions linearly, quaternions by slerp), so
a key that interpolation reproduces within a tolerance adds bytes and nothing to see. This module rewrites
the ``set_animation`` command of a ``Meshcat.StaticHtml()`` page: the bodies that never move lose their
tracks (the scene already places them), each track keeps only the keys that interpolation needs to stay
within the tolerance (Ramer-Douglas-Peucker over time), and values are stored as single floats.
Drake offers no reader for a recorded ``MeshcatAnimation``, so the page's own msgpack message is the
source: decoded, reduced and encoded again in Meshcat's format; nothing else on the page changes.
"""

from __future__ import annotations

import base64
import re
from collections.abc import Callable
from dataclasses import dataclass

import msgpack
import numpy as np

BLOB = re.compile(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)")


@dataclass(frozen=True)
class Tolerance:
    """How far the compacted playback may stray from the recording: position (m) and rotation (rad) of
    every body's frame at every recorded key."""
    position_m: float = 0.001
    angle_rad: float = 0.005


@dataclass(frozen=True)
class CompactionStats:
    """What the compaction kept of the recording."""
    bodies: int  # animated scene paths in the recording
    still_bodies: int  # of those, paths whose pose never changed (their tracks dropped)
    keys_before: int
    keys_after: int
    bytes_before: int  # the page's length before and after
    bytes_after: int


def compact_page(html: str, tolerance: Tolerance | None = None,
                 progress: Callable[[int, int], None] | None = None) -> tuple[str, CompactionStats | None]:
    """``html`` (a StaticHtml page) with its animation compacted; stats None when the page has none.
    ``progress(done, total)`` as it goes through the animated bodies."""
    tolerance = tolerance or Tolerance()
    commands = [(m, decode_blob(m.group(1))) for m in BLOB.finditer(html)]
    placed = {c["path"]: c["matrix"] for _, c in commands if c.get("type") == "set_transform"}
    for match, command in commands:
        if command.get("type") != "set_animation":
            continue
        try:
            compacted, stats = _compact_command(command, placed, tolerance, progress)
        except (KeyError, TypeError, ValueError):  # not the message layout this reads: leave the page as it is
            return html, None
        blob = base64.b64encode(msgpack.packb(compacted, use_single_float=True)).decode("ascii")
        page = html[:match.start(1)] + blob + html[match.end(1):]
        return page, CompactionStats(stats[0], stats[1], stats[2], stats[3], len(html), len(page))
    return html, None


def decode_blob(blob: str) -> dict:
    """One base64 msgpack Meshcat command of a replay page (``BLOB`` finds them), or {} if it is none."""
    try:
        command = msgpack.unpackb(base64.b64decode(blob), strict_map_key=False)
    except (ValueError, msgpack.UnpackException):
        return {}
    return command if isinstance(command, dict) else {}


def _compact_command(command: dict, placed: dict, tolerance: Tolerance,
                     progress: Callable[[int, int], None] | None) -> tuple[dict, tuple[int, int, int, int]]:
    """The set_animation command reduced; (bodies, still bodies, keys before, keys after)."""
    animations, kept, before, after = command["animations"], [], 0, 0
    for done, animation in enumerate(animations, 1):
        if progress is not None:
            progress(done, len(animations))
        tracks = animation["clip"]["tracks"]
        before += sum(len(t["keys"]) for t in tracks)
        if _still_and_placed(animation["path"], tracks, placed, tolerance):
            continue
        clip = dict(animation["clip"], tracks=[_reduced_track(t, tolerance) for t in tracks])
        after += sum(len(t["keys"]) for t in clip["tracks"])
        kept.append(dict(animation, clip=clip))
    still = len(animations) - len(kept)
    return dict(command, animations=kept), (len(animations), still, before, after)


def _still_and_placed(path: str, tracks: list[dict], placed: dict, tolerance: Tolerance) -> bool:
    """The scene's own transform of ``path`` puts the body within ``tolerance`` of every recorded key, so it
    shows the same without a track (a table, a box that only settled by a fraction of a millimetre)."""
    values = {t["name"]: np.asarray([k["value"] for k in t["keys"]], float) for t in tracks}
    if path not in placed or set(values) != {".position", ".quaternion"}:
        return False
    X = np.asarray(placed[path], float).reshape(4, 4).T  # Meshcat's matrices are column-major
    far = np.linalg.norm(values[".position"] - X[:3, 3], axis=1).max(initial=0.0) > tolerance.position_m
    q = _quaternion_xyzw(X[:3, :3])
    dots = np.abs(values[".quaternion"] @ q) / np.linalg.norm(values[".quaternion"], axis=1)
    turned = (2 * np.arccos(np.clip(dots, 0.0, 1.0))).max(initial=0.0) > tolerance.angle_rad
    return not (far or turned)


def _quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    from pydrake.math import RotationMatrix

    q = RotationMatrix(R).ToQuaternion()
    return np.array([q.x(), q.y(), q.z(), q.w()])


def _reduced_track(track: dict, tolerance: Tolerance) -> dict:
    """A position or quaternion track with the keys interpolation needs; other tracks (visibility,
    opacity) unchanged."""
    keys = track["keys"]
    kind = {"vector3": "position", "quaternion": "quaternion"}.get(track.get("type"))
    if kind is None or len(keys) < 3:
        return track
    times = np.asarray([k["time"] for k in keys], float)
    values = np.asarray([k["value"] for k in keys], float)
    tol = tolerance.angle_rad if kind == "quaternion" else tolerance.position_m
    keep = needed_keys(times, values, tol, quaternion=kind == "quaternion")
    return dict(track, keys=[k for k, needed in zip(keys, keep, strict=True) if needed])


def needed_keys(times: np.ndarray, values: np.ndarray, tol: float, *, quaternion: bool) -> np.ndarray:
    """Mask of the keys to keep so that interpolating between kept keys reproduces every key within
    ``tol`` (m, or rad of rotation for quaternions in Meshcat's x, y, z, w order): the first and last key,
    and recursively the worst-reproduced key of any span that misses."""
    keep = np.zeros(len(times), bool)
    keep[[0, -1]] = True
    spans = [(0, len(times) - 1)]
    while spans:
        a, b = spans.pop()
        if b - a < 2:
            continue
        error = _interpolation_error(times, values, a, b, quaternion)
        worst = int(np.argmax(error))
        if error[worst] > tol:
            k = a + 1 + worst
            keep[k] = True
            spans += [(a, k), (k, b)]
    return keep


def _interpolation_error(times, values, a: int, b: int, quaternion: bool) -> np.ndarray:
    """Distance of keys a+1 .. b-1 from the interpolation between keys a and b, as three.js does it."""
    s = ((times[a + 1:b] - times[a]) / (times[b] - times[a]))[:, None]
    inner = values[a + 1:b]
    if not quaternion:
        return np.linalg.norm((1 - s) * values[a] + s * values[b] - inner, axis=1)
    qa, qb = values[a] / np.linalg.norm(values[a]), values[b] / np.linalg.norm(values[b])
    if qa @ qb < 0:  # three.js slerps the short way round
        qb = -qb
    omega = np.arccos(np.clip(qa @ qb, -1.0, 1.0))
    if omega < 1e-9:
        q = np.repeat(qa[None], len(inner), axis=0)
    else:
        q = (np.sin((1 - s) * omega) * qa + np.sin(s * omega) * qb) / np.sin(omega)
    inner = inner / np.linalg.norm(inner, axis=1, keepdims=True)
    return 2 * np.arccos(np.clip(np.abs(np.sum(q * inner, axis=1)), 0.0, 1.0))
