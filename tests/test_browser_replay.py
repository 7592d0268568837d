"""The HTML replay of a real plan really renders and plays: open it in headless Chromium, drive Meshcat's
animation from the page's JavaScript, screenshot it, check the picture, the robot's place and the console.

Meshcat's StaticHtml is a self-contained page (three.js + the recorded scene as base64 msgpack). A broken
page shows as a blank canvas or a JavaScript error, which no Python-side check of the HTML text catches.
The replay is Task 1's plan as ``run --no-simulate`` writes it (the planned motion played kinematically;
``test_run_cli`` checks the simulated run's replay for size and legend). Skipped when Chromium is absent; CI installs it
(``.ci/install_chromium.sh``).
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, scenario_path

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
JS_ERRORS = ("Uncaught", "ERROR:CONSOLE")
RENDER_MS = (10_000, 30_000)  # real time the page gets before the screenshot; the longer one if the first is blank
SEEK_TAG = "TAI_SEEK"
BASE_TOLERANCE_M = 0.05  # browser's base_link vs the plan's: playback samples at 0.1 s, compaction adds 1 mm
CHANGED_PIXELS_MIN = 3000  # of the scene area (the controls panel excluded): the robot drove ~0.3 m

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (CI installs it with "
                                ".ci/install_chromium.sh; locally: apt-get install chromium)")


def run_task1(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tai_drake.run", str(scenario_path("task1_box_lid")), "--out",
                           str(out), "--quiet", *extra], capture_output=True, text=True, timeout=900, cwd=ROOT)


@pytest.fixture(scope="module")
def planned_replay(tmp_path_factory) -> Path:
    """Task 1 planned (the shipped models, the scenario's seed) and its replay written, no simulation."""
    out = tmp_path_factory.mktemp("task1_planned")
    done = run_task1(out, "--no-simulate")
    assert done.returncode == 0, done.stderr[-2000:]
    return out


def seeking_copy(page: Path, fraction: float, out: Path) -> Path:
    """``page`` with a script that, once the recording has loaded, pauses Meshcat's animation at ``fraction``
    of its duration and logs the time and the robot's base_link position (Drake's world frame) to the
    console."""
    script = f"""<script>
(function () {{
  const timer = setInterval(function () {{
    const animator = viewer.animator;
    if (!animator || !(animator.duration > 0)) {{ return; }}
    clearInterval(timer);
    animator.pause();
    const t = {fraction} * animator.duration;
    animator.seek(t);
    animator.display_progress(t);
    const base = viewer.scene_tree.find(["drake", "visualizer", "pr2", "base_link"]).object;
    console.log("{SEEK_TAG} " + JSON.stringify({{t: t, duration: animator.duration,
                                                 base: base.position.toArray()}}));
  }}, 100);
}})();
</script>"""
    text = page.read_text()
    end = text.rfind("</body>")
    out.write_text(text[:end] + script + text[end:])
    return out


def screenshot(page: Path, png: Path, profile: Path, render_ms: int) -> str:
    """Render ``page`` in headless Chromium into ``png``; returns the browser's log (stderr).

    ``--timeout`` (real time) rather than ``--virtual-time-budget``: with Meshcat's render loop on software
    WebGL the virtual clock often never reaches its budget and Chromium hangs (seen here in most runs).
    """
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", f"--screenshot={png}", "--window-size=1024,768",
           f"--timeout={render_ms}", "--enable-logging=stderr", "--v=0", page.resolve().as_uri()]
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


def seek_report(log: str) -> dict | None:
    found = re.search(SEEK_TAG + r" (\{.*?\})\"", log)
    return None if found is None else json.loads(found.group(1))


def read_rgb(png: Path) -> np.ndarray:
    import matplotlib.image

    return matplotlib.image.imread(str(png))[..., :3].astype(float)


def picture_problems(png: Path) -> list[str]:
    """Why the screenshot does not show the scene (empty list: robot, table and small box are drawn)."""
    rgb = read_rgb(png)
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
    red = (r - g > 0.35) & (r - b > 0.35)  # the small box, the manipulate phase's mixture centres
    for mask, what, floor in ((wood, "table (wood-coloured)", 2000), (blue, "robot (PR2-blue)", 300),
                              (red, "small box (red)", 50)):
        if mask.sum() <= floor:
            problems.append(f"no {what} pixels to speak of: {int(mask.sum())}")
    return problems


