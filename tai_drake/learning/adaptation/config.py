"""What adaptation reads (a segmented action, by protocol), its user-facing knobs and the limits its modules share.

``RingModel`` summarises where the PR2's right arm reaches relative to its base; ``AdaptationConfig`` holds the
knobs a user adapting the method to a new task may turn (the program's weights, the torso, the furniture
margin, the grasp candidates, rounds, repair and deviation, the solver). Limits only one module uses are
that module's private constants.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from tai_drake.state import State


class PhaseDataLike(Protocol):
    """What adaptation needs of one phase of a demonstrated action: synchronised hand, torso and object poses."""
    times: np.ndarray  # (F,)
    hand: np.ndarray  # (F, 4, 4) world pose of the human hand
    torso: np.ndarray  # (F, 4, 4) world pose of the human torso (yaw only)
    object: np.ndarray  # (F, 4, 4) world pose of the object


class SegmentedActionLike(Protocol):
    """What adaptation needs of a segmented action (``demos.segmentation.SegmentedAction`` has it)."""
    object: str
    reach_start: float
    grasp: float
    release: float
    retreat_end: float
    state_before: State
    state_after: State
    phases: Mapping[str, PhaseDataLike]


@dataclass(frozen=True)
class RingModel:
    """Reachable ring of the PR2 right arm, measured by an IK sweep on our model.

    Sweep (base fixed, torso 0.15, collision free, bearings -60..30 deg from the shoulder, SNOPT IK with 2
    restarts): horizontal approaches along the bearing were reached at horizontal shoulder distances
    0.50-0.90 m for heights -0.30..+0.30 m about the shoulder pan axis (0.60-0.80 at -0.45 m); top-down
    approaches at 0.35-0.70 m for heights -0.30..+0.15 m. The bands below keep ~5 cm inside those edges.
    """

    shoulder_xy: tuple[float, float] = (-0.05, -0.188)  # shoulder pan axis in base_footprint (right arm)
    shoulder_z0: float = 0.79  # pan-axis height at torso 0
    r_min_side: float = 0.52
    r_max_side: float = 0.84
    r_min_top: float = 0.42
    r_max_top: float = 0.66
    nominal_reach_side: float = 0.68
    nominal_reach_top: float = 0.55
    dz_min: float = -0.35
    dz_max: float = 0.22
    bearing_min: float = np.deg2rad(-60.0)
    bearing_max: float = np.deg2rad(30.0)
    heading_max: float = np.deg2rad(70.0)
    torso_min: float = 0.0
    torso_max: float = 0.31

    def bands(self, approach: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per node ``(r_min, r_max, r_nominal)`` from the approach axes ``(N, 3)`` (world)."""
        down = np.clip((-np.asarray(approach)[:, 2] - 0.3) / 0.5, 0.0, 1.0)
        r_min = self.r_min_side + down * (self.r_min_top - self.r_min_side)
        r_max = self.r_max_side + down * (self.r_max_top - self.r_max_side)
        r_nom = self.nominal_reach_side + down * (self.nominal_reach_top - self.nominal_reach_side)
        return r_min, r_max, r_nom


# limits several adaptation modules share
RING = RingModel()
BASE_SPEED = 0.5  # m/s the base may move between nodes
BASE_YAW_RATE = 1.0  # rad/s the base may turn between nodes
HEADING_MIN_HORIZONTAL = 0.5  # the base heading is tied to the tool's only where |approach_xy| >= this


@dataclass(frozen=True)
class AdaptationConfig:
    """The adaptation's knobs a user adapting the method to a new task may turn (the terms:
    ``adaptation.program``); the scenario's ``learning.adaptation`` section sets them. The remaining limits
    are constants of the module that uses them."""

    node_spacing: float = 0.15  # s between nodes
    w_follow: float = 100.0  # per m^2 of gripper-vs-mapped-hand deviation per node
    w_base: float = 2.0  # per m^2 of base-vs-nominal deviation per node
    w_yaw: float = 0.5  # per rad^2 of base heading deviation per node
    w_smooth_gripper: float = 0.02  # per (m/s^2)^2 s
    w_smooth_base: float = 0.5  # per (m/s^2)^2 s (yaw: rad/s^2)
    w_torso: float = 1.0  # per m^2 from torso_nominal
    # The torso is held at one lift per action: 0.28 m raises the shoulder (1.07 m) so the upper arm clears
    # table tops when the gripper works just above them (placing on a shelf next to a table), and a fixed
    # lift keeps the SCP from stalling at its initial torso guess. None: the world's start torso (the
    # planner keeps it during actions)
    torso_nominal: float | None = 0.28
    fix_torso: bool = True  # hold it there (False: free in [torso_min, torso_max], w_torso toward the nominal)
    footprint_margin: float = 0.03  # m kept between the robot parts and furniture footprints
    k_grasps: int = 3  # nearest candidates whose programs are solved
    rounds: int = 3  # re-solves after failed node checks
    # IK repair of failing nodes (``repair_nodes``): a base-free, collision-free IK seeded from the nearest feasible
    # neighbour; the program then holds the base there (the ring model, a conservative summary of the reach,
    # does not bind at such nodes: the IK solution proves the node feasible)
    repair: bool = True
    # a free (reach / release) node the chained IK cannot solve where the program put the gripper may deviate:
    # the nearest collision-free tool pose within ``deviate_position`` (box, m) and ``deviate_angle`` of it
    # (costs in ``adaptation.repair``); the program then holds the gripper there. The paper's "deviate as
    # necessary": a hand leaving a box low over the table top, or sweeping its fingers through the box it let
    # go, is moved where the PR2's arm fits
    deviate: bool = True
    deviate_position: float = 0.10
    deviate_angle: float = np.deg2rad(30.0)
    # release nodes turn at most ``max_turn`` from the release orientation: the teacher's hand turns as it lets
    # go and leaves (at times nearly half a turn), which a retreating gripper need not copy (it drags the base round
    # with it). ``max_turn_reach``: reach nodes of a side grasp (approach as horizontal as
    # ``HEADING_MIN_HORIZONTAL``, where the heading constraint ties the base yaw to the tool's) likewise from
    # the grasp orientation -- off by default: the clamp helps some side grasps but costs rim grasps their
    # feasibility; a top grasp's reach is never clamped (the wrist roll turns it freely). None: as mapped
    max_turn: float | None = np.deg2rad(45.0)
    max_turn_reach: float | None = None
    solver: str = "scp"  # "scp" (a sequence of Clarabel SOCPs), or the full NLP with "snopt" / "ipopt" (slower)
