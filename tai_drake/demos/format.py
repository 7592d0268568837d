"""The demonstration file format: one versioned JSON file per demonstration.

A tracking pipeline (or the simulated teacher) writes what it saw: per frame the 6-DoF pose of every tracked
object, of the teacher's hand and of the torso (position + heading), each as ``[x, y, z, qw, qx, qy, qz]``
or ``null`` when the tracker lost it. Loading is strict, because everything downstream (segmentation, Psi,
the action models) silently learns garbage from a bad file: every problem is reported with the file, the
frame index and the field. Short tracking dropouts are repaired (and reported), long ones are errors.

Layout (columnar: one list per stream, one entry per frame)::

    {"format": "tai_drake.demonstration/1", "task": ..., "objects": [names], "models": {name: url},
     "units": "m, s, quaternion wxyz", "source": ..., "frame_rate": 30.0, "meta": {...},
     "times": [t0, t1, ...],
     "streams": {"objects": {name: [pose|null, ...]}, "hand": [...], "torso": [...]},
     "confidence": {stream: [c0, c1, ...]}            # optional; stream = object name, "hand" or "torso"
    }
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from tai_drake.atomic_files import write_json_atomic as _write_json_atomic
from tai_drake.poses import matrices_from_pq, quat_wxyz_from_matrices
from tai_drake.text_input import not_utf8

FORMAT = "tai_drake.demonstration/1"
UNITS = "m, s, quaternion wxyz"
#: A quaternion whose norm is further than this from 1 is corrupt data, not rounding.
QUAT_NORM_TOLERANCE = 0.05
MAX_POSITION_M = 100.0  # a tracked position farther from the origin is a unit or tracking error
#: Longest run of untracked frames that is interpolated; longer gaps are too long to guess.
MAX_DROPOUT_FRAMES = 5
POSITION_DECIMALS = 5
QUATERNION_DECIMALS = 6
TIME_DECIMALS = 6
CONFIDENCE_DECIMALS = 3
HAND = "hand"
TORSO = "torso"


class DemonstrationError(ValueError):
    """A bad demonstration file; the message names the file, the frame (if any) and the field."""

    def __init__(self, file: str | Path, field: str, problem: str, frame: int | None = None):
        self.file, self.field, self.problem, self.frame = str(file), field, problem, frame
        where = [self.file]
        if frame is not None:
            where.append(f"frame {frame}")
        if field:
            where.append(field)
        super().__init__(": ".join(where) + ": " + problem)


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One demonstration: ``times`` (F,), world poses ``(F, 4, 4)`` per object, of the hand and of the torso.

    The torso pose is yaw-only (upright). ``confidence`` maps a stream name (object, ``hand``, ``torso``)
    to ``(F,)`` tracker confidences in [0, 1].
    """

    task: str
    object_names: tuple[str, ...]
    models: Mapping[str, str]
    times: np.ndarray
    objects: Mapping[str, np.ndarray]
    hand: np.ndarray
    torso: np.ndarray
    confidence: Mapping[str, np.ndarray] | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return len(self.times)

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if len(self.times) else 0.0


@dataclass(frozen=True)
class Dropout:
    """A run of untracked frames ``[start, stop)`` of one stream that loading filled in."""

    stream: str
    start: int
    stop: int


@dataclass(frozen=True)
class LoadReport:
    """What loading repaired: interpolated dropouts and how many near-unit quaternions were normalised."""

    file: str
    dropouts: tuple[Dropout, ...] = ()
    normalised: int = 0

    def summary(self) -> str:
        if not self.dropouts and not self.normalised:
            return f"{self.file}: clean"
        gaps = ", ".join(f"{d.stream}[{d.start}:{d.stop}]" for d in self.dropouts)
        return f"{self.file}: {len(self.dropouts)} dropouts interpolated ({gaps}); {self.normalised} quaternions normalised"


# ------------------------------------------------------------------------------------------- writing


