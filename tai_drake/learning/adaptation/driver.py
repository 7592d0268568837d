"""Adapting one action: grasp candidates solved, checked, repaired and tightened round by round.

The robot grasp ``X_OG`` is discrete: the ``k_grasps`` candidates of ``grasps.grasp_candidates`` nearest to the
human grasp (``grasps.rank_grasps``) are each solved; they are checked in the order of (solver success,
objective + ``_W_GRASP_CHOICE`` * human distance^2) and the first that passes the node checks at every node
wins; otherwise the one with the highest feasible share (on a tie the one nearer the human's). A side grasp's
reach still short of full share is then adapted once more with its orientation clamped within
``_FALLBACK_TURN_REACH`` of the grasp's, and the better of the two kept.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from tai_drake.learning.adaptation.checks import check_phases, phase_trajectories
from tai_drake.learning.adaptation.config import (
    HEADING_MIN_HORIZONTAL,
    AdaptationConfig,
    SegmentedActionLike,
)
from tai_drake.learning.adaptation.graph import Nodes, build_nodes, human_grasp
from tai_drake.learning.adaptation.program import Solution, solve_program
from tai_drake.learning.adaptation.repair import repair_nodes
from tai_drake.learning.adaptation.results import AdaptedAction, NodeReport
from tai_drake.learning.adaptation.scene import (
    Footprint,
    furniture_footprints,
    ready_tool_in_base,
)
from tai_drake.learning.adaptation.targets import Targets, Tightening, build_targets
from tai_drake.learning.adaptation.tightening import tighten
from tai_drake.learning.grasps import GraspCandidate, grasp_candidates, rank_grasps
from tai_drake.learning.trajectory import PhaseTrajectory
from tai_drake.world.kinematics import Kinematics

_log = logging.getLogger(__name__)

_W_GRASP_CHOICE = 100.0  # per m^2 of human-grasp distance, when ranking solved candidates
_K_CHECKED = 2  # of the solved candidates, how many (best first) may go through node checks and tightening
# a side grasp's reach still short of full share after its rounds is adapted once more with the clamp at
# this angle of the grasp (same grasp, fresh tightening) and the better attempt kept: a teacher who turns
# the hand sharply in the last moments of a reach is followed less literally, while reaches that were fine
# unclamped keep their first attempt. None: no second attempt
_FALLBACK_TURN_REACH: float | None = np.deg2rad(90.0)
_CHECK_NODES = True  # check every node on the robot model (False: trust the program's success)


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
    order, dist = rank_grasps(cands, human_grasp(action))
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
        tg = build_targets(nodes, X_OG, cfg, Tightening.zero(N), ready_B, footprints)
        sol = solve_program(nodes, tg, cfg)
        solved.append((not sol.success, sol.cost + _W_GRASP_CHOICE * d * d, X_OG, float(d), tg, sol))
    solved.sort(key=lambda s: (s[0], s[1]))
    best = _refine(world, kin, action, nodes, [s[2:] for s in solved[:_K_CHECKED]], cfg, ready_B, footprints,
                   t_start)
    if (best.share < 1.0 and _FALLBACK_TURN_REACH is not None and cfg.max_turn_reach is None
            and _side_grasp(nodes, best.X_OG)):
        clamped = replace(cfg, max_turn_reach=_FALLBACK_TURN_REACH)
        tg = build_targets(nodes, best.X_OG, clamped, Tightening.zero(N), ready_B, footprints)
        sol = solve_program(nodes, tg, clamped)
        alt = _refine(world, kin, action, nodes, [(best.X_OG, best.grasp_distance, tg, sol)], clamped, ready_B,
                      footprints, t_start)
        _log.debug("reach clamped to %.0f deg of the grasp: share %.3f (unclamped %.3f)",
                   np.rad2deg(_FALLBACK_TURN_REACH), alt.share, best.share)
        if alt.share > best.share + 1e-9:
            best = alt
    return AdaptedAction(action.object, best.X_OG, best.phases, best.share, tuple(best.reports),
                         time.perf_counter() - t_start, best.torso, best.rounds, best.grasp_distance)


def _side_grasp(nodes: Nodes, X_OG: np.ndarray) -> bool:
    """The tool approaches the object at grasp time as horizontally as the heading constraint asks for."""
    G_grasp = nodes.object[nodes.phase_slices["reach"].stop - 1] @ X_OG
    return bool(np.linalg.norm(G_grasp[:2, 0]) >= HEADING_MIN_HORIZONTAL)


def _refine(world, kin: Kinematics, action: SegmentedActionLike, nodes: Nodes,
            solved: Sequence[tuple[np.ndarray, float, Targets, Solution]], cfg: AdaptationConfig,
            ready_B: np.ndarray, footprints: Sequence[Footprint], t_start: float) -> _Attempt:
    """Check, repair, tighten and re-solve each solved grasp's program for up to ``cfg.rounds`` rounds; the
    attempt with the largest feasible share (on a tie: the grasp nearer the human's) wins."""
    N = len(nodes.times)
    best: _Attempt | None = None
    for X_OG, d, tg, sol in solved:
        tight = Tightening.zero(N)
        for rnd in range(cfg.rounds + 1):
            if rnd > 0:
                tg = build_targets(nodes, X_OG, cfg, tight, ready_B, footprints)
                sol = solve_program(nodes, tg, cfg, initial=sol)
            phases = phase_trajectories(nodes, tg, sol)
            qs: dict[str, np.ndarray] = {}
            if _CHECK_NODES:
                reports, qs = check_phases(world, kin, action, phases, X_OG, sol.torso, tight.q_hint)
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
            if cfg.repair and _CHECK_NODES:
                repaired = repair_nodes(world, kin, action, nodes, phases, reports, qs, X_OG, sol, tight, cfg, tg.fixed)
                _log.debug("  repaired %d of %d failing nodes", len(repaired), sum(not r.feasible for r in reports))
            tighten(tight, nodes, reports, sol, repaired)
        if best is not None and best.share >= 1.0:
            break
    assert best is not None
    return best
