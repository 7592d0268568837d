"""The heartbeat prints the latest activity at most and at least every period, from its own thread."""

from __future__ import annotations

import threading
import time

import pytest

from tai_drake.progress import Heartbeat


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0
        self.lock = threading.Lock()

    def __call__(self) -> float:
        with self.lock:
            return self.t

    def advance(self, dt: float) -> None:
        with self.lock:
            self.t += dt


def wait_for(cond, timeout: float = 2.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError("timed out")
        time.sleep(0.005)


def test_frequent_reports_are_thinned_to_one_line_per_period():
    clock, lines = FakeClock(), []
    with Heartbeat(lines.append, every=2.0, clock=clock, poll=60.0) as beat:  # the thread stays asleep
        beat.say("searching")
        for i in range(80):  # 80 reports over 5 s of the clock, 1/16 s apart (exact in binary)
            clock.advance(0.0625)
            beat.status(f"iteration {i}")
    # "searching" at 0 s, then the report at 2.0 s and the one at 4.0 s
    assert lines == ["searching", "iteration 31", "iteration 63"]


def test_a_long_silent_call_still_shows_its_activity():
    clock, lines = FakeClock(), []
    with Heartbeat(lines.append, every=2.0, clock=clock) as beat:
        beat.say("writing the replay")
        clock.advance(2.5)  # the stage blocks in one call; only the heartbeat's thread can speak
        wait_for(lambda: len(lines) == 2)
        clock.advance(2.0)
        wait_for(lambda: len(lines) == 3)
    assert lines == ["writing the replay", "writing the replay (for 2 s)", "writing the replay (for 4 s)"]


def test_nothing_is_printed_after_the_stage_ends():
    clock, lines = FakeClock(), []
    with Heartbeat(lines.append, every=2.0, clock=clock) as beat:
        beat.say("simulating")
    clock.advance(10.0)
    time.sleep(0.3)  # a thread still running would have looked ~10 times by now (every 2 s / 8)
    assert lines == ["simulating"]


def test_real_clock_gaps_stay_within_the_period():
    stamps = []
    with Heartbeat(lambda m: stamps.append(time.monotonic()), every=0.2) as beat:
        beat.say("start")
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            beat.status("busy")  # a busy stage that reports constantly
            time.sleep(0.001)
    gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert len(stamps) >= 5
    assert max(gaps) < 0.2 + 0.05  # the period plus one wake-up of the thread (period / 8) and slack
    assert min(gaps) >= 0.2 - 1e-3


def test_the_period_must_be_positive():
    with pytest.raises(ValueError, match="every must be > 0"):
        Heartbeat(print, every=0.0)
