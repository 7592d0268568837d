"""Execution: the planned joint trajectory and grasp events, run in a Drake physics simulation.

``trajectory`` holds the data that crosses from the planner (``JointTrajectory``, ``GraspEvent``,
``ExecutionPlan``); ``simulate`` runs a plan and measures the outcome from the simulation, not the plan.
"""

from tai_drake.execution.trajectory import ExecutionPlan, GraspEvent, JointTrajectory

__all__ = ["ExecutionPlan", "GraspEvent", "JointTrajectory"]
