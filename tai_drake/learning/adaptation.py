"""Adapting a human demonstration to the PR2: the paper's graph optimisation ("Learning the Action Trajectory").

The teacher's hand and torso trajectories are turned into a gripper and base trajectory the robot can execute,
following the human as closely as possible and deviating only as far as the robot's capabilities demand.

Graph. Each phase (reach, manipulate, release) is subsampled to nodes ``node_spacing`` apart (at most
``max_nodes_per_phase`` per phase; phase boundaries are shared nodes). Per node the decision variables are the
gripper position ``p_i`` (3) and the base pose ``x_i, y_i, yaw_i`` (bounded), plus one torso height per
action. The gripper ORIENTATION is not a variable: it is fixed per node to the mapped human orientation
(``R_WH_i R_HG``), blended toward the grasp (reach) or release (release phase) orientation where the node
checks demand it. Fixed orientations keep the heading constraint linear and the program small. Release nodes
turn at most ``max_turn`` from the release orientation (the teacher's hand turns as it lets go; the gripper
retreats without copying that). Free nodes within 0.2 m of the grasp / release pose start blended toward its
orientation and approach line by their proximity (``approach_blend``).

Grasp. The robot grasp ``X_OG`` is discrete: the ``k_grasps`` candidates of ``grasps.grasp_candidates``
nearest to the human grasp (``grasps.rank_grasps``) are each solved; they are checked in the order of
(solver success, objective + ``w_grasp_choice`` * human distance^2) and the first that passes the node checks
at every node wins; otherwise the one with the highest feasible share (on a tie the one nearer the human's).

Terms (weights in ``AdaptationConfig``):
- follow: ``w_follow * |p_i - p_target_i|^2`` at the free nodes, ``X_WG_target = X_WH (X_OH^-1 X_OG)``;
- base: ``w_base * |b_i - b_nom_i|^2 + w_yaw * (yaw_i - yaw_nom_i)^2``; ``b_nom`` is the teacher's torso moved by
  one constant offset (in the torso frame) that puts the manipulate-phase gripper at the robot's nominal reach
  (``RingModel.nominal_reach`` ahead of the shoulder), ``yaw_nom`` the torso heading;
- smoothness: ``w_smooth_gripper`` and ``w_smooth_base`` times ``dt * |a_i|^2`` with ``a_i`` the finite-difference
  acceleration at node ``i`` (second differences of unequal spacing);
- torso: ``w_torso * (torso - torso_nominal)^2``;
- grasp (hard): the reach ends and the release starts at ``X_WO X_OG``; during manipulation every gripper node is
  ``X_WO_i X_OG`` exactly (bounding-box equalities), so the object moves as demonstrated (doors: the arc);
- base speed (hard, linear): per segment an octagon circumscribing the ``v_base * dt`` disc shrunk by
  ``cos(pi/8)`` (so the true speed is <= v_base), and ``|dyaw| <= yaw_rate * dt``;
- furniture (hard, linear, softened by the SCP slack; ``_footprint_rows``): each robot part (``robot_parts``: the
  base body, and the spine behind the torso, which meets table tops) stays ``footprint_margin`` outside each
  furniture footprint (``furniture_footprints``) whose heights it overlaps, on the side of the face that
  separates them at the current base iterate (so a base beside a table leg may slide under the top);
- reachable ring (hard, ``RingModel``): horizontal shoulder-gripper distance in ``[r_min, r_max]`` (interpolated
  between the side- and top-approach bands by the approach's downward component), the gripper's bearing from
  the shoulder within ``[bearing_min, bearing_max]`` of the base heading, gripper height above the shoulder pan
  axis in ``[dz_min, dz_max]`` (the torso variable moves the shoulder), and for horizontal-ish approaches the
  approach heading within ``heading_max`` of the base yaw.

Checks and tightening. Every node is checked on the real PR2 model with ``Kinematics.track`` (base fixed at the
node's pose, joint limits, collisions with the scene; objects from ``state_before`` while reaching, the object
carried during manipulation, ``state_after`` while releasing). A contact of the carried object with the scene
that does not involve the robot is the demonstration's own object pose (tracking noise, a lid sliding off its
box): it is reported ("demonstrated object contact: ...") but counted feasible, since the adaptation keeps the
demonstrated object path by construction. Failing nodes (and ``tighten_neighbours`` around
them) get a narrower ring (``tighten_r_max`` / ``tighten_r_min`` per round) and their orientation blended further
toward the grasp/release orientation; then the program is solved again, at most ``rounds`` rounds. A side
grasp's reach still short of full share is then adapted once more with its orientation clamped within
``fallback_turn_reach`` of the grasp's, and the better of the two kept.

IK repair (``repair``, before the rules above; ``_repair``). The ring is a conservative summary of the reach
(the PR2 also reaches with the gripper beside or behind its shoulder, bearings down to -120 deg), and a base
pushed by half-plane cuts rarely finds its way round a table. So each run of failing nodes is first solved on
the robot model: a chained IK (``_ik_step``) from the feasible node before the run, each node seeded with the
previous node's joints, the base free but confined to the base-speed box around the previous base
(``repair_speed_share``), the torso fixed, joint limits and 5 mm clearance; where the box is too tight, a
base-free ``Kinematics.solve`` from the same seed; a phase with no feasible node is first anchored by a
multi-seed search (``repair_fallbacks``). A solved node becomes *repaired*: its base is held at the IK base
(``w_ik_base`` per m^2, ``w_ik_yaw`` per rad^2), a free gripper node at the position solved for
(``w_ik_gripper`` per m^2), the ring, height and heading constraints are dropped there (the IK solution is
the proof of reach), the torso is held from the first repair on, and the next check also tries that node's
IK from the repair's joints (same base-fixed check, another seed). Repaired nodes keep their orientation and
ring bands (the rules above skip them).

Frames of the output: ``PhaseTrajectory.gripper`` is the PR2 tool frame (``r_gripper_tool_frame``: x = approach,
fingers close along y) in the WORLD frame; ``base`` is ``(x, y, yaw)`` of ``base_footprint`` in the world,
yaw unwrapped; ``X_OG`` is the tool frame in the object frame; ``torso`` the torso lift (m) for the action.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from pydrake.math import RigidTransform
from pydrake.solvers import ClarabelSolver, IpoptSolver, MathematicalProgram, SnoptSolver
from pydrake.symbolic import cos, sin
from scipy.spatial.transform import Rotation, Slerp

from tai_drake.learning.grasps import (
    GraspCandidate,
    HandModel,
    grasp_candidates,
    rank_grasps,
)
from tai_drake.learning.trajectory import PHASES, PhaseTrajectory
from tai_drake.poses import (
    invert,
    min_jerk,
    planar_rotation,
    rotation_distance,
    slerp_matrices,
    to_rigid_transform,
    wrap_angle,
)
from tai_drake.state import BasePose, State
from tai_drake.world.kinematics import Carried, Kinematics
from tai_drake.world.shapes import object_primitives

_log = logging.getLogger(__name__)

# ---------------------------------------------------------------------------------------------- inputs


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


# ---------------------------------------------------------------------------------------------- config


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
    """Every weight and limit of the adaptation (see the module docstring for the terms)."""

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
    # table tops when the gripper works just above them (Task 2's cereal placing: r_upper_arm - table), and a
    # fixed lift keeps the SCP from stalling at its initial torso guess (free, a demo kept 0.15 and 0.60 share).
    # Task 2 cereal mean/min 0.81/0.60 -> 0.87/0.72, Task 1 lid 0.96/0.85 -> 0.97/0.90, small_box 0.88/0.78 ->
    # 0.87/0.80. torso_nominal None: the world's start torso (the planner keeps it during actions)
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
    # m, from 0.45 m up at the nominal torso) as a part ((0.05, 0.265), (0.23, 0.205), (0.45, 1.2)) removed
    # Task 2's cereal left-forearm hits (mean/min share 0.71/0.57 -> 0.77/0.55) but kept the base so far from
    # the table that the lid's top grasp lost to a rim pinch.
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
    # IK repair of failing nodes (``_repair``): a base-free, collision-free IK seeded from the nearest feasible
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
    # go and leaves (80-170 deg for Task 2's cereal), which a retreating gripper need not copy (it drags the
    # base round with it). ``max_turn_reach``: reach nodes of a side grasp (approach as horizontal as
    # ``heading_min_horizontal``, where the heading constraint ties the base yaw to the tool's) likewise from
    # the grasp orientation -- off: at 45 deg Task 2's cereal rose 0.77 -> 0.82 mean share, but Task 1's lid
    # lost its rim grasp (0.97 -> 0.94); a top grasp's reach is never clamped (the wrist roll turns it freely).
    # None: as mapped
    max_turn: float | None = np.deg2rad(45.0)
    max_turn_reach: float | None = None
    # ... but a side grasp's reach still short of full share after its rounds is adapted once more with the
    # clamp at ``fallback_turn_reach`` (same grasp, fresh tightening) and the better attempt kept: Task 2's
    # cereal demonstration 3 turns the teacher's hand ~90 deg in its last 0.6 s into the shelf (share 0.91 ->
    # 0.98; in Task 3's world 0.88 -> 0.965), while Task 1's lid keeps its unclamped 1.00 (clamped: 0.94).
    # None: no second attempt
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


# ---------------------------------------------------------------------------------------------- outputs


@dataclass(frozen=True)
class NodeReport:
    """One graph node's verdict after adaptation: feasible for the PR2, or why not (the shares come from these)."""
    phase: str
    index: int  # within the phase
    time: float
    feasible: bool
    reason: str = ""


