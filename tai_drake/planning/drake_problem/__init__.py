"""The Drake implementation of the task problem (the search itself, Drake-free, is ``planning.search``):
the facade the search talks to (``DrakeTaskProblem``) and its parts, one job per module."""

from tai_drake.planning.drake_problem.config import (
    ArmConfig,
    CarryConfig,
    CheckConfig,
    GoalConfig,
    ProblemConfig,
    ReleaseConfig,
    StandConfig,
    TimingConfig,
    ToleranceConfig,
)
from tai_drake.planning.drake_problem.context import ProblemCounts, position_speed_limits
from tai_drake.planning.drake_problem.facade import DrakeTaskProblem

__all__ = ["ArmConfig", "CarryConfig", "CheckConfig", "DrakeTaskProblem", "GoalConfig", "ProblemConfig",
           "ProblemCounts", "ReleaseConfig", "StandConfig", "TimingConfig", "ToleranceConfig",
           "position_speed_limits"]