def _pose_rows(T: np.ndarray) -> list:
    p = np.round(T[:, :3, 3], POSITION_DECIMALS)
    q = np.round(quat_wxyz_from_matrices(T[:, :3, :3]), QUATERNION_DECIMALS)
    return [[*map(float, a), *map(float, b)] for a, b in zip(p, q, strict=True)]


def _stream_json(T: np.ndarray, valid: np.ndarray | None) -> list:
    rows = _pose_rows(np.asarray(T, float))
    if valid is not None:
        rows = [r if ok else None for r, ok in zip(rows, valid, strict=True)]
    return rows


def demonstration_to_json(demo: Demonstration, dropped: Mapping[str, np.ndarray] | None = None) -> dict:
    """The JSON document of ``demo``; ``dropped[stream]`` (F,) bool marks frames written as ``null``."""
    dropped = dropped or {}

    def valid(name):
        return None if name not in dropped else ~np.asarray(dropped[name], bool)

    doc: dict[str, Any] = {
        "format": FORMAT,
        "task": demo.task,
        "objects": list(demo.object_names),
        "models": {n: demo.models[n] for n in demo.object_names if n in demo.models},
        "units": UNITS,
        "source": str(demo.meta.get("source", "")),
        "frame_rate": float(demo.meta.get("frame_rate", _frame_rate(demo.times))),
        "meta": {k: v for k, v in demo.meta.items() if k not in ("source", "frame_rate")},
        "times": [float(t) for t in np.round(demo.times, TIME_DECIMALS)],
        "streams": {
            "objects": {n: _stream_json(demo.objects[n], valid(n)) for n in demo.object_names},
            HAND: _stream_json(demo.hand, valid(HAND)),
            TORSO: _stream_json(demo.torso, valid(TORSO)),
        },
    }
    if demo.confidence is not None:
        doc["confidence"] = {k: [float(c) for c in np.round(v, CONFIDENCE_DECIMALS)]
                             for k, v in demo.confidence.items()}
    return doc


def _frame_rate(times: np.ndarray) -> float:
    return float(round(1.0 / np.median(np.diff(times)), 6)) if len(times) > 1 else 0.0


def write_json_atomic(path: str | Path, doc: Any) -> None:
    """Compact JSON written atomically (the demonstration files' byte layout)."""
    _write_json_atomic(path, doc, compact=True)


def write_demonstration(path: str | Path, demo: Demonstration,
                        dropped: Mapping[str, np.ndarray] | None = None) -> None:
    """Write ``demo`` atomically; frames flagged in ``dropped[stream]`` are written as ``null``."""
    write_json_atomic(path, demonstration_to_json(demo, dropped))


# ------------------------------------------------------------------------------------------- loading


def _finite_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _parse_stream(rows, field: str, n: int, file: str) -> tuple[np.ndarray, list[Dropout], int]:
    """``(F, 4, 4)`` poses of one stream with short null runs interpolated."""
    if not isinstance(rows, list):
        raise DemonstrationError(file, field, f"expected a list of poses, got {type(rows).__name__}")
    if len(rows) != n:
        raise DemonstrationError(file, field, f"has {len(rows)} frames but 'times' has {n} (streams of unequal length)",
                                 frame=min(len(rows), n))
    p = np.zeros((n, 3))
    q = np.zeros((n, 4))
    present = np.zeros(n, bool)
    normalised = 0
    for i, r in enumerate(rows):
        if r is None:
            continue
        if not isinstance(r, list) or len(r) != 7:
            raise DemonstrationError(file, field, "expected [x, y, z, qw, qx, qy, qz] or null", frame=i)
        for k, v in enumerate(r):
            if v is None or isinstance(v, str) or not _finite_number(v):
                what = "position" if k < 3 else "quaternion"
                raise DemonstrationError(file, field, f"{what} value {v!r} is not a finite number (NaN/inf)", frame=i)
        if any(abs(v) > MAX_POSITION_M for v in r[:3]):
            raise DemonstrationError(file, field, f"position {r[:3]} lies over {MAX_POSITION_M:g} m from the "
                                     "origin (positions are in m)", frame=i)
        norm = math.sqrt(sum(v * v for v in r[3:]))
        if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
            raise DemonstrationError(file, field, f"quaternion norm {norm:.4f} is far from 1", frame=i)
        if abs(norm - 1.0) > 1e-6:
            normalised += 1
        p[i] = r[:3]
        q[i] = np.asarray(r[3:]) / norm
        present[i] = True
    dropouts = _fill_dropouts(p, q, present, field, file)
    return matrices_from_pq(p, q), dropouts, normalised