@dataclass(frozen=True, eq=False)
class AdaptedAction:
    """The robot-suited version of one demonstrated action (frames: see the module docstring)."""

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
            "node_reports": [r.__dict__.copy() for r in self.node_reports],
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


# ---------------------------------------------------------------------------------------------- nodes


@dataclass(frozen=True, eq=False)
class _Nodes:
    """The graph's nodes over the whole action; phase boundaries are shared nodes."""

    times: np.ndarray  # (N,)
    phase_slices: Mapping[str, slice]
    hand: np.ndarray  # (N, 4, 4)
    torso_xy: np.ndarray  # (N, 2)
    torso_yaw: np.ndarray  # (N,) unwrapped
    object: np.ndarray  # (N, 4, 4)
    phase_of: np.ndarray  # (N,) index into PHASES (boundary nodes: manipulate)


def _interp_poses(t_src: np.ndarray, T: np.ndarray, t: np.ndarray) -> np.ndarray:
    t_src = np.asarray(t_src, float)
    T = np.asarray(T, float)
    out = np.tile(np.eye(4), (len(t), 1, 1))
    if len(t_src) == 1:
        out[:] = T[0]
        return out
    tc = np.clip(t, t_src[0], t_src[-1])
    for k in range(3):
        out[:, k, 3] = np.interp(tc, t_src, T[:, k, 3])
    out[:, :3, :3] = Slerp(t_src, Rotation.from_matrix(T[:, :3, :3]))(tc).as_matrix()
    return out


def _phase_times(times: np.ndarray, cfg: AdaptationConfig) -> np.ndarray:
    t0, t1 = float(times[0]), float(times[-1])
    n = int(np.clip(round((t1 - t0) / cfg.node_spacing) + 1, cfg.min_nodes_per_phase, cfg.max_nodes_per_phase))
    return np.linspace(t0, t1, n)


def build_nodes(action: SegmentedActionLike, cfg: AdaptationConfig) -> _Nodes:
    """Subsample the three phases to nodes and interpolate the human streams onto them.

    The two boundary nodes (grasp, release) belong to the manipulate phase and take its data and times; the
    reach ends and the release starts there.
    """
    man = action.phases["manipulate"]
    t_man = _phase_times(man.times, cfg)
    reach, rel = action.phases["reach"], action.phases["release"]
    t_reach = _phase_times(np.array([reach.times[0], t_man[0]]), cfg)[:-1]
    t_rel = _phase_times(np.array([t_man[-1], rel.times[-1]]), cfg)[1:]
    parts = [(reach, t_reach), (man, t_man), (rel, t_rel)]
    times = np.concatenate([t for _, t in parts])
    hand = np.concatenate([_interp_poses(ph.times, ph.hand, t) for ph, t in parts])
    torso = np.concatenate([_interp_poses(ph.times, ph.torso, t) for ph, t in parts])
    obj = np.concatenate([_interp_poses(ph.times, ph.object, t) for ph, t in parts])
    n_r, n_m = len(t_reach), len(t_man)
    slices = {"reach": slice(0, n_r + 1), "manipulate": slice(n_r, n_r + n_m),
              "release": slice(n_r + n_m - 1, len(times))}
    phase_of = np.concatenate([np.zeros(n_r, int), np.ones(n_m, int), np.full(len(t_rel), 2)])
    yaw = np.unwrap(np.arctan2(torso[:, 1, 0], torso[:, 0, 0]))
    return _Nodes(times, slices, hand, torso[:, :2, 3].copy(), yaw, obj, phase_of)


# ---------------------------------------------------------------------------------------------- targets


@dataclass(frozen=True, eq=False)
class _Footprint:
    """A piece of furniture seen from above: rectangle centre (2,), axes (2, 2) as columns, half sizes (2,)."""

    centre: np.ndarray
    axes: np.ndarray
    half: np.ndarray
    owner: str
    z_range: tuple[float, float] = (0.0, np.inf)


@dataclass(frozen=True, eq=False)
class _Targets:
    """Per node: gripper target pose, which nodes are fixed, orientation, ring bands and the base nominal."""

    gripper: np.ndarray  # (N, 4, 4) position target + the (fixed) orientation used
    fixed: np.ndarray  # (N,) bool: position fixed (grasp, manipulation, release start)
    r_min: np.ndarray
    r_max: np.ndarray
    base_nom: np.ndarray  # (N, 3)
    heading: np.ndarray  # (N,) gripper approach heading (unwrapped near base_nom yaw), nan = unconstrained
    X_HG_reach: np.ndarray
    X_HG_release: np.ndarray
    torso_floor: float = 0.0
    cuts: tuple[tuple[int, np.ndarray, float], ...] = ()
    ready_start: tuple[np.ndarray, float] | None = None  # ready tool (x, y) in the base frame, z above the torso
    footprints: tuple[_Footprint, ...] = ()
    torso_xy: np.ndarray | None = None  # (N, 2) the teacher's torso
    base_ik: np.ndarray | None = None  # (N, 3) IK-verified base poses of repaired nodes (nan elsewhere)
    grip_ik: np.ndarray | None = None  # (N, 3) the gripper positions those solutions reach
    torso_fixed: float | None = None  # the torso the repairs were verified at

    def repaired(self) -> np.ndarray:
        """(N,) bool: nodes whose base comes from a verified IK solution (the ring model does not bind there)."""
        if self.base_ik is None:
            return np.zeros(len(self.fixed), bool)
        return np.all(np.isfinite(self.base_ik), axis=1)


@dataclass
class _Tightening:
    """What the node checks have taught one grasp's program so far (mutable, per grasp, across rounds)."""

    blend: np.ndarray  # (N,) orientation (and approach-line) blend toward the grasp / release pose, 0..1
    dr_min: np.ndarray  # (N,) m added to r_min
    dr_max: np.ndarray  # (N,) m taken off r_max
    torso_floor: float = 0.0  # lower bound of the torso
    cuts: list[tuple[int, np.ndarray, float]] = field(default_factory=list)  # node, u, bound: u . b_xy <= bound
    base_ik: np.ndarray | None = None  # (N, 3) base of a collision-free IK solution found by ``_repair`` (nan: none)
    grip_ik: np.ndarray | None = None  # (N, 3) the gripper position it was solved for
    rot_ik: np.ndarray | None = None  # (N, 3, 3) a deviated free node's tool orientation (nan: as targeted)
    q_hint: dict[tuple[str, int], np.ndarray] = field(default_factory=dict)  # (phase, index) -> that solution's q
    torso_fixed: float | None = None  # the torso the repairs were solved at (held from then on)

    @staticmethod
    def zero(n: int) -> _Tightening:
        return _Tightening(np.zeros(n), np.zeros(n), np.zeros(n), base_ik=np.full((n, 3), np.nan),
                           grip_ik=np.full((n, 3), np.nan), rot_ik=np.full((n, 3, 3), np.nan))


_APPROACH_ZONE = 0.2  # m around the grasp / release pose where the approach line may replace the human path


def _toward_line(p: np.ndarray, g: np.ndarray, a: np.ndarray, beta: float) -> np.ndarray:
    """``p`` moved a share ``beta`` toward the approach line through ``g`` (along ``a``), on its outer side."""
    if np.linalg.norm(p - g) > _APPROACH_ZONE:  # far from the grasp the human's path stays
        return p
    s = min(float(a @ (p - g)), 0.0)
    return p + beta * (g + s * a - p)


def _pose_blend(A: np.ndarray, B: np.ndarray, w: float) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = (1.0 - w) * A[:3, 3] + w * B[:3, 3]
    out[:3, :3] = slerp_matrices(A[:3, :3], B[:3, :3], float(w))
    return out


def _planar(b: np.ndarray) -> np.ndarray:
    c, s = np.cos(b[2]), np.sin(b[2])
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = b[:2]
    return T


def _robot_path_targets(G_human: np.ndarray, u: np.ndarray, G_end: np.ndarray, ready: np.ndarray | None,
                        cfg: AdaptationConfig) -> np.ndarray:
    """Reach targets a robot can use (``u`` = reach time share 0..1; release: pass the nodes reversed).

    The human's hand starts wherever it hung (mapped: ~160 deg from the robot's ready tool orientation) and
    sweeps in sideways; copying that makes the learned reach start far from where the planner's robot starts
    (the ready arm, ``ready`` = per node ready tool pose at the nominal base) and brush the object. So:

    - ``u`` in [0, ready_blend]: the ready pose blends (quintic) into the mapped human pose;
    - ``u`` in [1 - 2 approach_share, 1 - approach_share]: the human pose blends into the pre-grasp pose,
      ``approach_length`` back along the grasp's tool x axis, with the grasp orientation;
    - ``u`` in [1 - approach_share, 1]: straight along the tool x axis from the pre-grasp to the grasp.
    """
    out = G_human.copy()
    pre = G_end.copy()
    pre[:3, 3] = G_end[:3, 3] - cfg.approach_length * G_end[:3, 0]
    a = cfg.approach_share
    for i, ui in enumerate(u):
        T = G_human[i]
        if ready is not None and cfg.ready_start:
            T = _pose_blend(ready[i], T, float(min_jerk(ui / cfg.ready_blend)))
        if ui >= 1.0 - a:
            w = float(min_jerk((ui - (1.0 - a)) / a))
            T = pre.copy()
            T[:3, 3] = (1.0 - w) * pre[:3, 3] + w * G_end[:3, 3]
        else:
            T = _pose_blend(T, pre, float(min_jerk((ui - (1.0 - 2.0 * a)) / a)))
        out[i] = T
    return out


