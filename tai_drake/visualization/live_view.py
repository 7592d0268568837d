"""The Meshcat a run draws into: a live view for a browser (``run --meshcat``), or a quiet local one.

Drake's ``Meshcat`` always starts its websocket server when it is constructed (``MeshcatParams`` has a host
and a port, no server-less mode), and only a ``Meshcat`` can record a simulation
(``MeshcatVisualizer``) and write the replay (``StaticHtml``). So a run without the live view still makes
one, bound to localhost only with Drake's "listening" log line silenced, and drops it after the replay is
written (Drake stops the server when the last reference goes).
"""

from __future__ import annotations

import logging
import select
import sys
import time
from typing import TextIO

from pydrake.geometry import Meshcat, MeshcatParams


def open_meshcat(live: bool) -> Meshcat:
    """``live``: Drake's default server (every interface, the first free port from 7000), for a browser;
    else one on localhost whose "Meshcat listening for connections at ..." line is not logged."""
    if live:
        return Meshcat(MeshcatParams())
    drake_log = logging.getLogger("drake")  # pydrake forwards Drake's spdlog lines to this logger
    level = drake_log.level
    drake_log.setLevel(logging.WARNING)
    try:
        return Meshcat(MeshcatParams(host="localhost"))
    finally:
        drake_log.setLevel(level)


def keep_serving(meshcat: Meshcat, wait_s: float | None, *, stdin: TextIO | None = None,
                 out: TextIO | None = None) -> str:
    """Keep the live view up after the run: ``wait_s`` seconds (0: not at all; Enter ends it earlier on a
    terminal), or with ``wait_s`` None until Enter on a terminal; when stdin is not a terminal and no time
    is given, return at once rather than block on input that never comes. Ctrl-C ends the wait too.
    Returns how the wait ended ("time", "enter", "no terminal", "interrupt", "none")."""
    stdin = stdin or sys.stdin
    out = out or sys.stderr
    try:  # from the first line on: a Ctrl-C right after the message still ends the wait, not the run
        return _wait(meshcat.web_url(), wait_s, stdin, out)
    except KeyboardInterrupt:
        return "interrupt"


def _wait(url: str, wait_s: float | None, stdin: TextIO, out: TextIO) -> str:
    tty = _is_tty(stdin)
    if wait_s == 0:
        return "none"
    if wait_s is None and not tty:
        print(f"Meshcat: stdin is not a terminal, so not waiting for Enter; the view at {url} closes now "
              "(--meshcat-wait S keeps it S s)", file=out, flush=True)
        return "no terminal"
    how = f"for {wait_s:g} s" + (" (Enter stops sooner)" if tty else "") if wait_s is not None else (
        "until you press Enter")
    print(f"Meshcat: still serving at {url} {how}", file=out, flush=True)
    if tty:
        ready, _, _ = select.select([stdin], [], [], wait_s)
        if ready:
            stdin.readline()
            return "enter"
        return "time"
    time.sleep(wait_s)
    return "time"


def _is_tty(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
