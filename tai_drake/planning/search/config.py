"""The knobs of the tree search."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SearchConfig:
    """Knobs of the search; the defaults suit Psi in [0, 1] and action costs around 0.01-0.1.

    Boltzmann temperature at a node visited N times before: ``tau(N) = max(tau_min, tau0 / (1 + tau_decay*N))``.
    With ``tau0 = 1`` the Psi differences (at most 1) change the odds by at most e: near uniform at first;
    after ~100 visits tau ~ 0.09 and after ~1000 visits tau ~ 0.01, i.e. practically greedy.

    ``max_depth`` bounds the plan length: action-selection nodes with ``max_depth`` actions above them are
    never expanded (they stay valid stopping points). It keeps the tree finite when every goal keeps
    offering moves of equal value.

    ``tie_tolerance``: values closer than this count as equal in retrieval; the no-op wins ties (shorter
    plan), then the higher goal probability, then creation order.
    """

    tau0: float = 1.0
    tau_decay: float = 0.1
    tau_min: float = 1e-3
    max_depth: int = 6
    tie_tolerance: float = 1e-12
    # Moving the object that was just moved again is dominated: a single move straight to the second pose
    # reaches the same state for one action cost (and the goal sampling offers such poses too). Without this
    # the search fills its depth with small re-adjustments of the most heavily weighted object.
    repeat_actions: bool = False
    # Retrieval budgets in attempts (recommend + realise), so that they decide the same plan on any machine.
    # Algorithm 1 retrieves until a feasible plan is found, so after ``retrieve_attempts`` retrieval stops
    # early only with a proven prefix that already completes the task; otherwise it goes on until a path
    # realises whole or ``retrieve_attempts_max`` attempts are spent too, and then returns the best prefix
    # proven feasible (a partial plan that stops where realisation stopped), or the empty plan if none
    # improves on the start. None: no limit.
    retrieve_attempts: int | None = None
    retrieve_attempts_max: int | None = None
    # Rounds of "grow the tree again, retrieve again" that ``solve`` runs while the retrieved plan does not
    # complete the task: realisation failures prune the valuable branches, and the tree may then hold
    # nothing better than a partial plan, though more iterations would find other goals.
    regrow_rounds: int = 0

    def temperature(self, visits: int) -> float:
        return max(self.tau_min, self.tau0 / (1.0 + self.tau_decay * visits))
