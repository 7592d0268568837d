"""What failing node checks teach the next round's program.

Failing nodes (and ``_NEIGHBOURS`` around them) get a narrower ring (``_R_MAX_STEP`` /
``_R_MIN_STEP`` per round), base cuts away from what the body hits, and their orientation blended further
toward the grasp/release orientation; then the program is solved again, at most ``rounds`` rounds. The rules
read the typed ``Failure`` of each node (kind, bodies, depth). Repaired nodes keep their orientation and ring
bands.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tai_drake.learning.adaptation.graph import Nodes
from tai_drake.learning.adaptation.program import Solution
from tai_drake.learning.adaptation.results import NodeReport
from tai_drake.learning.adaptation.targets import Tightening
from tai_drake.world.failures import Failure, FailureKind


def _failing_global(nodes: Nodes, reports: Sequence[NodeReport]) -> list[tuple[int, Failure | None]]:
    out = []
    for r in reports:
        if not r.feasible:
            out.append((nodes.phase_slices[r.phase].start + r.index, r.failure))
    return out


_BODY_LINKS = ("base", "torso", "l_", "head", "laser")  # the right arm's links start with r_


_UPPER_ARM_LINKS = ("r_shoulder", "r_upper_arm")

_PUSH = 0.03  # m beyond the penetration depth the base backs off per round on body hits
_R_MAX_STEP = 0.05  # m the ring's outer radius shrinks per round at failing nodes
_R_MIN_STEP = 0.03  # m the ring's inner radius grows per round at failing nodes
_BLEND_STEP = 0.5  # orientation blend toward the grasp per round at failing free nodes
_NEIGHBOURS = 2  # nodes either side of a failing one that are tightened with it


def tighten(tight: Tightening, nodes: Nodes, reports: Sequence[NodeReport], sol: Solution,
             skip: set[int] | frozenset[int] = frozenset()) -> None:
    """Learn from the failing nodes (rules by the reason ``Kinematics.track`` gives):

    - the robot's body (base, torso, left arm, head) hits something: the base backs off along its heading by the
      depth + ``_PUSH`` at those nodes (a linear cut ``u . b_xy <= u . b_xy_now - step``);
    - the right upper arm or shoulder hits something: the ring's inner radius grows (gripper farther out, arm
      straighter, elbow higher);
    - another right-arm link (not the fingers) hits something: the ring's outer radius shrinks (base closer, arm
      steeper);
    - a finger hits something: the orientation and approach-line blend grows (come in along the approach axis);
    - unreachable / joint limits: both ring radii move inward and the blend grows.
    """
    N = len(nodes.times)
    held = np.all(np.isfinite(tight.base_ik), axis=1) if tight.base_ik is not None else np.zeros(N, bool)
    for i, failure in _failing_global(nodes, reports):
        if i in skip:
            continue
        lo, hi = max(0, i - _NEIGHBOURS), min(N, i + _NEIGHBOURS + 1)
        nb = np.array([k for k in range(lo, hi) if not held[k]], int)  # repaired nodes keep their targets
        if len(nb) == 0:
            continue
        collision = failure is not None and failure.kind is FailureKind.COLLISION
        link = failure.robot_links[0] if collision and failure.robot_links else ""
        if collision and link.startswith(_BODY_LINKS):
            depth = round(failure.depth * 1000.0, 1) / 1000.0  # as reported, to 0.1 mm (the rules' tuning)
            for j in nb:
                u = np.array([np.cos(sol.B[j, 2]), np.sin(sol.B[j, 2])])
                tight.cuts.append((j, u, float(u @ sol.B[j, :2]) - depth - _PUSH))
        elif collision and link.startswith(_UPPER_ARM_LINKS):
            # the upper arm (or its shoulder) meets furniture: the arm is folded, its elbow hanging low next
            # to the body, so the gripper moves out on the ring (a straighter arm holds the elbow up); pulling
            # the base in (the forearm rule) would fold it further
            tight.dr_min[nb] += _R_MIN_STEP
        elif collision and "finger" not in link:
            tight.dr_max[nb] += _R_MAX_STEP
        elif collision:
            tight.blend[nb] += _BLEND_STEP
        else:
            tight.dr_max[nb] += _R_MAX_STEP
            tight.dr_min[nb] += _R_MIN_STEP
            tight.blend[nb] += _BLEND_STEP
