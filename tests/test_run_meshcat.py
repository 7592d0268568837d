"""``run --meshcat``: the live view's URL, its wait at the end; and without the flag no visible server.

Every run replays the shipped Task 1 scenario's synthetic one-step plan (``--plan``, ``--no-simulate``): the
models load from the shipped cache and the replay is a one-second kinematic playback, so each run is a
few seconds.
"""

from __future__ import annotations

import gc
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest
from conftest import ROOT, one_step_plan, scenario_path


@pytest.fixture()
def saved_plan(tmp_path):
    from tai_drake.scenario import load_scenario

    return one_step_plan(load_scenario(scenario_path("task1_box_lid"))).save(tmp_path / "plan.json")


def run_args(saved_plan, out, *extra) -> list[str]:
    return [str(scenario_path("task1_box_lid")), "--plan", str(saved_plan), "--no-simulate", "--out", str(out),
            *extra]


def run_cli(*args, stdin=subprocess.DEVNULL, timeout=300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tai_drake.run", *args], capture_output=True, text=True,
                          stdin=stdin, timeout=timeout, cwd=ROOT)


def port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_run_without_meshcat_prints_no_url_and_no_listening_line(saved_plan, tmp_path):
    done = run_cli(*run_args(saved_plan, tmp_path / "out"))
    assert done.returncode == 0, done.stderr[-2000:]
    assert "listening" not in done.stderr + done.stdout
    assert "Meshcat:" not in done.stdout
    from tai_drake.visualization.replay import html_has_animation

    assert html_has_animation((tmp_path / "out" / "replay.html").read_text())


def test_run_without_meshcat_binds_localhost_only_and_stops_the_server(saved_plan, tmp_path, monkeypatch):
    """The replay needs a Meshcat (Drake has none without a server): the run's one is bound to localhost,
    and its port is closed once the run has returned."""
    from tai_drake import run
    from tai_drake.visualization import live_view

    made = []
    real = live_view.Meshcat

    def recording_meshcat(params):
        meshcat = real(params)
        made.append((params.host, meshcat.port()))
        return meshcat

    monkeypatch.setattr(live_view, "Meshcat", recording_meshcat)
    assert run.main(run_args(saved_plan, tmp_path / "out", "--quiet")) == 0
    gc.collect()
    assert [host for host, _ in made] == ["localhost"]
    assert not port_open(made[0][1]), f"the replay's Meshcat still serves on port {made[0][1]}"


def test_meshcat_wait_0_prints_the_url_first_and_exits(saved_plan, tmp_path):
    done = run_cli(*run_args(saved_plan, tmp_path / "out", "--meshcat", "--meshcat-wait", "0"))
    assert done.returncode == 0, done.stderr[-2000:]
    first = done.stdout.splitlines()[0]
    assert first.startswith("Meshcat: http://"), done.stdout
    assert "still serving" not in done.stderr


def test_meshcat_without_a_terminal_does_not_wait(saved_plan, tmp_path):
    t = time.perf_counter()
    done = run_cli(*run_args(saved_plan, tmp_path / "out", "--meshcat"), stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "stdin is not a terminal" in done.stderr
    assert time.perf_counter() - t < 120


def test_meshcat_keeps_serving_the_scene_until_interrupted(saved_plan, tmp_path):
    """``--meshcat-wait 60``: while it waits the URL serves Meshcat's page; Ctrl-C ends the wait, exit 0."""
    proc = subprocess.Popen([sys.executable, "-m", "tai_drake.run",
                             *run_args(saved_plan, tmp_path / "out", "--meshcat", "--meshcat-wait", "60")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
                            cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        url, lines = None, []
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("Meshcat: http://"):
                url = line.split()[1]
            if "still serving" in line:
                break
        assert url is not None and "still serving" in lines[-1], "".join(lines)
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200 and b"meshcat" in page.read().lower()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("extra, message", [(("--meshcat-wait", "5"), "only means something with --meshcat"),
                                            (("--meshcat", "--meshcat-wait", "-1"), "must be a number of seconds")])
def test_bad_meshcat_wait_exits_2(saved_plan, tmp_path, extra, message):
    done = run_cli(*run_args(saved_plan, tmp_path / "out", *extra))
    assert done.returncode == 2 and message in done.stderr, done.stderr
