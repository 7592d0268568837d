"""What adaptation answers: the adapted action and a verdict per graph node.

Frames: ``PhaseTrajectory.gripper`` is the PR2 tool frame (``r_gripper_tool_frame``: x = approach, fingers close
along y) in the WORLD frame; ``base`` is ``(x, y, yaw)`` of ``base_footprint`` in the world, yaw unwrapped;
``X_OG`` is the tool frame in the object frame; ``torso`` the torso lift (m) for the action.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tai_drake.learning.trajectory import PhaseTrajectory
from tai_drake.world.failures import Failure


@dataclass(frozen=True)
class NodeReport:
    """One graph node's verdict after adaptation: feasible for the PR2, or why not (the shares come from these).

    ``failure`` is the typed reason of an infeasible node as the check found it (the tightening rules read it);
    it is not stored: a saved report keeps the text, ``reason``."""
    phase: str
    index: int  # within the phase
    time: float
    feasible: bool
    reason: str = ""
    failure: Failure | None = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {"phase": self.phase, "index": self.index, "time": self.time, "feasible": self.feasible,
                "reason": self.reason}


@dataclass(frozen=True, eq=False)
class AdaptedAction:
    """The robot-suited version of one demonstrated action (frames: see this module's docstring)."""

    object: str
    X_OG: np.ndarray  # (4, 4) tool frame in the object frame
    phases: Mapping[str, PhaseTrajectory]
    feasible_share: float
    node_reports: tuple[NodeReport, ...]
    solve_time: float  # s, all programs and node checks
    torso: float = 0.15
    rounds: int = 0
    grasp_distance: float = 0.0  # to the mapped human grasp (grasps.grasp_distance, m)

    def to_dict(self) -> dict[str, Any]:
        return {
            "object": self.object, "X_OG": np.asarray(self.X_OG).tolist(),
            "phases": {p: t.to_dict() for p, t in self.phases.items()},
            "feasible_share": self.feasible_share,
            "node_reports": [r.to_dict() for r in self.node_reports],
            "solve_time": self.solve_time, "torso": self.torso, "rounds": self.rounds,
            "grasp_distance": self.grasp_distance,
        }

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> AdaptedAction:
        return AdaptedAction(
            object=d["object"], X_OG=np.asarray(d["X_OG"], float),
            phases={p: PhaseTrajectory.from_dict(t) for p, t in d["phases"].items()},
            feasible_share=float(d["feasible_share"]),
            node_reports=tuple(NodeReport(**r) for r in d["node_reports"]),
            solve_time=float(d["solve_time"]), torso=float(d.get("torso", 0.15)),
            rounds=int(d.get("rounds", 0)), grasp_distance=float(d.get("grasp_distance", 0.0)))
