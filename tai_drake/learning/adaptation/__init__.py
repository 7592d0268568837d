"""Adapting a human demonstration to the PR2: the paper's graph optimisation ("Learning the Action Trajectory").

The teacher's hand and torso trajectories are turned into a gripper and base trajectory the robot can execute,
following the human as closely as possible and deviating only as far as the robot's capabilities demand. A
convex program over a graph of nodes proposes the trajectory; the real robot model judges it node by node, and
what fails is repaired by IK or tightens the next program. The modules, in the order ``adapt_action`` uses
them: ``graph`` (the nodes), ``scene`` and ``targets`` (what each node aims at), ``program`` (the optimisation),
``checks`` (the robot model's verdict), ``repair`` and ``tightening`` (what a failure changes), ``driver``
(grasps and rounds); ``results`` and ``diagnostics`` describe the outcome.
"""

from tai_drake.learning.adaptation.checks import check_nodes
from tai_drake.learning.adaptation.config import (
    AdaptationConfig,
    PhaseDataLike,
    RingModel,
    SegmentedActionLike,
)
from tai_drake.learning.adaptation.diagnostics import adapted_follow_error, ring_values
from tai_drake.learning.adaptation.driver import adapt_action
from tai_drake.learning.adaptation.graph import build_nodes, human_grasp
from tai_drake.learning.adaptation.program import solve_program
from tai_drake.learning.adaptation.results import AdaptedAction, NodeReport

__all__ = [
    "AdaptationConfig", "AdaptedAction", "NodeReport", "RingModel", "SegmentedActionLike", "PhaseDataLike",
    "adapt_action", "build_nodes", "check_nodes", "human_grasp", "adapted_follow_error", "ring_values",
    "solve_program",
]