def _base_nominal(nodes: _Nodes, G: np.ndarray, ring: RingModel, man: np.ndarray) -> np.ndarray:
    """The teacher's torso moved by one constant offset (torso frame) so that on average over the manipulate
    phase the gripper sits at the nominal reach straight ahead of the shoulder."""
    N = len(nodes.times)
    _, _, r_nom = ring.bands(G[:, :3, 0])
    c, s = np.cos(nodes.torso_yaw), np.sin(nodes.torso_yaw)
    d = G[:, :2, 3] - nodes.torso_xy
    g_T = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)  # gripper in torso frame
    g_nom = np.stack([ring.shoulder_xy[0] + r_nom, np.full(N, ring.shoulder_xy[1])], axis=1)
    delta = np.mean(g_T[man] - g_nom[man], axis=0)
    base_xy = nodes.torso_xy + np.stack([c * delta[0] - s * delta[1], s * delta[0] + c * delta[1]], axis=1)
    return np.column_stack([base_xy, nodes.torso_yaw])


def _behind_the_gripper(base_nom: np.ndarray, G: np.ndarray, head: np.ndarray, ring: RingModel,
                        ease: float = np.deg2rad(20.0)) -> np.ndarray:
    """Base nominals where the teacher faced away from the tool's approach, moved behind the gripper.

    A teacher may carry a box by its end and turn to walk on (Task 2: facing the table, the box still held
    out toward the cabinet): the torso-based nominal then faces up to 90 deg off the approach, beyond the
    ``heading_max`` the robot's arm allows, and the program starts on the wrong side of the table with no way
    round it (the footprint rows keep the side the base is on). Where the heading gap passes
    ``heading_max - ease`` the nominal blends (quintic, over ``ease``) into the base that has the gripper at
    the nominal reach straight ahead of the shoulder, facing the approach.
    """
    gap = np.abs(wrap_angle(base_nom[:, 2] - head))
    w = np.where(np.isfinite(head), min_jerk((np.nan_to_num(gap) - (ring.heading_max - ease)) / ease), 0.0)
    if not np.any(w > 0.0):
        return base_nom
    _, _, r_nom = ring.bands(G[:, :3, 0])
    yaw = np.nan_to_num(head)
    c, s = np.cos(yaw), np.sin(yaw)
    ax, ay = ring.shoulder_xy[0] + r_nom, ring.shoulder_xy[1]
    behind = np.column_stack([G[:, 0, 3] - (c * ax - s * ay), G[:, 1, 3] - (s * ax + c * ay), yaw])
    out = base_nom.copy()
    out[:, :2] = (1.0 - w[:, None]) * base_nom[:, :2] + w[:, None] * behind[:, :2]
    out[:, 2] = base_nom[:, 2] + w * wrap_angle(yaw - base_nom[:, 2])
    return out


def _targets(nodes: _Nodes, X_OG: np.ndarray, cfg: AdaptationConfig, tight: _Tightening,
             ready_B: np.ndarray | None = None, footprints: Sequence[_Footprint] = ()) -> _Targets:
    sl = nodes.phase_slices
    i_grasp = sl["reach"].stop - 1
    i_release = sl["release"].start
    # the human's grasp offsets at grasp and at release (the hand may shift on the object meanwhile)
    X_OH_grasp = invert(nodes.object[i_grasp]) @ nodes.hand[i_grasp]
    X_OH_release = invert(nodes.object[i_release]) @ nodes.hand[i_release]
    X_HG_reach = invert(X_OH_grasp) @ X_OG
    X_HG_release = invert(X_OH_release) @ X_OG
    N = len(nodes.times)
    G = np.empty((N, 4, 4))
    fixed = np.zeros(N, bool)
    G_grasp = nodes.object[i_grasp] @ X_OG
    G_release = nodes.object[i_release] @ X_OG
    for i in range(N):
        if i <= i_grasp:
            G[i] = nodes.hand[i] @ X_HG_reach
        elif i >= i_release:
            G[i] = nodes.hand[i] @ X_HG_release
        if i_grasp <= i <= i_release:
            G[i] = nodes.object[i] @ X_OG
            fixed[i] = True
    ring = cfg.ring
    man = np.arange(sl["manipulate"].start, sl["manipulate"].stop)
    base_nom = _base_nominal(nodes, G, ring, man)
    ready = None if ready_B is None else np.stack([_planar(b) @ ready_B for b in base_nom])
    t = nodes.times
    reach = np.arange(0, i_grasp + 1)
    rel = np.arange(i_release, N)[::-1]  # the release is a reach backwards in time
    for idx, G_end in ((reach, G_grasp), (rel, G_release)) if cfg.shape_paths else ():
        u = (t[idx] - t[idx[0]]) / max(t[idx[-1]] - t[idx[0]], 1e-9)
        r = None if ready is None or idx is rel else ready[idx]
        G[idx] = _robot_path_targets(G[idx], u, G_end, r, cfg)
    side_grasp = bool(np.linalg.norm(G_grasp[:2, 0]) >= cfg.heading_min_horizontal)
    for i in np.flatnonzero(~fixed):
        limit = (cfg.max_turn_reach if side_grasp else None) if i <= i_grasp else cfg.max_turn
        if limit is None:
            continue
        R_end = (G_grasp if i <= i_grasp else G_release)[:3, :3]
        turn = float(rotation_distance(R_end, G[i, :3, :3]))
        if turn > limit:
            G[i, :3, :3] = slerp_matrices(R_end, G[i, :3, :3], limit / turn)
    for i in range(N):
        beta = float(np.clip(tight.blend[i], 0.0, 1.0))
        X_G = G_grasp if i <= i_grasp else G_release
        if cfg.approach_blend and not fixed[i]:  # near the grasp / release the gripper keeps to its approach line
            near = 1.0 - float(np.linalg.norm(G[i, :3, 3] - X_G[:3, 3])) / _APPROACH_ZONE
            beta = max(beta, float(min_jerk(near)))
        if beta > 0.0 and not fixed[i]:
            G[i, :3, :3] = slerp_matrices(G[i, :3, :3], X_G[:3, :3], beta)
            G[i, :3, 3] = _toward_line(G[i, :3, 3], X_G[:3, 3], X_G[:3, 0], beta)
    if tight.rot_ik is not None:  # deviated free nodes keep the orientation their repair reached
        dev = np.flatnonzero(np.all(np.isfinite(tight.rot_ik), axis=(1, 2)) & ~fixed)
        G[dev, :3, :3] = tight.rot_ik[dev]
    approach = G[:, :3, 0]
    r_min, r_max, _ = ring.bands(approach)
    r_min = r_min + tight.dr_min
    r_max = np.maximum(r_max - tight.dr_max, r_min + 0.02)
    horiz = np.linalg.norm(approach[:, :2], axis=1)
    head = np.arctan2(approach[:, 1], approach[:, 0])
    head = nodes.torso_yaw + wrap_angle(head - nodes.torso_yaw)
    head = np.where(horiz >= cfg.heading_min_horizontal, head, np.nan)
    if cfg.heading_nominal:
        base_nom = _behind_the_gripper(base_nom, G, head, ring)
    ready_start = None
    if ready_B is not None and cfg.ready_start and cfg.shape_paths:
        torso = 0.15 if cfg.torso_nominal is None else float(cfg.torso_nominal)  # ready_B was taken at this lift
        ready_start = (ready_B[:2, 3].copy(), float(ready_B[2, 3]) - torso)
    return _Targets(G, fixed, r_min, r_max, base_nom, head, X_HG_reach, X_HG_release, tight.torso_floor,
                    tuple(tight.cuts), ready_start, tuple(footprints), nodes.torso_xy,
                    None if tight.base_ik is None else tight.base_ik.copy(),
                    None if tight.grip_ik is None else tight.grip_ik.copy(), tight.torso_fixed)


# ---------------------------------------------------------------------------------------------- program


@dataclass(frozen=True, eq=False)
class _Solution:
    success: bool
    cost: float
    P: np.ndarray  # (N, 3)
    B: np.ndarray  # (N, 3)
    torso: float
    time: float


def _accel_rows(times: np.ndarray) -> list[tuple[int, float, float, float, float]]:
    """(i, c_prev, c_mid, c_next, weight dt) of the finite-difference acceleration at interior nodes."""
    rows = []
    for i in range(1, len(times) - 1):
        h0, h1 = times[i] - times[i - 1], times[i + 1] - times[i]
        a, c = 2.0 / (h0 * (h0 + h1)), 2.0 / (h1 * (h0 + h1))
        rows.append((i, a, -(a + c), c, 0.5 * (h0 + h1)))
    return rows


