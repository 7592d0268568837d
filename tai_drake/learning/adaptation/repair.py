"""IK repair of failing nodes, before the tightening rules, through the ``Kinematics`` seam.

The ring is a conservative summary of the reach (the PR2 also reaches with the gripper beside or behind its
shoulder, bearings down to -120 deg), and a base pushed by half-plane cuts rarely finds its way round a table.
So each run of failing nodes is first solved on the robot model: a chained IK (``ik_step``) from the feasible
node before the run, each node seeded with the previous node's joints, the base free but confined to the
base-speed box around the previous base (``_SPEED_SHARE``), the torso fixed, joint limits and 5 mm
clearance; where the box is too tight, a base-free ``Kinematics.solve`` from the same seed; a phase with no
feasible node is first anchored by a multi-seed search (``_FALLBACKS``). A solved node becomes
*repaired*: its base is held at the IK base (stiff quadratics, ``adaptation.program``), a free gripper node
at the position solved for, the ring, height and heading constraints are dropped
there (the IK solution is the proof of reach), the torso is held from the first repair on, and the next check
also tries that node's IK from the repair's joints (same base-fixed check, another seed).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.learning.adaptation.config import (
    BASE_SPEED,
    BASE_YAW_RATE,
    AdaptationConfig,
    SegmentedActionLike,
)
from tai_drake.learning.adaptation.graph import Nodes
from tai_drake.learning.adaptation.program import Solution
from tai_drake.learning.adaptation.results import NodeReport
from tai_drake.learning.adaptation.scene import set_phase_scene
from tai_drake.learning.adaptation.targets import Tightening
from tai_drake.learning.trajectory import PHASES, PhaseTrajectory
from tai_drake.poses import (
    invert,
    to_rigid_transform,
    wrap_angle,
)
from tai_drake.world.kinematics import Carried, Kinematics

_FALLBACKS = 2  # per round: multi-seed anchor searches (phases without any feasible node)
_SPEED_SHARE = 0.8  # of the base speed limits a chained repair may use between two nodes
# a deviating node pays these per m^2 off the target position and times (1 - cos angle) off its orientation
# (the arm's 0.1 per rad^2 and the base's 1 per m^2 weigh far less)
_W_DEVIATE_POSITION = 1e3
_W_DEVIATE_ANGLE = 20.0


def ik_step(world, kin: Kinematics, X_WG: RigidTransform, q_seed: np.ndarray, torso: float,
            base_lo: np.ndarray, base_hi: np.ndarray, base_ref: np.ndarray, carried: Carried | None,
            min_distance: float = 0.005, deviation: AdaptationConfig | None = None) -> np.ndarray | None:
    """One node of a chained IK: tool at ``X_WG``, torso fixed, base free inside ``[base_lo, base_hi]`` (the
    base-speed box around the previous node's base), pulled toward ``base_ref`` (weight 1 per m^2, 0.3 per
    rad^2) and the arm toward the seed (0.1 per rad^2); joint limits and a ``min_distance`` clearance to
    everything but the carried object (``Kinematics.solve_in_base_box``, verified there as ``Kinematics.track``
    verifies a node); ``None`` if not found. ``deviation`` given: the tool only has to stay within its
    ``deviate_position`` / ``deviate_angle`` of ``X_WG`` and pays the ``_W_DEVIATE_*`` costs for leaving it
    (read the pose reached off the answer).
    """
    dev = None if deviation is None else (deviation.deviate_position, deviation.deviate_angle,
                                          _W_DEVIATE_POSITION, _W_DEVIATE_ANGLE)
    return kin.solve_in_base_box(X_WG, q_seed, torso, base_lo, base_hi, base_ref, carried,
                                 min_distance=min_distance, deviation=dev)


def repair_nodes(world, kin: Kinematics, action: SegmentedActionLike, nodes: Nodes,
            phases: Mapping[str, PhaseTrajectory], reports: Sequence[NodeReport], qs: Mapping[str, np.ndarray],
            X_OG: np.ndarray, sol: Solution, tight: Tightening, cfg: AdaptationConfig,
            tg_fixed: np.ndarray) -> set[int]:
    """Chained IK through every run of failing nodes: find base poses at which the robot model reaches them.

    Per phase and run of consecutive failing nodes: from the feasible node before the run (or, for a run at
    the phase start, backward from the one after it) each node of the run is solved by ``ik_step`` seeded
    with the previous node's joints, its base confined to what the base speed limits allow from the previous
    base (``_SPEED_SHARE`` of ``BASE_SPEED`` / ``BASE_YAW_RATE``) and pulled toward the program's base for it. A
    phase without any feasible node is anchored first: ``Kinematics.solve`` with the base free from eight
    bases around the gripper (0.7 m off, facing it), the heading closest to the program's base first (up to
    ``_FALLBACKS`` such searches per round). A free node (not ``tg_fixed``) the speed-boxed IK cannot
    solve where the program put the gripper is solved with the gripper free to deviate (``deviate_*``) before
    its base may jump. The chain stops at the first node it cannot solve. Every solved node gets ``base_ik``
    (held by the program), ``grip_ik`` and a
    hint for the next check. Returns the repaired global node indices.
    """
    saved_state = world.current_state()
    saved_q = world.robot_positions()
    carried = Carried(action.object, to_rigid_transform(invert(X_OG)))
    torso = float(sol.torso)
    fallbacks = _FALLBACKS
    done: set[int] = set()
    try:
        for name in PHASES:
            sl = nodes.phase_slices[name]
            ok = np.array([r.feasible for r in reports if r.phase == name])
            if ok.all():
                continue
            set_phase_scene(world, action, name)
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
           prev: int, start: int, name: str, torso: float, held: Carried | None, sol: Solution,
           tight: Tightening, done: set[int], cfg: AdaptationConfig, free: np.ndarray) -> int | None:
    """``repair_nodes``'s chained IK over the phase nodes ``order`` from the solved node ``prev``; the first node it
    cannot solve (``None``: all solved). ``free`` (per phase node): the gripper may deviate there."""
    share = _SPEED_SHARE
    for k in order:
        dt = abs(float(t[k] - t[prev]))
        h = share * BASE_SPEED * dt * np.cos(np.pi / 8) / np.sqrt(2.0)
        b_prev = q_ph[prev][world.base_indices]
        half = np.array([h, h, share * BASE_YAW_RATE * dt])
        g = start + k
        ref = np.array(sol.B[g], float)
        ref[2] = b_prev[2] + wrap_angle(ref[2] - b_prev[2])
        X = to_rigid_transform(traj.gripper[k])
        q = ik_step(world, kin, X, q_ph[prev], torso, b_prev - half, b_prev + half, ref, held)
        reached = None
        if q is None and free[k] and cfg.deviate:  # a free node: the gripper may leave the hand's path ...
            q = ik_step(world, kin, X, q_ph[prev], torso, b_prev - half, b_prev + half, ref, held,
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


def _store_repair(tight: Tightening, world, g: int, name: str, k: int, q: np.ndarray,
                  traj: PhaseTrajectory, sol: Solution, done: set[int], reached: np.ndarray | None = None) -> None:
    """Hold node ``g`` at the repair's base (and gripper: as targeted, or the deviated pose ``reached``)."""
    b = np.array(q[world.base_indices], float)
    b[2] = sol.B[g, 2] + wrap_angle(b[2] - sol.B[g, 2])
    tight.base_ik[g] = b
    tight.grip_ik[g] = traj.gripper[k][:3, 3] if reached is None else reached[:3, 3]
    if reached is not None and tight.rot_ik is not None:
        tight.rot_ik[g] = reached[:3, :3]
    tight.q_hint[(name, int(k))] = np.array(q, float).copy()
    done.add(g)
