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

    Long stages poll between their units of work (a search iteration, a retrieval attempt, an IK query
    of a realisation), so planning ends within one such unit of the cap; the search, whose iterations can
    take a tenth of a second or more, starts none that its longest so far would not finish in time.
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

    def remaining(self) -> float:
        return float("inf") if self._t_end is None else self._t_end - self.clock()

    def stops(self, stage: str, reserve: float = 0.0) -> bool:
        """True (and ``stage`` recorded once) when less than ``reserve`` seconds are left as ``stage`` asks
        whether to start another unit of work (``reserve``: how long such a unit may take)."""
        if self.remaining() > reserve:
            return False
        if stage not in self.cut:
            self.cut.append(stage)
        return True

    @property
    def was_cut(self) -> bool:
        return bool(self.cut)