def render_at(page: Path, fraction: float, tmp_path: Path) -> tuple[Path, dict, str]:
    """Screenshot of ``page`` paused at ``fraction`` of its animation, the page's seek report, the log."""
    seeking = seeking_copy(page, fraction, tmp_path / f"seek_{fraction:.2f}.html")
    png = tmp_path / f"seek_{fraction:.2f}.png"
    for render_ms in RENDER_MS:
        log = screenshot(seeking, png, tmp_path / "chromium-profile", render_ms)
        errors = [line for line in log.splitlines() if any(k in line for k in JS_ERRORS)]
        assert not errors, "JavaScript errors while loading the replay:\n" + "\n".join(errors)
        report = seek_report(log)
        if report is not None and not picture_problems(png):
            return png, report, log
    problems = picture_problems(png)
    assert report is not None, f"the page never loaded its animation; log:\n{log[-3000:]}"
    pytest.fail(f"the replay screenshot ({png}) does not show the scene: " + "; ".join(problems))


def planned_base_position(out: Path, t: float) -> np.ndarray:
    """Where the plan puts the PR2's base_link at time ``t`` (the kinematic playback's sample at ``t``)."""
    from pydrake.multibody.plant import MultibodyPlant

    from tai_drake.planning.motion_plan import StepMotion, concatenate_motions
    from tai_drake.planning.plan import Plan
    from tai_drake.scenario import load_scenario
    from tai_drake.world.assembly import add_scenario_models

    plan = Plan.load(out / "plan.json", payload_loader=StepMotion.from_dict)
    times, q, _ = concatenate_motions([s.payload for s in plan.steps])
    plant = MultibodyPlant(0.0)
    models = add_scenario_models(plant, load_scenario(scenario_path("task1_box_lid")), hinged=False)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, models.robot, q[min(int(np.searchsorted(times, t)), len(times) - 1)])
    return plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("base_link", models.robot)).translation()


def changed_pixels(a: Path, b: Path) -> int:
    """Pixels of the scene (left of Meshcat's controls panel) that differ by more than 0.1 in a channel."""
    diff = np.abs(read_rgb(a) - read_rgb(b))[:, :770].max(axis=2)
    return int((diff > 0.1).sum())


@pytest.mark.slow
def test_replay_of_the_task1_plan_plays_the_robot_to_its_planned_place(planned_replay, tmp_path):
    """Paused at the middle of the animation, the page's robot base is where the plan puts it at that time
    (within 5 cm), has left its start (so the check means something), and the picture differs from the
    first frame's; neither frame has a JavaScript error or a blank canvas."""
    page = planned_replay / "replay.html"
    first, start, _ = render_at(page, 0.0, tmp_path)
    middle, mid, _ = render_at(page, 0.5, tmp_path)
    assert mid["duration"] > 10.0 and mid["t"] == pytest.approx(mid["duration"] / 2)
    base = np.array(mid["base"])
    planned = planned_base_position(planned_replay, mid["t"])
    assert np.linalg.norm(base[:2] - planned[:2]) <= BASE_TOLERANCE_M, (base, planned)
    assert np.linalg.norm(base[:2] - np.array(start["base"])[:2]) > 0.1, (base, start["base"])
    assert changed_pixels(first, middle) >= CHANGED_PIXELS_MIN


def test_replay_page_has_legend_camera_and_open_controls(planned_replay):
    """The page carries the legend (every colour named), the task camera Drake wrote (a camera position and
    target), the script that opens the controls, and the compacted animation."""
    from tai_drake.visualization.animation_compaction import BLOB, decode_blob
    from tai_drake.visualization.plan_drawing import PLAN_LEGEND
    from tai_drake.visualization.replay import html_has_animation
    from tai_drake.visualization.replay_page import LEGEND_ID

    page = (planned_replay / "replay.html").read_text()
    assert f'id="{LEGEND_ID}"' in page
    for entry in PLAN_LEGEND:
        assert html.escape(entry.label) in page
    commands = [decode_blob(m.group(1)) for m in BLOB.finditer(page)]
    assert any(c.get("type") == "set_target" for c in commands)
    assert any(c.get("path") == "/Cameras/default/rotated/<object>" and c.get("property") == "position"
               for c in commands)
    assert "viewer.gui.open()" in page
    assert html_has_animation(page)
