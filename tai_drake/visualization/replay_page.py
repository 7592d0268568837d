"""The replay as one HTML file: Meshcat's StaticHtml with a camera on the task, a compacted animation, a
legend of the overlays' colours, and Meshcat's controls opened on the animation.

Drake writes the scene, the camera (``Meshcat.SetCameraPose``) and the recording; this module adds only
what Meshcat has no API for: the legend (a small fixed ``<div>``) and opening the controls panel, which
Meshcat's page starts closed (the Animations folder inside it opens when the recording loads).
"""

from __future__ import annotations

import html as html_text
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, Rgba

from tai_drake.atomic_files import write_text_atomic
from tai_drake.visualization.animation_compaction import CompactionStats, Tolerance, compact_page

LEGEND_ID = "tai-drake-legend"
FIELD_OF_VIEW_DEG = 75.0  # Meshcat's default perspective camera


@dataclass(frozen=True)
class LegendEntry:
    """One colour of the drawings and what it shows."""
    rgba: Rgba
    label: str


@dataclass(frozen=True)
class CameraView:
    """Where Meshcat's camera stands and what it looks at (world frame, m)."""
    eye: tuple[float, float, float]
    target: tuple[float, float, float]


@dataclass(frozen=True)
class ReplayFile:
    """A written replay: where, how large, and what compacting its animation kept (None: no animation)."""
    path: Path
    bytes: int
    compaction: CompactionStats | None


def task_camera(robot_xy: Sequence[float], points: np.ndarray, *, height: float = 0.7,
                margin: float = 0.6) -> CameraView:
    """A view of the robot and the task from ahead of the robot and to its right, above the table:
    far enough back that the robot and a ``margin`` (m: furniture extends beyond its frame, the robot
    drives about) round every one of ``points`` (N x 3, the objects' frames) fit in Meshcat's view."""
    points = np.asarray(points, float).reshape(-1, 3)
    robot = np.array([robot_xy[0], robot_xy[1], height])
    everything = np.vstack([points, robot, robot + [0.0, 0.0, 0.7]])  # the robot stands ~1.4 m tall
    target = (everything.min(axis=0) + everything.max(axis=0)) / 2
    target[2] = height
    forward = target[:2] - robot[:2]
    forward = forward / np.linalg.norm(forward) if np.linalg.norm(forward) > 1e-6 else np.array([1.0, 0.0])
    right = np.array([forward[1], -forward[0]])
    direction = np.array([*(right + 0.8 * forward), 1.0])
    direction /= np.linalg.norm(direction)
    radius = np.linalg.norm(everything - target, axis=1).max() + margin
    distance = radius / np.sin(np.radians(FIELD_OF_VIEW_DEG) / 2)
    eye = target + distance * direction
    return CameraView(tuple(float(v) for v in eye), tuple(float(v) for v in target))


def show_camera(meshcat: Meshcat, view: CameraView) -> None:
    """Point Meshcat's camera (the live view and every later StaticHtml) at ``view``."""
    meshcat.SetCameraPose(np.asarray(view.eye), np.asarray(view.target))


def write_replay_page(meshcat: Meshcat, path: str | os.PathLike, legend: Sequence[LegendEntry] = (), *,
                      title: str = "", tolerance: Tolerance | None = None,
                      progress: Callable[[str], None] | None = None) -> ReplayFile:
    """What Meshcat shows, as one self-contained HTML file with the animation compacted (within
    ``tolerance``), ``legend`` drawn in a corner and the controls open; ``progress(msg)`` as it goes."""
    say = progress or (lambda _msg: None)
    t = time.perf_counter()
    say("replay: collecting the scene and recording from Meshcat")
    page = meshcat.StaticHtml()
    say(f"replay: compacting the recorded animation ({len(page) / 1e6:.1f} MB page)")
    page, stats = compact_page(page, tolerance or Tolerance(),
                               lambda done, total: say(f"replay: compacting the animation, body {done} of {total}"))
    page = _with_overlay(page, legend, title)
    say(f"replay: writing {len(page) / 1e6:.1f} MB")
    written = write_text_atomic(path, page)
    size = written.stat().st_size
    say(f"replay: {size / 1e6:.2f} MB written in {time.perf_counter() - t:.1f} s"
        + ("" if stats is None else f" (animation keys {stats.keys_before} -> {stats.keys_after})"))
    return ReplayFile(written, size, stats)


def _css(rgba: Rgba) -> str:
    return f"rgba({round(rgba.r() * 255)}, {round(rgba.g() * 255)}, {round(rgba.b() * 255)}, {max(rgba.a(), 0.6):.2f})"


def legend_html(legend: Sequence[LegendEntry], title: str = "") -> str:
    """The legend box: a swatch and a label per entry, below an optional title."""
    rows = "".join(f'<div><span style="display:inline-block;width:12px;height:12px;margin-right:6px;'
                   f'vertical-align:middle;background:{_css(e.rgba)}"></span>{html_text.escape(e.label)}</div>'
                   for e in legend)
    head = f"<div style=\"font-weight:bold;margin-bottom:4px\">{html_text.escape(title)}</div>" if title else ""
    return (f'<div id="{LEGEND_ID}" style="position:fixed;left:10px;bottom:10px;z-index:10;padding:6px 10px;'
            'background:rgba(255,255,255,0.85);border-radius:4px;font:12px/1.5 sans-serif;color:#222;'
            f'pointer-events:none">{head}{rows}</div>')


OPEN_CONTROLS = """<script>
  // Meshcat starts with its controls closed; open them, and fold the scene tree so the animation's
  // play / pause / time controls are the first thing in the panel.
  viewer.gui.open();
  if (viewer.gui.__folders && viewer.gui.__folders["Scene"]) { viewer.gui.__folders["Scene"].close(); }
</script>
"""


def _with_overlay(page: str, legend: Sequence[LegendEntry], title: str) -> str:
    end = page.rfind("</body>")
    if end < 0:
        raise ValueError("Meshcat's StaticHtml page has no </body>")
    overlay = (legend_html(legend, title) if legend or title else "") + OPEN_CONTROLS
    return page[:end] + overlay + page[end:]
