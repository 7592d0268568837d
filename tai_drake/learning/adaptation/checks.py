"""Every node checked on the real PR2 model.

``Kinematics.track`` with the base fixed at the node's pose, joint limits, collisions with the scene; objects
from ``state_before`` while reaching, the object carried during manipulation, ``state_after`` while releasing.
A contact of the carried object with the scene that does not involve the robot is the demonstration's own
object pose (tracking noise, a lid sliding off its box): it is reported ("demonstrated object contact: ...")
but counted feasible, since the adaptation keeps the demonstrated object path by construction.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from tai_drake.learning.adaptation.config import SegmentedActionLike
from tai_drake.learning.adaptation.graph import Nodes
from tai_drake.learning.adaptation.program import Solution
from tai_drake.learning.adaptation.results import NodeReport
from tai_drake.learning.adaptation.scene import set_phase_scene
from tai_drake.learning.adaptation.targets import Targets
from tai_drake.learning.trajectory import PHASES, PhaseTrajectory
from tai_drake.poses import (
    invert,
    to_rigid_transform,
)
from tai_drake.state import BasePose
from tai_drake.world.failures import Failure, FailureKind, describe
from tai_drake.world.kinematics import Carried, Kinematics


def phase_trajectories(nodes: Nodes, tg: Targets, sol: Solution) -> dict[str, PhaseTrajectory]:
    G = tg.gripper.copy()
    G[:, :3, 3] = sol.P
    G[tg.fixed, :3, 3] = tg.gripper[tg.fixed, :3, 3]  # exact: solver tolerance never leaks into the grasp
    return {name: PhaseTrajectory(nodes.times[sl], G[sl], sol.B[sl]) for name, sl in nodes.phase_slices.items()}


def check_nodes(world, kin: Kinematics, action: SegmentedActionLike, phases: Mapping[str, PhaseTrajectory],
                X_OG: np.ndarray, torso: float) -> list[NodeReport]:
    """Every node on the real robot model (see the module docstring); the world's state is restored."""
    return check_phases(world, kin, action, phases, X_OG, torso)[0]


def check_phases(world, kin: Kinematics, action: SegmentedActionLike, phases: Mapping[str, PhaseTrajectory],
           X_OG: np.ndarray, torso: float, hints: Mapping[tuple[str, int], np.ndarray] | None = None,
           restarts: int = 2) -> tuple[list[NodeReport], dict[str, np.ndarray]]:
    """``check_nodes`` and the joint positions it found per phase.

    Each phase is tracked in one pass (each node's IK warm-started from the previous node's joints). A node
    that fails and has a hint (the joints of a collision-free IK solution ``repair_nodes`` found for it) is tracked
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
            set_phase_scene(world, action, name)
            X = [to_rigid_transform(T) for T in traj.gripper]
            bases = [BasePose(float(b[0]), float(b[1]), float(b[2])) for b in traj.base]
            held = carried if name == "manipulate" else None
            res = kin.track(X, bases, torso, q, carried=held, stop_at_failure=False)  # a verdict per node
            notes: dict[int, str] = {}  # feasible nodes whose verdict came another way than tracking
            for j in np.flatnonzero(~res.feasible):
                hint = hints.get((name, int(j)))
                if hint is not None:
                    again = kin.track([X[j]], [bases[j]], torso, hint, carried=held, stop_at_failure=False)
                    if again.feasible[0]:
                        res.q[j], res.feasible[j], res.failures[j] = again.q[0], True, None
                        continue
                if restarts and not _demonstrated_contact(res.failures[j], action.object):
                    # tracking is one warm-started local solve: stuck on its branch it calls a node unreachable
                    # (or colliding) that IK from other seeds, the base where it is, reaches cleanly
                    seed = res.q[j - 1] if j > 0 else q
                    fresh = kin.solve(X[j], base=bases[j], torso=torso, q_seed=seed, carried=held,
                                      restarts=restarts, rng=np.random.default_rng(int(j)))
                    if fresh.success:
                        res.q[j], res.feasible[j] = fresh.q, True
                        notes[int(j)] = "reached by IK from another seed (tracking: " + res.reasons[j] + ")"
                        res.failures[j] = None
            qs[name] = res.q.copy()
            q = res.q[-1].copy()
            for j in range(len(traj)):
                ok, failure = bool(res.feasible[j]), res.failures[j]
                reason = notes.get(j, describe(failure))
                if not ok and name == "manipulate" and _demonstrated_contact(failure, action.object):
                    # the carried object touches the scene at its DEMONSTRATED pose (tracking noise, a lid slid
                    # off its box): no choice of gripper or base changes that, so it does not count against them
                    ok, reason = True, "demonstrated object contact: " + reason
                reports.append(NodeReport(name, j, float(traj.times[j]), ok, reason, None if ok else failure))
    finally:
        world.set_state(saved_state)
        world.set_robot_positions(saved_q)
    return reports, qs


def _demonstrated_contact(failure: Failure | None, obj: str) -> bool:
    """A collision between the carried object and the scene/other objects, not involving the robot."""
    if failure is None or failure.kind is not FailureKind.COLLISION or failure.involves_robot():
        return False
    return obj in failure.bodies