def _fill_dropouts(p: np.ndarray, q: np.ndarray, present: np.ndarray, field: str, file: str) -> list[Dropout]:
    """Interpolate runs of missing frames in place: linear position, slerp rotation; ends hold the nearest."""
    n = len(present)
    if not present.any():
        raise DemonstrationError(file, field, "stream has no tracked frame", frame=0)
    out: list[Dropout] = []
    i = 0
    while i < n:
        if present[i]:
            i += 1
            continue
        j = i
        while j < n and not present[j]:
            j += 1
        if j - i > MAX_DROPOUT_FRAMES:
            raise DemonstrationError(
                file, field, f"{j - i} consecutive untracked frames (at most {MAX_DROPOUT_FRAMES} are interpolated)",
                frame=i)
        a, b = i - 1, j  # neighbours that were tracked (may be off the ends)
        if a < 0:
            p[i:j], q[i:j] = p[b], q[b]
        elif b >= n:
            p[i:j], q[i:j] = p[a], q[a]
        else:
            s = (np.arange(i, j) - a) / (b - a)
            p[i:j] = p[a] + s[:, None] * (p[b] - p[a])
            key = Rotation.from_quat(np.stack([q[a], q[b]])[:, [1, 2, 3, 0]])
            q[i:j] = Slerp([0.0, 1.0], key)(s).as_quat()[:, [3, 0, 1, 2]]
        out.append(Dropout(field.rsplit(".", 1)[-1], i, j))
        i = j
    return out


def _yaw_only(T: np.ndarray) -> np.ndarray:
    """Project poses onto upright ones (keep the heading of the x axis)."""
    yaw = np.arctan2(T[:, 1, 0], T[:, 0, 0])
    out = T.copy()
    c, s = np.cos(yaw), np.sin(yaw)
    out[:, :3, :3] = 0.0
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1], out[:, 2, 2] = c, -s, s, c, 1.0
    return out


def _parse_confidence(conf: Any, names: list[str], n: int, file: str) -> dict[str, np.ndarray] | None:
    """The optional per-stream confidences: one finite number per frame of a named stream."""
    if conf is None:
        return None
    if not isinstance(conf, dict):
        raise DemonstrationError(file, "confidence", "expected a mapping stream -> list of numbers")
    confidence = {}
    for key, values in conf.items():
        if key not in names and key not in (HAND, TORSO):
            raise DemonstrationError(file, f"confidence.{key}", "unknown stream")
        if not isinstance(values, list) or len(values) != n:
            got = len(values) if isinstance(values, list) else 0
            raise DemonstrationError(file, f"confidence.{key}",
                                     f"has {got} frames but 'times' has {n} (streams of unequal length)",
                                     frame=min(got, n))
        for i, v in enumerate(values):
            if not _finite_number(v):
                raise DemonstrationError(file, f"confidence.{key}", f"{v!r} is not a finite number", frame=i)
        confidence[key] = np.asarray(values, float)
    return confidence