def _ring_linearisation(ring: RingModel, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``d = R(-yaw)(p - b) - s_B`` and its Jacobian wrt ``(px, py, bx, by, yaw)`` at ``v`` (N, 5)."""
    sx, sy = ring.shoulder_xy
    c, s = np.cos(v[:, 4]), np.sin(v[:, 4])
    ex, ey = v[:, 0] - v[:, 2], v[:, 1] - v[:, 3]
    dx = c * ex + s * ey - sx
    dy = -s * ex + c * ey - sy
    J = np.zeros((len(v), 2, 5))
    J[:, 0, :4] = np.stack([c, s, -c, -s], axis=1)
    J[:, 1, :4] = np.stack([-s, c, s, -c], axis=1)
    J[:, 0, 4] = dy + sy
    J[:, 1, 4] = -(dx + sx)
    return np.stack([dx, dy], axis=1), J


def ring_violation(ring: RingModel, tg: _Targets, P: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Per node: how far (m) the ring band and bearing wedge are violated (0 = satisfied)."""
    d, _ = _ring_linearisation(ring, np.column_stack([P[:, :2], B]))
    r = np.linalg.norm(d, axis=1)
    bearing = np.arctan2(d[:, 1], d[:, 0])
    out = np.maximum.reduce([tg.r_min - r, r - tg.r_max, np.zeros(len(r))])
    over = np.maximum(bearing - ring.bearing_max, 0) + np.maximum(ring.bearing_min - bearing, 0)
    return np.where(tg.repaired(), 0.0, out + r * np.sin(np.minimum(over, np.pi / 2)))


def solve_program(nodes: _Nodes, tg: _Targets, cfg: AdaptationConfig,
                  initial: _Solution | None = None) -> _Solution:
    """One graph optimisation for fixed grasp, orientations and ring bands (``cfg.solver``: scp/snopt/ipopt)."""
    t0 = time.perf_counter()
    ring = cfg.ring
    N = len(nodes.times)
    prog = MathematicalProgram()
    P = prog.NewContinuousVariables(N, 3, "p")
    B = prog.NewContinuousVariables(N, 3, "b")
    tau = prog.NewContinuousVariables(1, "torso")[0]
    p_t = tg.gripper[:, :3, 3]
    # bounds (IPOPT needs them; the others converge faster with them)
    for i in range(N):
        if tg.fixed[i]:
            prog.AddBoundingBoxConstraint(p_t[i], p_t[i], P[i])
        else:
            prog.AddBoundingBoxConstraint(p_t[i] - 1.0, p_t[i] + 1.0, P[i])
    lo_xy = p_t[:, :2].min(axis=0) - 2.5
    hi_xy = p_t[:, :2].max(axis=0) + 2.5
    yaw_n = tg.base_nom[:, 2]
    prog.AddBoundingBoxConstraint(np.tile(lo_xy, (N, 1)).ravel(), np.tile(hi_xy, (N, 1)).ravel(),
                                  B[:, :2].ravel())
    prog.AddBoundingBoxConstraint(yaw_n - np.pi, yaw_n + np.pi, B[:, 2])
    torso_nom = 0.15 if cfg.torso_nominal is None else float(cfg.torso_nominal)
    torso_lo = min(max(ring.torso_min, tg.torso_floor), ring.torso_max)
    torso_hi = ring.torso_max
    if cfg.fix_torso:
        torso_lo = torso_hi = float(np.clip(max(torso_nom, tg.torso_floor), ring.torso_min, ring.torso_max))
    if tg.torso_fixed is not None:  # repairs were verified at this torso: a new one would void them
        torso_lo = torso_hi = float(tg.torso_fixed)
    repaired = tg.repaired()
    prog.AddBoundingBoxConstraint(torso_lo, torso_hi, tau)
    if tg.ready_start is not None:  # the reach starts at the ready tool pose relative to the base
        # a stiff quadratic, not equalities: Clarabel reported the equalities together with the bounding
        # boxes as infeasible although the program is feasible (any two of the three alone solve)
        xy, z_off = tg.ready_start
        y0 = float(tg.base_nom[0, 2])
        off = planar_rotation(y0) @ xy
        W = cfg.w_ready
        prog.AddQuadraticCost(W * (B[0, 2] - y0) ** 2, is_convex=True)
        for k in range(2):
            prog.AddQuadraticCost(W * (P[0, k] - B[0, k] - off[k]) ** 2, is_convex=True)
        prog.AddQuadraticCost(W * (P[0, 2] - tau - z_off) ** 2, is_convex=True)
    for i, u, bound in tg.cuts:  # base push-backs learned from collisions
        prog.AddLinearConstraint(u[0] * B[i, 0] + u[1] * B[i, 1] <= bound)
    # follow the human
    for i in np.flatnonzero(~tg.fixed):
        prog.AddQuadraticErrorCost(cfg.w_follow * np.eye(3), p_t[i], P[i])
    # base near its nominal
    Wb = np.diag([cfg.w_base, cfg.w_base, cfg.w_yaw])
    for i in range(N):
        prog.AddQuadraticErrorCost(Wb, tg.base_nom[i], B[i])
    # repaired nodes: base (and free gripper) held at the IK-verified pose
    Wk = np.diag([cfg.w_ik_base, cfg.w_ik_base, cfg.w_ik_yaw])
    for i in np.flatnonzero(repaired):
        prog.AddQuadraticErrorCost(Wk, tg.base_ik[i], B[i])
        if not tg.fixed[i]:
            prog.AddQuadraticErrorCost(cfg.w_ik_gripper * np.eye(3), tg.grip_ik[i], P[i])
    prog.AddQuadraticErrorCost(cfg.w_torso * np.eye(1), [torso_nom], [tau])
    # smoothness: finite-difference accelerations
    for i, a, b, c, w in _accel_rows(nodes.times):
        for k in range(3):
            if not (tg.fixed[i - 1] and tg.fixed[i] and tg.fixed[i + 1]):
                e = a * P[i - 1, k] + b * P[i, k] + c * P[i + 1, k]
                prog.AddQuadraticCost(cfg.w_smooth_gripper * w * e * e, is_convex=True)
            e = a * B[i - 1, k] + b * B[i, k] + c * B[i + 1, k]
            prog.AddQuadraticCost(cfg.w_smooth_base * w * e * e, is_convex=True)
    # base speed limits
    dirs = [(np.cos(a), np.sin(a)) for a in np.arange(8) * np.pi / 4]
    for i in range(N - 1):
        dt = nodes.times[i + 1] - nodes.times[i]
        lim = cfg.v_base * dt * np.cos(np.pi / 8)
        dx, dy = B[i + 1, 0] - B[i, 0], B[i + 1, 1] - B[i, 1]
        for ux, uy in dirs:
            prog.AddLinearConstraint(ux * dx + uy * dy <= lim)
        prog.AddLinearConstraint(B[i + 1, 2] - B[i, 2] <= cfg.yaw_rate * dt)
        prog.AddLinearConstraint(B[i, 2] - B[i + 1, 2] <= cfg.yaw_rate * dt)
    # height band and heading: linear
    for i in np.flatnonzero(~repaired):
        prog.AddLinearConstraint(P[i, 2] - tau, ring.shoulder_z0 + ring.dz_min, ring.shoulder_z0 + ring.dz_max)
        if np.isfinite(tg.heading[i]):
            prog.AddBoundingBoxConstraint(tg.heading[i] - ring.heading_max, tg.heading[i] + ring.heading_max,
                                          B[i, 2])
    # initial guess
    if initial is not None:
        P0, B0, tau0 = initial.P.copy(), initial.B.copy(), float(np.clip(initial.torso, torso_lo, torso_hi))
        P0[tg.fixed] = p_t[tg.fixed]
        B0[repaired] = tg.base_ik[repaired]
        free_rep = repaired & ~tg.fixed
        P0[free_rep] = tg.grip_ik[free_rep]
    else:
        P0, B0 = p_t.copy(), tg.base_nom.copy()
        tau0 = float(np.clip(np.median(p_t[:, 2]) - ring.shoulder_z0 + 0.05, torso_lo, torso_hi))
        B0 = _push_out_of_footprints(B0, tg, cfg)
    if cfg.solver == "scp":
        return _solve_scp(prog, P, B, tau, tg, cfg, P0, B0, tau0, t0)
    _add_ring_nonlinear(prog, P, B, tg, cfg)
    for row in _footprint_rows(tg, B0, cfg):
        _add_footprint_row(prog, B, row)
    guess = np.zeros(prog.num_vars())
    prog.SetDecisionVariableValueInVector(P, P0, guess)
    prog.SetDecisionVariableValueInVector(B, B0, guess)
    prog.SetDecisionVariableValueInVector(np.array([tau]), np.array([tau0]), guess)
    solver = IpoptSolver() if cfg.solver == "ipopt" else SnoptSolver()
    result = solver.Solve(prog, guess)
    return _Solution(bool(result.is_success()), float(result.get_optimal_cost()), result.GetSolution(P),
                     result.GetSolution(B), float(result.GetSolution(tau)), time.perf_counter() - t0)


def _add_ring_nonlinear(prog, P, B, tg: _Targets, cfg: AdaptationConfig) -> None:
    """The exact ring constraints for SNOPT/IPOPT: symbolic expressions or small Python bindings."""
    ring = cfg.ring
    sx, sy = ring.shoulder_xy
    sb_max, cb_max = np.sin(ring.bearing_max), np.cos(ring.bearing_max)
    sb_min, cb_min = np.sin(ring.bearing_min), np.cos(ring.bearing_min)

    def ring_fn(v):  # v = (px, py, bx, by, yaw): floats or AutoDiffXd
        c, s = np.cos(v[4]), np.sin(v[4])
        ex, ey = v[0] - v[2], v[1] - v[3]
        dx = c * ex + s * ey - sx
        dy = -s * ex + c * ey - sy
        return np.array([dx * dx + dy * dy, -sb_max * dx + cb_max * dy, sb_min * dx - cb_min * dy])

    for i in range(len(P)):
        if cfg.symbolic_ring:
            c, s = cos(B[i, 2]), sin(B[i, 2])
            ex, ey = P[i, 0] - B[i, 0], P[i, 1] - B[i, 1]
            dx = c * ex + s * ey - sx
            dy = -s * ex + c * ey - sy
            prog.AddConstraint(dx * dx + dy * dy, tg.r_min[i] ** 2, tg.r_max[i] ** 2)
            prog.AddConstraint(-sb_max * dx + cb_max * dy, -np.inf, 0.0)
            prog.AddConstraint(sb_min * dx - cb_min * dy, -np.inf, 0.0)
        else:
            prog.AddConstraint(ring_fn, [tg.r_min[i] ** 2, -np.inf, -np.inf], [tg.r_max[i] ** 2, 0.0, 0.0],
                               np.array([P[i, 0], P[i, 1], B[i, 0], B[i, 1], B[i, 2]]))


def _footprint_rows(tg: _Targets, Bk: np.ndarray, cfg: AdaptationConfig) -> list[tuple]:
    """Base keep-out, linearised at the base iterate ``Bk``: per node, robot part and nearby footprint one
    half-plane.

    A robot part (rectangle, offset ``o``, half sizes ``hx, hy`` in the base frame) reaches
    ``f = hx |cos phi| + hy |sin phi| - (o_x cos phi - o_y sin phi)`` beyond ``n . b`` along a footprint face
    normal ``n`` (``phi`` = yaw - heading of ``n``). The face is the separating one AT THE ITERATE: of the four
    faces, the one the part is farthest beyond (least inside, if it overlaps), so a base beside a table leg keeps
    to that side of the leg -- it may slide under the table top between the legs -- instead of one face's
    half-plane ruling out everything behind the leg. Footprints the part is more than ``footprint_range``
    away from at the iterate are left out (the trust region keeps the next iterate within ``scp_trust``).
    Linearised in yaw: ``n . b - f'(yaw_k) yaw >= n . c + h_n + margin + f(yaw_k) - f'(yaw_k) yaw_k``; exact at
    an SCP fixed point.
    """
    rows = []
    if not cfg.robot_parts or not tg.footprints:
        return rows
    reach = max(np.hypot(abs(ox) + hx, abs(oy) + hy) for (ox, oy), (hx, hy), _ in cfg.robot_parts)
    for fp in tg.footprints:
        parts = [p for p in cfg.robot_parts  # a part above the floor meets only what starts above its bottom
                 if not (fp.z_range[1] < p[2][0] or fp.z_range[0] > p[2][1]
                         or (p[2][0] > 0.0 and fp.z_range[0] < p[2][0]))]
        if not parts:
            continue
        far = np.max(np.abs((Bk[:, :2] - fp.centre) @ fp.axes) - fp.half, axis=1) > cfg.footprint_range + reach
        for i in np.flatnonzero(~far):
            b, yaw = Bk[i, :2], float(Bk[i, 2])
            d = fp.axes.T @ (b - fp.centre)
            for (ox, oy), (hx, hy), _ in parts:
                best = None
                for k in range(2):
                    n = (1.0 if d[k] >= 0.0 else -1.0) * fp.axes[:, k]
                    phi = yaw - float(np.arctan2(n[1], n[0]))
                    c, s_ = np.cos(phi), np.sin(phi)
                    f = hx * abs(c) + hy * abs(s_) - (ox * c - oy * s_)  # reach of the part along n beyond b
                    gap = abs(float(d[k])) - fp.half[k] - f
                    if best is None or gap > best[0]:
                        df = -hx * np.sign(c) * s_ + hy * np.sign(s_) * c + (ox * s_ + oy * c)
                        best = (gap, n, f, df, k)
                gap, n, f, df, k = best
                if gap > cfg.footprint_range:
                    continue
                bound = float(n @ fp.centre + fp.half[k] + cfg.footprint_margin + f - df * yaw)
                rows.append((i, n, df, bound))
    return rows


def _add_footprint_row(prog, B, row, sigma=None):
    i, n, k_yaw, bound = row
    if sigma is None:  # numeric coefficients: no symbolic expression to parse (many rows per SCP iterate)
        return prog.AddLinearConstraint(np.array([[n[0], n[1], -k_yaw]]), [bound], [np.inf], B[i])
    return prog.AddLinearConstraint(np.array([[n[0], n[1], -k_yaw, 1.0]]), [bound], [np.inf],
                                    np.array([B[i, 0], B[i, 1], B[i, 2], sigma[i]]))


def _push_out_of_footprints(B0: np.ndarray, tg: _Targets, cfg: AdaptationConfig) -> np.ndarray:
    """Initial guess: each nominal base moved out along the violated half-planes (a feasible-ish start)."""
    B = B0.copy()
    for _ in range(3):
        for i, n, k_yaw, bound in _footprint_rows(tg, B, cfg):
            gap = bound - (n @ B[i, :2] - k_yaw * B[i, 2])
            if gap > 0.0:
                B[i, :2] += gap * n
    return B


def _solve_scp(prog, P, B, tau, tg: _Targets, cfg: AdaptationConfig, P0, B0, tau0, t0) -> _Solution:
    """Sequential convex programming: the ring linearised about the last iterate, each iterate one SOCP.

    Per node, with ``d = R(-yaw)(p - b) - s_B`` linearised to ``d_lin``: ``|d_lin| <= r_max`` (Lorentz cone),
    ``n . d_lin >= r_min`` with ``n`` the last iterate's direction of ``d`` (a half-plane outside the inner
    circle: conservative), the bearing wedge as two half-planes, all softened by a slack ``sigma_i >= 0``
    (cost ``scp_slack_weight * sigma``) so every iterate is solvable; a trust region bounds each step. At a
    fixed point the linearisation is exact, so the converged iterate satisfies the true ring.
    """
    ring = cfg.ring
    N = len(P)
    sb_max, cb_max = np.sin(ring.bearing_max), np.cos(ring.bearing_max)
    sb_min, cb_min = np.sin(ring.bearing_min), np.cos(ring.bearing_min)
    sigma = prog.NewContinuousVariables(N, "sigma")
    prog.AddBoundingBoxConstraint(0.0, np.inf, sigma)
    prog.AddLinearCost(cfg.scp_slack_weight * np.ones(N), 0.0, sigma)
    solver = ClarabelSolver()
    Pk, Bk, tk = P0.copy(), B0.copy(), tau0
    success, cost = False, np.inf
    trust = cfg.scp_trust
    for _ in range(cfg.scp_iterations):
        v = np.column_stack([Pk[:, :2], Bk])
        d, J = _ring_linearisation(ring, v)
        n = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-6)
        added = []
        for i in np.flatnonzero(~tg.repaired()):
            x = np.array([P[i, 0], P[i, 1], B[i, 0], B[i, 1], B[i, 2]])
            off = d[i] - J[i] @ v[i]
            dl = [sum(J[i, r, k] * x[k] for k in range(5)) + off[r] for r in range(2)]  # linear expressions
            added.append(prog.AddLorentzConeConstraint(np.array([tg.r_max[i] + sigma[i], dl[0], dl[1]])))
            added.append(prog.AddLinearConstraint(n[i, 0] * dl[0] + n[i, 1] * dl[1] + sigma[i] >= tg.r_min[i]))
            added.append(prog.AddLinearConstraint(-sb_max * dl[0] + cb_max * dl[1] - sigma[i] <= 0.0))
            added.append(prog.AddLinearConstraint(sb_min * dl[0] - cb_min * dl[1] - sigma[i] <= 0.0))
        added.append(prog.AddBoundingBoxConstraint((Bk - trust).ravel(), (Bk + trust).ravel(), B.ravel()))
        added += [_add_footprint_row(prog, B, row, sigma) for row in _footprint_rows(tg, Bk, cfg)]
        result = solver.Solve(prog)
        for b in added:
            prog.RemoveConstraint(b)
        if not result.is_success():
            trust *= 2.0
            continue
        Pn, Bn, tn = result.GetSolution(P), result.GetSolution(B), float(result.GetSolution(tau))
        step = max(np.max(np.abs(Pn - Pk)), np.max(np.abs(Bn - Bk)), abs(tn - tk))
        Pk, Bk, tk = Pn, Bn, tn
        slack = float(np.max(result.GetSolution(sigma)))
        cost = float(result.get_optimal_cost()) - cfg.scp_slack_weight * float(np.sum(result.GetSolution(sigma)))
        viol = float(np.max(ring_violation(ring, tg, Pk, Bk)))
        if step < cfg.scp_tolerance and viol < cfg.scp_tolerance:
            success = slack < cfg.scp_tolerance
            break
    return _Solution(success, cost, Pk, Bk, tk, time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------------- checks


def _phase_trajectories(nodes: _Nodes, tg: _Targets, sol: _Solution) -> dict[str, PhaseTrajectory]:
    G = tg.gripper.copy()
    G[:, :3, 3] = sol.P
    G[tg.fixed, :3, 3] = tg.gripper[tg.fixed, :3, 3]  # exact: solver tolerance never leaks into the grasp
    return {name: PhaseTrajectory(nodes.times[sl], G[sl], sol.B[sl]) for name, sl in nodes.phase_slices.items()}


def check_nodes(world, kin: Kinematics, action: SegmentedActionLike, phases: Mapping[str, PhaseTrajectory],
                X_OG: np.ndarray, torso: float) -> list[NodeReport]:
    """Every node on the real robot model (see the module docstring); the world's state is restored."""
    return _check(world, kin, action, phases, X_OG, torso)[0]


def _set_phase_scene(world, action: SegmentedActionLike, name: str) -> None:
    """The objects as the node checks of phase ``name`` see them (the carried one is moved by the check)."""
    world.set_state(_complete_state(world, action.state_after if name == "release" else action.state_before),
                    robot_base=False)


def _check(world, kin: Kinematics, action: SegmentedActionLike, phases: Mapping[str, PhaseTrajectory],
           X_OG: np.ndarray, torso: float, hints: Mapping[tuple[str, int], np.ndarray] | None = None,
           restarts: int = 2) -> tuple[list[NodeReport], dict[str, np.ndarray]]:
    """``check_nodes`` and the joint positions it found per phase.

    Each phase is tracked in one pass (each node's IK warm-started from the previous node's joints). A node
    that fails and has a hint (the joints of a collision-free IK solution ``_repair`` found for it) is tracked
    once more from the hint, with the base and torso the node has now: IK from a different seed, the same
    check (base fixed, joint limits, collisions). A node still failing gets ``Kinematics.solve`` with the base
    fixed from the previous node's joints and ``restarts`` random seeds (the issue's check: IK at the node's
    base, joint limits, collisions); its report says so ("reached by IK from another seed"): the arm reaches it
    on another IK branch than its neighbour, so a path through both changes branch there.
    """
    saved_state = world.current_state()
    saved_q = world.robot_positions()
    reports: list[NodeReport] = []
    qs: dict[str, np.ndarray] = {}
    hints = hints or {}
    carried = Carried(action.object, to_rigid_transform(invert(X_OG)))
    try:
        traj0 = phases[PHASES[0]]
        q = world.robot_q(BasePose.from_array(traj0.base[0]), torso)
        for name in PHASES:
            traj = phases[name]
            _set_phase_scene(world, action, name)
            X = [to_rigid_transform(T) for T in traj.gripper]
            bases = [BasePose(float(b[0]), float(b[1]), float(b[2])) for b in traj.base]
            held = carried if name == "manipulate" else None
            res = kin.track(X, bases, torso, q, carried=held, stop_at_failure=False)  # a verdict per node
            for j in np.flatnonzero(~res.feasible):
                hint = hints.get((name, int(j)))
                if hint is not None:
                    again = kin.track([X[j]], [bases[j]], torso, hint, carried=held, stop_at_failure=False)
                    if again.feasible[0]:
                        res.q[j], res.feasible[j], res.reasons[j] = again.q[0], True, ""
                        continue
                if restarts and not _demonstrated_contact(res.reasons[j], action.object):
                    # tracking is one warm-started local solve: stuck on its branch it calls a node unreachable
                    # (or colliding) that IK from other seeds, the base where it is, reaches cleanly
                    seed = res.q[j - 1] if j > 0 else q
                    fresh = kin.solve(X[j], base=bases[j], torso=torso, q_seed=seed, carried=held,
                                      restarts=restarts, rng=np.random.default_rng(int(j)))
                    if fresh.success:
                        res.q[j], res.feasible[j] = fresh.q, True
                        res.reasons[j] = "reached by IK from another seed (tracking: " + res.reasons[j] + ")"
            qs[name] = res.q.copy()
            q = res.q[-1].copy()
            for j in range(len(traj)):
                ok, reason = bool(res.feasible[j]), res.reasons[j]
                if not ok and name == "manipulate" and _demonstrated_contact(reason, action.object):
                    # the carried object touches the scene at its DEMONSTRATED pose (tracking noise, a lid slid
                    # off its box): no choice of gripper or base changes that, so it does not count against them
                    ok, reason = True, "demonstrated object contact: " + reason
                reports.append(NodeReport(name, j, float(traj.times[j]), ok, reason))
    finally:
        world.set_state(saved_state)
        world.set_robot_positions(saved_q)
    return reports, qs


def _complete_state(world, state: State) -> State:
    """``state`` with the objects it lacks taken from the scenario's initial state (Task 3 learns from Task 2's
    action demonstrations, recorded without the room and its door: ``set_state`` would fail on them)."""
    missing = {n: X for n, X in world.scenario.initial().objects.items() if n not in state.objects}
    return replace(state, objects={**missing, **state.objects}) if missing else state


def _demonstrated_contact(reason: str, obj: str) -> bool:
    """A collision between the carried object and the scene/other objects, not involving the robot."""
    if not reason.startswith("collision ") or "pr2/" in reason:
        return False
    pair = reason[len("collision "):].rsplit(" (", 1)[0].split(" - ")
    return obj in pair


def _failing_global(nodes: _Nodes, reports: Sequence[NodeReport]) -> list[tuple[int, str]]:
    out = []
    for r in reports:
        if not r.feasible:
            out.append((nodes.phase_slices[r.phase].start + r.index, r.reason))
    return out


# ---------------------------------------------------------------------------------------------- main


_BODY_LINKS = ("base", "torso", "l_", "head", "laser")  # the right arm's links start with r_
_UPPER_ARM_LINKS = ("r_shoulder", "r_upper_arm")


def _tighten(tight: _Tightening, nodes: _Nodes, reports: Sequence[NodeReport], sol: _Solution,
             cfg: AdaptationConfig, skip: set[int] | frozenset[int] = frozenset()) -> None:
    """Learn from the failing nodes (rules by the reason ``Kinematics.track`` gives):

    - the robot's body (base, torso, left arm, head) hits something: the base backs off along its heading by the
      depth + ``tighten_push`` at those nodes (a linear cut ``u . b_xy <= u . b_xy_now - step``);
    - the right upper arm or shoulder hits something: the ring's inner radius grows (gripper farther out, arm
      straighter, elbow higher);
    - another right-arm link (not the fingers) hits something: the ring's outer radius shrinks (base closer, arm
      steeper);
    - a finger hits something: the orientation and approach-line blend grows (come in along the approach axis);
    - unreachable / joint limits: both ring radii move inward and the blend grows.
    """
    N = len(nodes.times)
    held = np.all(np.isfinite(tight.base_ik), axis=1) if tight.base_ik is not None else np.zeros(N, bool)
    for i, reason in _failing_global(nodes, reports):
        if i in skip:
            continue
        lo, hi = max(0, i - cfg.tighten_neighbours), min(N, i + cfg.tighten_neighbours + 1)
        nb = np.array([k for k in range(lo, hi) if not held[k]], int)  # repaired nodes keep their targets
        if len(nb) == 0:
            continue
        link = reason.split("pr2/")[1].split(" ")[0] if "pr2/" in reason else ""
        if "collision" in reason and link.startswith(_BODY_LINKS):
            depth = float(reason.rsplit("(", 1)[1].split(" ")[0]) / 1000.0 if "(" in reason else 0.0
            for j in nb:
                u = np.array([np.cos(sol.B[j, 2]), np.sin(sol.B[j, 2])])
                tight.cuts.append((j, u, float(u @ sol.B[j, :2]) - depth - cfg.tighten_push))
        elif "collision" in reason and link.startswith(_UPPER_ARM_LINKS):
            # the upper arm (or its shoulder) meets furniture: the arm is folded, its elbow hanging low next
            # to the body, so the gripper moves out on the ring (a straighter arm holds the elbow up); pulling
            # the base in (the forearm rule) would fold it further
            tight.dr_min[nb] += cfg.tighten_r_min
        elif "collision" in reason and "finger" not in link:
            tight.dr_max[nb] += cfg.tighten_r_max
        elif "collision" in reason:
            tight.blend[nb] += cfg.tighten_blend
        else:
            tight.dr_max[nb] += cfg.tighten_r_max
            tight.dr_min[nb] += cfg.tighten_r_min
            tight.blend[nb] += cfg.tighten_blend


def _ik_step(world, kin: Kinematics, X_WG: RigidTransform, q_seed: np.ndarray, torso: float,
             base_lo: np.ndarray, base_hi: np.ndarray, base_ref: np.ndarray, carried: Carried | None,
             min_distance: float = 0.005, deviation: AdaptationConfig | None = None) -> np.ndarray | None:
    """One node of a chained IK: tool at ``X_WG``, torso fixed, base free inside ``[base_lo, base_hi]`` (the
    base-speed box around the previous node's base), pulled toward ``base_ref`` (weight 1 per m^2, 0.3 per
    rad^2) and the arm toward the seed (0.1 per rad^2); joint limits and a ``min_distance`` clearance to
    everything but the carried object (``Kinematics.solve_in_base_box``, verified there as ``Kinematics.track``
    verifies a node); ``None`` if not found. ``deviation`` given: the tool only has to stay within its
    ``deviate_position`` / ``deviate_angle`` of ``X_WG`` and pays its ``w_deviate_*`` costs for leaving it
    (read the pose reached off the answer).
    """
    dev = None if deviation is None else (deviation.deviate_position, deviation.deviate_angle,
                                          deviation.w_deviate_position, deviation.w_deviate_angle)
    return kin.solve_in_base_box(X_WG, q_seed, torso, base_lo, base_hi, base_ref, carried,
                                 min_distance=min_distance, deviation=dev)


def _repair(world, kin: Kinematics, action: SegmentedActionLike, nodes: _Nodes,
            phases: Mapping[str, PhaseTrajectory], reports: Sequence[NodeReport], qs: Mapping[str, np.ndarray],
            X_OG: np.ndarray, sol: _Solution, tight: _Tightening, cfg: AdaptationConfig,
            tg_fixed: np.ndarray) -> set[int]:
    """Chained IK through every run of failing nodes: find base poses at which the robot model reaches them.

    Per phase and run of consecutive failing nodes: from the feasible node before the run (or, for a run at
    the phase start, backward from the one after it) each node of the run is solved by ``_ik_step`` seeded
    with the previous node's joints, its base confined to what the base speed limits allow from the previous
    base (``repair_speed_share`` of ``v_base`` / ``yaw_rate``) and pulled toward the program's base for it. A
    phase without any feasible node is anchored first: ``Kinematics.solve`` with the base free from eight
    bases around the gripper (0.7 m off, facing it), the heading closest to the program's base first (up to
    ``repair_fallbacks`` such searches per round). A free node (not ``tg_fixed``) the speed-boxed IK cannot
    solve where the program put the gripper is solved with the gripper free to deviate (``deviate_*``) before
    its base may jump. The chain stops at the first node it cannot solve. Every solved node gets ``base_ik``
    (held by ``w_ik_base`` / ``w_ik_yaw``), ``grip_ik`` (``w_ik_gripper``) and a
    hint for the next check. Returns the repaired global node indices.
    """
    saved_state = world.current_state()
    saved_q = world.robot_positions()
    carried = Carried(action.object, to_rigid_transform(invert(X_OG)))
    torso = float(sol.torso)
    fallbacks = cfg.repair_fallbacks
    done: set[int] = set()
    try:
        for name in PHASES:
            sl = nodes.phase_slices[name]
            ok = np.array([r.feasible for r in reports if r.phase == name])
            if ok.all():
                continue
            _set_phase_scene(world, action, name)
            held = carried if name == "manipulate" else None
            q_ph = np.array(qs[name], float)
            traj = phases[name]
            t = nodes.times[sl]
            free = ~tg_fixed[sl]
            bad = np.flatnonzero(~ok)
            runs = np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1)
            for run in runs:
                a, b = int(run[0]), int(run[-1])
                if a > 0:
                    order, prev = list(range(a, b + 1)), a - 1
                elif b < len(ok) - 1:
                    order, prev = list(range(b, a - 1, -1)), b + 1
                else:  # nothing feasible in the phase: anchor its first node by a multi-seed search
                    if fallbacks <= 0:
                        continue
                    fallbacks -= 1
                    X = to_rigid_transform(traj.gripper[a])
                    p, yaw_now = traj.gripper[a][:3, 3], float(sol.B[sl.start + a, 2])
                    res = None
                    for dyaw in np.deg2rad([0, 45, -45, 90, -90, 135, -135, 180]):
                        s0 = q_ph[a].copy()
                        yaw = yaw_now + dyaw
                        s0[world.base_indices] = [p[0] - 0.7 * np.cos(yaw), p[1] - 0.7 * np.sin(yaw), yaw]
                        res = kin.solve(X, base=None, torso=torso, q_seed=s0, carried=held, restarts=0)
                        if res.success:
                            break
                    if res is None or not res.success:
                        continue
                    q_ph[a] = res.q
                    _store_repair(tight, world, sl.start + a, name, a, res.q, traj, sol, done)
                    order, prev = list(range(a + 1, b + 1)), a
                stuck = _chain(world, kin, traj, t, q_ph, order, prev, sl.start, name, torso, held, sol, tight,
                               done, cfg, free)
                if stuck is not None and order[0] < order[-1] and b < len(ok) - 1:
                    # the forward chain broke inside the run: close the rest from the feasible node after it
                    _chain(world, kin, traj, t, q_ph, list(range(b, stuck - 1, -1)), b + 1, sl.start, name,
                           torso, held, sol, tight, done, cfg, free)
    finally:
        world.set_state(saved_state)
        world.set_robot_positions(saved_q)
    if done and tight.torso_fixed is None:
        tight.torso_fixed = torso
    return done


