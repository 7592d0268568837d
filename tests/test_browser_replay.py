"""The HTML replay really renders: open it in headless Chromium, screenshot it, check the picture and the console.

Meshcat's StaticHtml is a self-contained page (three.js + the recorded scene as base64 msgpack). A broken
page shows as a blank canvas or a JavaScript error, which no Python-side check of the HTML text catches.
The scene is Task 1's start state held still for a second in the simulator (``record_execution``), so the
page holds a real recording. Skipped when Chromium is absent; CI installs it (``.ci/install_chromium.sh``).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import scenario_path

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
JS_ERRORS = ("Uncaught", "ERROR:CONSOLE")
RENDER_MS = (10_000, 30_000)  # real time the page gets before the screenshot; the longer one if the first is blank

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (CI installs it with "
                                ".ci/install_chromium.sh; locally: apt-get install chromium)")


def write_start_state_replay(path: Path) -> Path:
    from pydrake.geometry import Meshcat

    from tai_drake.execution.trajectory import ExecutionPlan, JointTrajectory
    from tai_drake.scenario import load_scenario
    from tai_drake.visualization.replay import html_has_animation, record_execution, write_html
    from tai_drake.world.planning_world import PlanningWorld

    scenario = load_scenario(scenario_path("task1_box_lid"))
    world = PlanningWorld(scenario)
    start = scenario.initial()
    q0 = world.robot_q(start.base, start.torso)
    meshcat = Meshcat()
    meshcat.SetCameraPose([1.9, -1.9, 1.7], [0.55, 0.0, 0.75])
    result = record_execution(scenario, ExecutionPlan(JointTrajectory([0.0, 1.0], [q0, q0]), (), start, start),
                              meshcat)
    assert not result.diverged, result.reason
    html = write_html(meshcat, path)
    assert html_has_animation(html.read_text())
    return html


def screenshot(html: Path, png: Path, profile: Path, render_ms: int) -> str:
    """Render ``html`` in headless Chromium into ``png``; returns the browser's log (stderr).

    ``--timeout`` (real time) rather than ``--virtual-time-budget``: with Meshcat's render loop on software
    WebGL the virtual clock often never reaches its budget and Chromium hangs (seen here in most runs).
    """
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", f"--screenshot={png}", "--window-size=1024,768",
           f"--timeout={render_ms}", "--enable-logging=stderr", "--v=0", html.resolve().as_uri()]
    log = ""
    for _attempt in range(3):  # headless Chromium occasionally loses its zygote under load; just retry
        png.unlink(missing_ok=True)
        shutil.rmtree(profile, ignore_errors=True)
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        try:
            log, _ = proc.communicate(timeout=render_ms / 1000 + 60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the browser and its renderer/GPU children
            log, _ = proc.communicate()
            continue
        if png.is_file() and png.stat().st_size > 0:
            return log
    pytest.fail(f"chromium wrote no screenshot; its log:\n{log[-3000:]}")


def picture_problems(png: Path) -> list[str]:
    """Why the screenshot does not show the scene (empty list: robot, table and small box are drawn)."""
    import matplotlib.image

    rgb = matplotlib.image.imread(str(png))[..., :3].astype(float)
    problems = []
    if rgb.shape[:2] != (768, 1024):
        problems.append(f"screenshot is {rgb.shape[1]}x{rgb.shape[0]}, not 1024x768")
    if rgb.std() <= 0.05:
        problems.append(f"the screenshot is (nearly) uniform: std {rgb.std():.3f}")
    colours = np.unique((rgb * 255).astype(int).reshape(-1, 3) // 8, axis=0)
    if len(colours) <= 100:
        problems.append(f"only {len(colours)} distinct colours: nothing was drawn")
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    wood = (r - b > 0.2) & (r > g) & (g > b)  # table top (0.62, 0.45, 0.30), legs and the box: warm browns
    blue = (b - r > 0.3) & (b > g)  # the PR2's blue shoulder and arm trim (0.16, 0.38, 0.72), the lid
    red = (r - g > 0.35) & (r - b > 0.35)  # the small box
    for mask, what, floor in ((wood, "table (wood-coloured)", 2000), (blue, "robot (PR2-blue)", 300),
                              (red, "small box (red)", 50)):
        if mask.sum() <= floor:
            problems.append(f"no {what} pixels to speak of: {int(mask.sum())}")
    return problems


def test_replay_renders_in_chromium(tmp_path):
    html = write_start_state_replay(tmp_path / "replay.html")
    png = tmp_path / "replay.png"
    for render_ms in RENDER_MS:
        log = screenshot(html, png, tmp_path / "chromium-profile", render_ms)
        errors = [line for line in log.splitlines() if any(k in line for k in JS_ERRORS)]
        assert not errors, "JavaScript errors while loading the replay:\n" + "\n".join(errors)
        problems = picture_problems(png)
        if not problems:
            break
    assert not problems, f"the replay screenshot ({png}) does not show the scene: " + "; ".join(problems)
