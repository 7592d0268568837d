"""An explicit wall-clock cap on planning, apart from the budgets that decide the result.

The search's budgets count iterations and retrieval attempts, so a seed gives the same plan however busy
the machine is. A user who needs an answer by a deadline asks for a cap instead; the plan then depends on
the machine's speed, and the cap records where it cut so that the result says so.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass
class TimeCap:
    """``seconds`` of wall clock from ``start()`` for the whole planning: search, retrieval and realisation.

    Long stages poll ``expired()`` between their units of work (a search iteration, a retrieval attempt,
    a realisation strategy), so planning ends within one such unit of the cap.
    """

    seconds: float
    clock: Callable[[], float] = time.perf_counter  # seconds; a test may drive its own
    cut: list[str] = field(default_factory=list)  # the stages the cap stopped, in order
    _t_end: float | None = None

    def __post_init__(self) -> None:
        if not self.seconds > 0:
            raise ValueError(f"a time cap must be positive, got {self.seconds}")

    def start(self) -> TimeCap:
        self._t_end = self.clock() + self.seconds
        return self

    def expired(self) -> bool:
        return self._t_end is not None and self.clock() >= self._t_end

    def stops(self, stage: str) -> bool:
        """True (and ``stage`` recorded once) when the cap has run out as ``stage`` asks whether to go on."""
        if not self.expired():
            return False
        if stage not in self.cut:
            self.cut.append(stage)
        return True

    @property
    def was_cut(self) -> bool:
        return bool(self.cut)
