"""A heartbeat for long stages: the latest activity, printed at a steady pace from a background thread.

Stages report what they are doing as often as they like (every search iteration, every half second of
simulated time, every realisation strategy); the heartbeat prints the latest report at most and at least
every ``every`` seconds, so a stage stuck in one long call (a base-path search, writing the replay) still
shows what it is doing, and a stage reporting 100 times a second does not flood the terminal.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


class Heartbeat:
    """``with Heartbeat(print_line) as beat: beat.status("simulated 3.0 of 62.2 s")``.

    ``emit`` is called from this thread and from the heartbeat's own; a repeated report says how long the
    activity has gone on ("writing the replay (for 4 s)").
    """

    def __init__(self, emit: Callable[[str], None], every: float = 2.0,
                 clock: Callable[[], float] = time.monotonic, poll: float | None = None):
        if every <= 0:
            raise ValueError(f"every must be > 0 s, got {every}")
        self._emit, self._every, self._clock = emit, every, clock
        self._poll = every / 8 if poll is None else poll  # real seconds between the thread's looks
        self._lock = threading.Lock()
        self._message: str | None = None
        self._since = 0.0  # when the current message was first reported
        self._printed: str | None = None  # the last message printed
        self._last = -float("inf")  # when a line was last printed
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> Heartbeat:
        self._last = self._clock()
        self._thread = threading.Thread(target=self._run, name="tai_drake-heartbeat", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        self._thread = None

    def status(self, message: str) -> None:
        """The current activity; printed now if nothing was printed for ``every`` s, else by the thread."""
        with self._lock:
            now = self._clock()
            if message != self._message:
                self._message, self._since = message, now
            due = now - self._last >= self._every
        if due:
            self._print()

    def say(self, message: str) -> None:
        """A line printed at once (a stage starts, a plan is found); it becomes the current activity."""
        with self._lock:
            self._message, self._since = message, self._clock()
        self._print()

    def _print(self) -> None:
        with self._lock:
            message, now = self._message, self._clock()
            if message is None:
                return
            repeated = message == self._printed
            self._printed, self._last = message, now
            since = now - self._since
        self._emit(f"{message} (for {since:.0f} s)" if repeated and since >= 1.0 else message)

    def _run(self) -> None:
        while not self._stop.wait(self._poll):
            with self._lock:
                due = self._message is not None and self._clock() - self._last >= self._every
            if due:
                self._print()
