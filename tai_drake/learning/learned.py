"""What learning produces for one task: the task model (Psi, templates) and one skill per action.

A skill is the action's motion model (three phase GMMs and the robot grasp) plus where the robot stands,
relative to the object, when it starts the action. The whole thing saves into one JSON file: the motion
models ride in ``TaskModel.extras`` so a model file stays a single, versioned document.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tai_drake.learning.motion import ActionMotionModel
from tai_drake.learning.task_model import TaskModel
from tai_drake.poses import invert, planar_matrix, wrap_angle


def planar_of(T_WO: np.ndarray) -> np.ndarray:
    """The object's frame projected to the floor: position x, y and heading of its x axis."""
    return planar_matrix(T_WO[0, 3], T_WO[1, 3], float(np.arctan2(T_WO[1, 0], T_WO[0, 0])))


def base_in_object(base: np.ndarray, T_WO: np.ndarray) -> np.ndarray:
    """A base pose (x, y, yaw) expressed in the object's planar frame."""
    T = invert(planar_of(T_WO)) @ planar_matrix(*base)
    return np.array([T[0, 3], T[1, 3], float(np.arctan2(T[1, 0], T[0, 0]))])


def base_in_world(rel: np.ndarray, T_WO: np.ndarray) -> np.ndarray:
    """A base pose stored relative to an object (x, y, yaw in its planar frame) put back in the world."""
    T = planar_of(T_WO) @ planar_matrix(*rel)
    return np.array([T[0, 3], T[1, 3], float(wrap_angle(np.arctan2(T[1, 0], T[0, 0])))])


@dataclass
class ActionSkill:
    """How the robot performs the action on one object."""

    object: str
    motion: ActionMotionModel
    approach_base: np.ndarray  # (3,) base pose at the start of the reach, in the object's planar start frame
    feasible_share: float = 1.0  # share of adapted demonstration nodes the PR2 could reach
    n_demonstrations: int = 0
    torso: float = 0.15  # torso lift (m) the adaptation chose for this action

    @property
    def grasp(self) -> np.ndarray:
        """``X_OG``: the tool frame in the object frame while held."""
        return self.motion.grasp_

    def to_dict(self) -> dict[str, Any]:
        return {"object": self.object, "motion": self.motion.to_dict(),
                "approach_base": self.approach_base.tolist(), "feasible_share": self.feasible_share,
                "n_demonstrations": self.n_demonstrations, "torso": self.torso}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> ActionSkill:
        return ActionSkill(d["object"], ActionMotionModel.from_dict(d["motion"]),
                           np.asarray(d["approach_base"], float), float(d["feasible_share"]),
                           int(d["n_demonstrations"]), float(d.get("torso", 0.15)))


@dataclass
class LearnedTask:
    """What learning produces and planning reads: the task model (Psi, templates) and one skill per action."""
    task: TaskModel
    skills: dict[str, ActionSkill] = field(default_factory=dict)
    report: dict[str, Any] = field(default_factory=dict)

    def save(self, path: str | Path) -> Path:
        self.task.extras["skills"] = {k: s.to_dict() for k, s in self.skills.items()}
        self.task.extras["report"] = self.report
        return self.task.save(path)

    @staticmethod
    def load(path: str | Path) -> LearnedTask:
        task = TaskModel.load(path)
        skills = {k: ActionSkill.from_dict(v) for k, v in task.extras.get("skills", {}).items()}
        return LearnedTask(task, skills, dict(task.extras.get("report", {})))