def _chain(world, kin: Kinematics, traj: PhaseTrajectory, t: np.ndarray, q_ph: np.ndarray, order: Sequence[int],
           prev: int, start: int, name: str, torso: float, held: Carried | None, sol: _Solution,
           tight: _Tightening, done: set[int], cfg: AdaptationConfig, free: np.ndarray) -> int | None:
    """``_repair``'s chained IK over the phase nodes ``order`` from the solved node ``prev``; the first node it
    cannot solve (``None``: all solved). ``free`` (per phase node): the gripper may deviate there."""
    share = cfg.repair_speed_share
    for k in order:
        dt = abs(float(t[k] - t[prev]))
        h = share * cfg.v_base * dt * np.cos(np.pi / 8) / np.sqrt(2.0)
        b_prev = q_ph[prev][world.base_indices]
        half = np.array([h, h, share * cfg.yaw_rate * dt])
        g = start + k
        ref = np.array(sol.B[g], float)
        ref[2] = b_prev[2] + wrap_angle(ref[2] - b_prev[2])
        X = to_rigid_transform(traj.gripper[k])
        q = _ik_step(world, kin, X, q_ph[prev], torso, b_prev - half, b_prev + half, ref, held)
        reached = None
        if q is None and free[k] and cfg.deviate:  # a free node: the gripper may leave the hand's path ...
            q = _ik_step(world, kin, X, q_ph[prev], torso, b_prev - half, b_prev + half, ref, held,
                         deviation=cfg)
            if q is not None:
                reached = world.tool_pose(kin.side, q).GetAsMatrix4()
        if q is None:  # ... else, boxed in, the base may jump (the program and the next round smooth it)
            res = kin.solve(X, base=None, torso=torso, q_seed=q_ph[prev], carried=held, restarts=0)
            q = res.q if res.success else None
        if q is None:
            return int(k)
        q_ph[k] = q
        _store_repair(tight, world, g, name, k, q, traj, sol, done, reached)
        prev = k
    return None


