"""``run --meshcat``: the live view's URL, its wait at the end; and without the flag no visible server.

Every run replays the shipped Task 1 scenario's synthetic one-step plan (``--plan``, ``--no-simulate``): the
models load from the shipped cache and the replay is a one-second kinematic playback, so each run is a
few seconds.
"""

from __future__ import annotations

import base64
import gc
import os
import signal
import socket
import struct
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
    from tai_drake.cli import run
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


def _ctrl_c_as_a_terminal() -> None:
    """SIGINT as a shell leaves it: a pytest-xdist worker ignores SIGINT, its children inherit that, and a
    Python started with SIGINT ignored installs no KeyboardInterrupt handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_meshcat_keeps_serving_the_scene_until_interrupted(saved_plan, tmp_path):
    """``--meshcat-wait 60``: while it waits the URL serves Meshcat's page; Ctrl-C ends the wait, exit 0."""
    proc = subprocess.Popen([sys.executable, "-m", "tai_drake.run",
                             *run_args(saved_plan, tmp_path / "out", "--meshcat", "--meshcat-wait", "60")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
                            cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"}, preexec_fn=_ctrl_c_as_a_terminal)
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


def holding_plan(path):
    """Task 1's start held still for 3 s, the lid welded to the right gripper where it already is from 1 to
    2 s: a plan the simulator executes without divergence, so the live view has seconds of motion to stream."""
    import numpy as np
    from pydrake.multibody.plant import MultibodyPlant

    from tai_drake.planning.motion_plan import StepMotion
    from tai_drake.planning.plan import Plan, PlanStep
    from tai_drake.scenario import load_scenario
    from tai_drake.world import pr2
    from tai_drake.world.assembly import add_scenario_models
    from tai_drake.world.planning_world import PlanningWorld

    scenario = load_scenario(scenario_path("task1_box_lid"))
    start = scenario.initial()
    q0 = PlanningWorld(scenario).robot_q(start.base, start.torso)
    plant = MultibodyPlant(0.0)
    models = add_scenario_models(plant, scenario, hinged=False)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, models.robot, q0)
    X_WT = plant.GetFrameByName(pr2.tool_frame("r"), models.robot).CalcPoseInWorld(context)
    motion = StepMotion("lid", "r", np.array([0.0, 3.0]), np.vstack([q0, q0]), 1.0, 2.0,
                        (X_WT.inverse() @ start.pose("lid")).GetAsMatrix4(), {"reach": (0, 2)}, np.zeros((2, 3)),
                        np.zeros((2, 3)), {})
    return Plan((PlanStep("lid", "table", start.pose("lid"), start, start, motion),), 0.0, 0.0, 0.0, False,
                False).save(path)


def meshcat_messages(port: int, timeout: float = 120.0) -> list[dict]:
    """Every command a Meshcat server sends one websocket client, in order, until the server closes (a
    bare RFC 6455 client: server frames are unmasked, Meshcat's are binary msgpack)."""
    import msgpack

    sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                 f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode())
    data = b""
    while b"\r\n\r\n" not in data:
        data += sock.recv(4096)
    head, data = data.split(b"\r\n\r\n", 1)
    assert b" 101 " in head.split(b"\r\n")[0], head

    def take(n: int) -> bytes:
        nonlocal data
        while len(data) < n:
            chunk = sock.recv(1 << 20)
            if not chunk:
                raise EOFError
            data += chunk
        out, data = data[:n], data[n:]
        return out

    messages = []
    try:
        while True:
            b0, b1 = take(2)
            n = b1 & 0x7F
            n = struct.unpack(">H", take(2))[0] if n == 126 else struct.unpack(">Q", take(8))[0] if n == 127 else n
            payload = take(n)
            if b0 & 0x0F == 8:  # close
                break
            if b0 & 0x0F == 2:
                messages.append(msgpack.unpackb(payload, strict_map_key=False))
    except (EOFError, ConnectionError, TimeoutError):
        pass
    finally:
        sock.close()
    return messages


def test_meshcat_shows_the_plan_then_streams_the_simulation_live(tmp_path):
    """A browser connected at start gets the plan's drawings before the simulation starts streaming the
    robot's poses (64 Hz while it runs: thousands of transforms for a 3 s plan, where a run without the live
    view sends only the first pose and the recording), then the recording."""
    plan = holding_plan(tmp_path / "hold.json")
    proc = subprocess.Popen([sys.executable, "-m", "tai_drake.run", str(scenario_path("task1_box_lid")),
                             "--plan", str(plan), "--meshcat", "--meshcat-wait", "0", "--out", str(tmp_path / "out"),
                             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
                            text=True, cwd=ROOT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        url = proc.stdout.readline().split()[1]
        messages = meshcat_messages(int(url.rsplit(":", 1)[1]))
        assert proc.wait(timeout=120) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    kinds = [(m.get("type"), str(m.get("path", ""))) for m in messages]
    robot = [i for i, (kind, path) in enumerate(kinds) if kind == "set_transform" and "/pr2/" in path]
    plan_drawn = [i for i, (kind, path) in enumerate(kinds) if kind == "set_object" and path.startswith("/plan/")]
    animation = [i for i, (kind, _) in enumerate(kinds) if kind == "set_animation"]
    assert plan_drawn and len(robot) > 1000 and animation, (len(plan_drawn), len(robot), len(animation))
    assert plan_drawn[0] < robot[100] and robot[-1] < animation[-1]


@pytest.mark.parametrize("extra, message", [(("--meshcat-wait", "5"), "only means something with --meshcat"),
                                            (("--meshcat", "--meshcat-wait", "-1"), "must be a number of seconds")])
def test_bad_meshcat_wait_exits_2(saved_plan, tmp_path, extra, message):
    done = run_cli(*run_args(saved_plan, tmp_path / "out", *extra))
    assert done.returncode == 2 and message in done.stderr, done.stderr


class _Url:
    def web_url(self) -> str:
        return "http://localhost:7999"


def test_keep_serving_ends_on_enter_time_or_at_once_without_a_terminal():
    """On a terminal (a pty here) Enter ends the wait, and a timed wait ends by itself; without a terminal
    and without a time it returns at once, saying so."""
    import io
    import pty

    from tai_drake.visualization.live_view import keep_serving

    master, slave = pty.openpty()
    with os.fdopen(slave, "r") as terminal:
        os.write(master, b"\n")
        out = io.StringIO()
        assert keep_serving(_Url(), None, stdin=terminal, out=out) == "enter"
        assert "until you press Enter" in out.getvalue()
        t = time.perf_counter()
        assert keep_serving(_Url(), 0.3, stdin=terminal, out=io.StringIO()) == "time"
        assert time.perf_counter() - t >= 0.3
    os.close(master)
    out = io.StringIO()
    assert keep_serving(_Url(), None, stdin=io.StringIO(), out=out) == "no terminal"
    assert "stdin is not a terminal" in out.getvalue()
    assert keep_serving(_Url(), 0, stdin=io.StringIO(), out=out) == "none"