def demonstration_from_json(doc: Any, file: str = "<memory>") -> tuple[Demonstration, LoadReport]:
    """Validate a parsed JSON document and build the Demonstration (see :func:`load_demonstration`)."""
    if not isinstance(doc, dict):
        raise DemonstrationError(file, "", "expected a JSON object at the top level")
    version = doc.get("format")
    if version != FORMAT:
        raise DemonstrationError(file, "format", f"unknown format version {version!r} (expected {FORMAT!r})")
    names = doc.get("objects")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise DemonstrationError(file, "objects", "expected a list of object names")
    times_raw = doc.get("times")
    if not isinstance(times_raw, list) or len(times_raw) < 2:
        raise DemonstrationError(file, "times", "expected a list of at least two frame times")
    for i, t in enumerate(times_raw):
        if not _finite_number(t):
            raise DemonstrationError(file, "times", f"time {t!r} is not a finite number (NaN/inf)", frame=i)
        if i and t <= times_raw[i - 1]:
            raise DemonstrationError(file, "times", f"non-monotonic time: {t} after {times_raw[i - 1]}", frame=i)
    times = np.asarray(times_raw, float)
    n = len(times)
    streams = doc.get("streams")
    if not isinstance(streams, dict):
        raise DemonstrationError(file, "streams", "missing (expected objects, hand and torso streams)")
    obj_streams = streams.get("objects")
    if not isinstance(obj_streams, dict):
        raise DemonstrationError(file, "streams.objects", "missing (expected a mapping object name -> poses)")
    dropouts: list[Dropout] = []
    normalised = 0
    objects: dict[str, np.ndarray] = {}
    for name in names:
        if name not in obj_streams:
            raise DemonstrationError(file, f"streams.objects.{name}",
                                     "missing object: named in 'objects' but has no stream")
        objects[name], d, k = _parse_stream(obj_streams[name], f"streams.objects.{name}", n, file)
        dropouts += d
        normalised += k
    for extra in obj_streams:
        if extra not in names:
            raise DemonstrationError(file, f"streams.objects.{extra}", "stream of an object not named in 'objects'")
    parsed = {}
    for key in (HAND, TORSO):
        if key not in streams:
            raise DemonstrationError(file, f"streams.{key}", "missing stream")
        parsed[key], d, k = _parse_stream(streams[key], f"streams.{key}", n, file)
        dropouts += d
        normalised += k
    confidence = _parse_confidence(doc.get("confidence"), names, n, file)
    models = doc.get("models") or {}
    if not isinstance(models, dict) or not all(isinstance(v, str) for v in models.values()):
        raise DemonstrationError(file, "models", "expected a mapping object name -> model URL")
    for key in ("task", "source"):
        if not isinstance(doc.get(key, ""), str):
            raise DemonstrationError(file, key, f"expected a string, got {doc[key]!r:.60}")
    rate = doc.get("frame_rate", _frame_rate(times))
    if not (_finite_number(rate) and rate > 0):
        raise DemonstrationError(file, "frame_rate", f"expected a positive number (Hz), got {rate!r:.60}")
    raw_meta = doc.get("meta") or {}
    if not isinstance(raw_meta, dict):
        raise DemonstrationError(file, "meta", f"expected a mapping of notes, got {raw_meta!r:.60}")
    meta = dict(raw_meta)
    meta["source"] = doc.get("source", "")
    meta["frame_rate"] = rate
    demo = Demonstration(str(doc.get("task", "")), tuple(names), dict(models), times, objects,
                         parsed[HAND], _yaw_only(parsed[TORSO]), confidence, meta)
    return demo, LoadReport(file, tuple(dropouts), normalised)


def load_demonstration(path: str | Path) -> tuple[Demonstration, LoadReport]:
    """Read, validate and repair one demonstration file; raises DemonstrationError naming file, frame, field."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DemonstrationError(path, "", "demonstration file not found") from None
    except IsADirectoryError:
        raise DemonstrationError(path, "", "is a directory, not a demonstration file") from None
    except UnicodeDecodeError as e:
        raise DemonstrationError(path, "", f"{not_utf8(e)}: JSON files are UTF-8") from None
    except OSError as e:
        raise DemonstrationError(path, "", f"cannot read the file ({e.strerror})") from None
    try:
        doc = json.loads(text, parse_constant=lambda c: float(c))
    except json.JSONDecodeError as e:
        raise DemonstrationError(path, f"line {e.lineno}", f"not valid JSON ({e.msg})") from None
    except RecursionError:
        raise DemonstrationError(path, "", "not valid JSON (nested too deeply)") from None
    return demonstration_from_json(doc, str(path))