def _store_repair(tight: _Tightening, world, g: int, name: str, k: int, q: np.ndarray,
                  traj: PhaseTrajectory, sol: _Solution, done: set[int], reached: np.ndarray | None = None) -> None:
    """Hold node ``g`` at the repair's base (and gripper: as targeted, or the deviated pose ``reached``)."""
    b = np.array(q[world.base_indices], float)
    b[2] = sol.B[g, 2] + wrap_angle(b[2] - sol.B[g, 2])
    tight.base_ik[g] = b
    tight.grip_ik[g] = traj.gripper[k][:3, 3] if reached is None else reached[:3, 3]
    if reached is not None and tight.rot_ik is not None:
        tight.rot_ik[g] = reached[:3, :3]
    tight.q_hint[(name, int(k))] = np.array(q, float).copy()
    done.add(g)


def ready_tool_in_base(world, torso: float) -> np.ndarray:
    """``X_B_tool`` (4x4) of the ready arm (the world's nominal configuration, where the planner starts every
    reach after retracting) in ``base_footprint``, at the given torso lift."""
    q = world.robot_q(BasePose(0.0, 0.0, 0.0), torso)
    return world.tool_pose(world.arm, q).GetAsMatrix4()


def furniture_footprints(world, action: SegmentedActionLike, *, top_min: float = 0.02,
                         bottom_max: float = 1.6) -> list[_Footprint]:
    """Floor footprints of what the base must not drive into: every primitive of the fixed objects and of the
    hinged ones (doors) other than the acting object, posed as in ``state_before``, that spans heights the
    robot occupies (top above ``top_min``: no floor plates; bottom below ``bottom_max``: no lintels above the
    PR2's ~1.4 m head). Table tops count: the base spine would hit them if the base slid under. Objects a
    demonstration did not record (Task 3 learns from Task 2's, without the room) are posed as in the
    scenario's initial state, as the node checks pose them."""
    names = [o.name for o in world.scenario.objects
             if (o.fixed or o.hinge is not None) and o.name != action.object]
    before = _complete_state(world, action.state_before)  # as the node checks pose the scene
    out = []
    for name in names:
        if name not in before.objects:
            continue
        X_WO = before.pose(name).GetAsMatrix4()
        for prim in object_primitives(world, name):
            X = X_WO @ prim.X_BG.GetAsMatrix4()
            corners = (X_WO[:3, :3] @ prim.corners().T).T + X_WO[:3, 3]
            if corners[:, 2].max() < top_min or corners[:, 2].min() > bottom_max:
                continue
            if prim.kind == "box":
                h = 0.5 * np.asarray(prim.size, float)
            else:
                h = np.array([prim.size[0], prim.size[1], 0.5 * prim.size[2]]) if prim.kind != "sphere" \
                    else np.full(3, prim.size[0])
            R = X[:3, :3]
            # the body axis closest to vertical is dropped; the other two span the footprint
            kz = int(np.argmax(np.abs(R[2, :])))
            ks = [k for k in range(3) if k != kz]
            axes = R[:2, ks]
            axes = axes / np.maximum(np.linalg.norm(axes, axis=0, keepdims=True), 1e-9)
            half = np.array([np.sum(h * np.abs(R[:2, :].T @ axes[:, j])) for j in range(2)])
            out.append(_Footprint(X[:2, 3].copy(), axes, half, name,
                                  (float(corners[:, 2].min()), float(corners[:, 2].max()))))
    return out


