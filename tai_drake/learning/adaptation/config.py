"""What adaptation reads (a segmented action, by protocol) and every weight and limit it uses.

``RingModel`` summarises where the PR2's right arm reaches relative to its base; ``AdaptationConfig`` holds the
program's weights, the robot parts kept off furniture, the check, repair and tightening settings.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from tai_drake.learning.grasps import HandModel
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


@dataclass(frozen=True)
class AdaptationConfig:
    """Every weight and limit of the adaptation (the terms: ``adaptation.program``)."""

    node_spacing: float = 0.15  # s between nodes
    max_nodes_per_phase: int = 25
    min_nodes_per_phase: int = 3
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
    shape_paths: bool = False  # reach/release targets from _robot_path_targets (ready start, approach line)
    ready_start: bool = True  # with shape_paths: the reach starts at the robot's ready tool pose
    ready_blend: float = 0.5  # share of the reach over which the ready pose blends into the mapped human path
    approach_length: float = 0.10  # m: the reach ends / the release starts straight along the tool x axis ...
    approach_share: float = 0.3  # ... over this share of the phase (pre-grasp reached at 1 - share)
    w_ready: float = 1e5  # per m^2 / rad^2 off the ready start (stiff: ~0.1 mm against the follow terms)
    # the PR2 seen from above (base_footprint frame, our model's base_link collision boxes): the base body
    # (0.668 m square up to 0.30 m, top trim to 0.312 m) and the spine behind the torso (0.274 x 0.26 m,
    # centre 0.197 m behind the base centre, 0.30-0.70 m high: it meets table tops at 0.68-0.72 m). Each
    # part: centre offset (x, y), half sizes (x, y), height range; an obstacle only counts against the parts
    # whose height range it overlaps, so the base may slide under a table top between its legs as far as the
    # spine lets it. Parts above the floor meet only what starts above their bottom (table tops): tall
    # furniture is the base body's. The arms are not parts: the working arm is the ring's and the repair's
    # business; the idle LEFT arm parked beside its shoulder (``pr2.PARKED_ARM``: x -0.18..0.28 m, y 0.06..0.47
    # m, from 0.45 m up at the nominal torso) is not a part either: as one it kept the base so far from the
    # table that top grasps near a rim failed.
    robot_parts: tuple[tuple[tuple[float, float], tuple[float, float], tuple[float, float]], ...] = (
        ((0.0, 0.0), (0.334, 0.334), (0.0, 0.312)), ((-0.197, 0.0), (0.137, 0.13), (0.312, 0.70)))
    footprint_margin: float = 0.03  # m kept between the robot parts and furniture footprints
    footprint_range: float = 0.35  # m: footprints farther than this from a part at the base iterate are ignored
    tighten_push: float = 0.03  # m beyond the penetration depth the base backs off per round on such hits
    w_grasp_choice: float = 100.0  # per m^2 of human-grasp distance, when ranking solved candidates
    v_base: float = 0.5  # m/s
    yaw_rate: float = 1.0  # rad/s
    k_grasps: int = 3  # nearest candidates whose programs are solved
    k_checked: int = 2  # of those, how many (best first) may go through node checks and tightening
    rounds: int = 3  # re-solves after failed node checks
    tighten_r_max: float = 0.05  # m per round at failing nodes
    tighten_r_min: float = 0.03
    tighten_blend: float = 0.5  # orientation blend toward the grasp per round at failing free nodes
    tighten_neighbours: int = 2
    # IK repair of failing nodes (``repair_nodes``): a base-free, collision-free IK seeded from the nearest feasible
    # neighbour; the program then holds the base there (the ring model, a conservative summary of the reach,
    # does not bind at such nodes: the IK solution proves the node feasible)
    repair: bool = True
    w_ik_base: float = 1e4  # per m^2 of base off the IK-verified base at a repaired node
    w_ik_yaw: float = 1e3  # per rad^2 of heading off it
    w_ik_gripper: float = 1e4  # per m^2 of a free gripper node off the position the repair was solved for
    repair_fallbacks: int = 2  # per round: multi-seed anchor searches (phases without any feasible node)
    repair_speed_share: float = 0.8  # of the base speed limits a chained repair may use between two nodes
    # a free (reach / release) node the chained IK cannot solve where the program put the gripper may deviate:
    # the nearest collision-free tool pose within ``deviate_position`` (box, m) and ``deviate_angle`` of it,
    # costs ``w_deviate_position`` per m^2 and ``w_deviate_angle`` * (1 - cos angle) (the arm's 0.1 per rad^2 and
    # the base's 1 per m^2 weigh far less); the program then holds the gripper there (``w_ik_gripper``, the
    # orientation exactly). The paper's "deviate as necessary": a hand leaving a box low over the table top,
    # or sweeping its fingers through the box it let go, is moved where the PR2's arm fits
    deviate: bool = True
    deviate_position: float = 0.10
    deviate_angle: float = np.deg2rad(30.0)
    w_deviate_position: float = 1e3
    w_deviate_angle: float = 20.0
    heading_min_horizontal: float = 0.5  # heading constraint only where |approach_xy| >= this
    heading_nominal: bool = True  # base nominal behind the gripper where the teacher faced away (_behind_the_gripper)
    # release nodes turn at most ``max_turn`` from the release orientation: the teacher's hand turns as it lets
    # go and leaves (by up to ~170 deg), which a retreating gripper need not copy (it drags the base round
    # with it). ``max_turn_reach``: reach nodes of a side grasp (approach as horizontal as
    # ``heading_min_horizontal``, where the heading constraint ties the base yaw to the tool's) likewise from
    # the grasp orientation -- off by default: the clamp helps some side grasps but costs rim grasps their
    # feasibility; a top grasp's reach is never clamped (the wrist roll turns it freely). None: as mapped
    max_turn: float | None = np.deg2rad(45.0)
    max_turn_reach: float | None = None
    # ... but a side grasp's reach still short of full share after its rounds is adapted once more with the
    # clamp at ``fallback_turn_reach`` (same grasp, fresh tightening) and the better attempt kept: a teacher
    # who turns the hand sharply in the last moments of a reach is followed less literally, while reaches
    # that were fine unclamped keep their first attempt. None: no second attempt
    fallback_turn_reach: float | None = np.deg2rad(90.0)
    # free nodes within _APPROACH_ZONE (0.2 m) of the grasp / release pose start blended toward its orientation and
    # approach line by a quintic of their proximity (1 at the pose): fingers come in and leave along the approach
    # axis instead of sweeping sideways into the object (the tightening blend only adds to this)
    approach_blend: bool = True
    solver: str = "scp"  # "scp" (Clarabel SOCPs, ~ms each), or the full NLP with "snopt" / "ipopt" (seconds)
    scp_iterations: int = 30
    scp_tolerance: float = 1e-5  # m / rad: step and ring violation at convergence
    scp_trust: float = 0.3  # m / rad: largest base step per iterate
    scp_slack_weight: float = 1e4  # per m of ring violation in an iterate
    symbolic_ring: bool = False  # ring as symbolic expressions instead of small Python bindings
    check_nodes: bool = True
    ring: RingModel = field(default_factory=RingModel)
    hand: HandModel = field(default_factory=HandModel)
