"""The Drake implementation of the task problem (the search itself, Drake-free, is ``planning.search``):
the facade the search talks to (``DrakeTaskProblem``) and its parts, one job per module."""

from tai_drake.planning.drake_problem.config import GoalConfig, ProblemConfig
from tai_drake.planning.drake_problem.context import ProblemCounts, position_speed_limits
from tai_drake.planning.drake_problem.facade import DrakeTaskProblem

__all__ = ["DrakeTaskProblem", "GoalConfig", "ProblemConfig", "ProblemCounts", "position_speed_limits"]