def human_grasp(action: SegmentedActionLike) -> np.ndarray:
    """``X_OH`` (4x4): the teacher's hand in the object frame at the grasp (end of the reach)."""
    reach = action.phases["reach"]
    return invert(np.asarray(reach.object[-1])) @ np.asarray(reach.hand[-1])


@dataclass(frozen=True, eq=False)
class _Attempt:
    X_OG: np.ndarray
    grasp_distance: float
    phases: dict[str, PhaseTrajectory]
    reports: list[NodeReport]
    share: float
    torso: float
    rounds: int


def adapt_action(world, action: SegmentedActionLike, *, config: AdaptationConfig | None = None,
                 candidates: Sequence[GraspCandidate] | None = None,
                 kinematics: Kinematics | None = None) -> AdaptedAction:
    """Robot-suited gripper + base trajectories of one demonstrated action (see the module docstring)."""
    cfg = config or AdaptationConfig()
    t_start = time.perf_counter()
    kin = kinematics or Kinematics(world)
    cands = list(candidates) if candidates is not None else grasp_candidates(world, action.object)
    if not cands:
        raise ValueError(f"no grasp candidates for {action.object!r}")
    order, dist = rank_grasps(cands, human_grasp(action), hand=cfg.hand)
    if cfg.torso_nominal is None:
        cfg = replace(cfg, torso_nominal=float(world.scenario.initial().torso))
    ready_B = ready_tool_in_base(world, cfg.torso_nominal)
    footprints = furniture_footprints(world, action)
    nodes = build_nodes(action, cfg)
    N = len(nodes.times)
    # round 0 for each of the k nearest grasps
    solved = []
    for idx, d in zip(order[:cfg.k_grasps], dist[:cfg.k_grasps], strict=True):
        X_OG = cands[int(idx)].matrix()
        tg = _targets(nodes, X_OG, cfg, _Tightening.zero(N), ready_B, footprints)
        sol = solve_program(nodes, tg, cfg)
        solved.append((not sol.success, sol.cost + cfg.w_grasp_choice * d * d, X_OG, float(d), tg, sol))
    solved.sort(key=lambda s: (s[0], s[1]))
    best = _refine(world, kin, action, nodes, [s[2:] for s in solved[:cfg.k_checked]], cfg, ready_B, footprints,
                   t_start)
    if (best.share < 1.0 and cfg.fallback_turn_reach is not None and cfg.max_turn_reach is None
            and _side_grasp(nodes, best.X_OG, cfg)):
        clamped = replace(cfg, max_turn_reach=cfg.fallback_turn_reach)
        tg = _targets(nodes, best.X_OG, clamped, _Tightening.zero(N), ready_B, footprints)
        sol = solve_program(nodes, tg, clamped)
        alt = _refine(world, kin, action, nodes, [(best.X_OG, best.grasp_distance, tg, sol)], clamped, ready_B,
                      footprints, t_start)
        _log.debug("reach clamped to %.0f deg of the grasp: share %.3f (unclamped %.3f)",
                   np.rad2deg(cfg.fallback_turn_reach), alt.share, best.share)
        if alt.share > best.share + 1e-9:
            best = alt
    return AdaptedAction(action.object, best.X_OG, best.phases, best.share, tuple(best.reports),
                         time.perf_counter() - t_start, best.torso, best.rounds, best.grasp_distance)


def _side_grasp(nodes: _Nodes, X_OG: np.ndarray, cfg: AdaptationConfig) -> bool:
    """The tool approaches the object at grasp time as horizontally as the heading constraint asks for."""
    G_grasp = nodes.object[nodes.phase_slices["reach"].stop - 1] @ X_OG
    return bool(np.linalg.norm(G_grasp[:2, 0]) >= cfg.heading_min_horizontal)


def _refine(world, kin: Kinematics, action: SegmentedActionLike, nodes: _Nodes,
            solved: Sequence[tuple[np.ndarray, float, _Targets, _Solution]], cfg: AdaptationConfig,
            ready_B: np.ndarray, footprints: Sequence[_Footprint], t_start: float) -> _Attempt:
    """Check, repair, tighten and re-solve each solved grasp's program for up to ``cfg.rounds`` rounds; the
    attempt with the largest feasible share (on a tie: the grasp nearer the human's) wins."""
    N = len(nodes.times)
    best: _Attempt | None = None
    for X_OG, d, tg, sol in solved:
        tight = _Tightening.zero(N)
        for rnd in range(cfg.rounds + 1):
            if rnd > 0:
                tg = _targets(nodes, X_OG, cfg, tight, ready_B, footprints)
                sol = solve_program(nodes, tg, cfg, initial=sol)
            phases = _phase_trajectories(nodes, tg, sol)
            qs: dict[str, np.ndarray] = {}
            if cfg.check_nodes:
                reports, qs = _check(world, kin, action, phases, X_OG, sol.torso, tight.q_hint)
            else:
                reports = [NodeReport(n, j, float(t), sol.success) for n, p in phases.items()
                           for j, t in enumerate(p.times)]
            share = float(np.mean([r.feasible for r in reports]))
            attempt = _Attempt(X_OG, d, phases, reports, share, sol.torso, rnd)
            _log.debug("grasp %s round %d: share %.3f (program %s, %.2f s, %.1f s so far)",
                       np.round(X_OG[:3, 3], 3), rnd, share, "ok" if sol.success else "not converged", sol.time,
                       time.perf_counter() - t_start)
            if best is None or share > best.share + 1e-9 or (
                    share > best.share - 1e-9 and d < best.grasp_distance - 1e-9):
                best = attempt  # on a tie the grasp nearer the human's wins
            if share >= 1.0 or rnd == cfg.rounds:
                break
            repaired: set[int] = set()
            if cfg.repair and cfg.check_nodes:
                repaired = _repair(world, kin, action, nodes, phases, reports, qs, X_OG, sol, tight, cfg, tg.fixed)
                _log.debug("  repaired %d of %d failing nodes", len(repaired), sum(not r.feasible for r in reports))
            _tighten(tight, nodes, reports, sol, cfg, repaired)
        if best is not None and best.share >= 1.0:
            break
    assert best is not None
    return best


def adapted_follow_error(action: SegmentedActionLike, adapted: AdaptedAction, *,
                         hand: HandModel | None = None) -> dict[str, np.ndarray]:
    """Per phase: distance (m) of each adapted gripper node from the mapped human hand at that time."""
    X_OH = human_grasp(action)
    out = {}
    for name in PHASES:
        ph = action.phases[name]
        traj = adapted.phases[name]
        H = _interp_poses(ph.times, ph.hand, traj.times)
        if name == "release":
            rel = action.phases["release"]
            X_OH_r = invert(np.asarray(rel.object[0])) @ np.asarray(rel.hand[0])
            target = H @ (invert(X_OH_r) @ adapted.X_OG)
        else:
            target = H @ (invert(X_OH) @ adapted.X_OG)
        out[name] = np.linalg.norm(traj.positions - target[:, :3, 3], axis=1)
    return out


def ring_values(traj: PhaseTrajectory, torso: float, ring: RingModel | None = None) -> dict[str, np.ndarray]:
    """Per node: horizontal shoulder distance, bearing, height above the shoulder, approach heading vs base."""
    ring = ring or RingModel()
    b = traj.base
    c, s = np.cos(b[:, 2]), np.sin(b[:, 2])
    e = traj.positions[:, :2] - b[:, :2]
    dx = c * e[:, 0] + s * e[:, 1] - ring.shoulder_xy[0]
    dy = -s * e[:, 0] + c * e[:, 1] - ring.shoulder_xy[1]
    a = traj.gripper[:, :3, 0]
    head = wrap_angle(np.arctan2(a[:, 1], a[:, 0]) - b[:, 2])
    return {"r": np.hypot(dx, dy), "bearing": np.arctan2(dy, dx),
            "dz": traj.positions[:, 2] - ring.shoulder_z0 - torso, "heading": np.asarray(head),
            "horizontal": np.linalg.norm(a[:, :2], axis=1)}


__all__ = [
    "AdaptationConfig", "AdaptedAction", "NodeReport", "RingModel", "SegmentedActionLike", "PhaseDataLike",
    "adapt_action", "build_nodes", "check_nodes", "human_grasp", "adapted_follow_error", "ring_values",
    "solve_program",
]
