"""A plan's step motions as one simulator command: joint trajectory, grasp events, start state."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.execution.trajectory import ExecutionPlan, GraspEvent, JointTrajectory
from tai_drake.planning.motion_plan import StepMotion, concatenate_motions
from tai_drake.planning.plan import Plan


def continuous_columns(world) -> list[int]:
    """Robot position indices of joints without limits (base heading, forearm and wrist rolls)."""
    lo, hi = world.q_lower, world.q_upper
    return [i for i in range(len(lo)) if not (np.isfinite(lo[i]) and np.isfinite(hi[i]))
            and i not in world.base_indices[:2]]


def execution_plan_from(plan: Plan, world, *, hold_s: float = 0.5) -> ExecutionPlan:
    """Concatenate the steps' motions (unwrapping continuous joints) and collect their grasps."""
    motions = [s.payload for s in plan.steps if isinstance(s.payload, StepMotion)]
    start = plan.steps[0].state_before if plan.steps else None
    times, q, starts = concatenate_motions(motions)
    if len(times) == 0:
        raise ValueError("the plan has no motion to execute")
    q = q.copy()
    cols = continuous_columns(world)
    q[:, cols] = np.unwrap(q[:, cols], axis=0)
    # hold the last configuration a moment so the simulation settles on the plan's end
    times = np.append(times, times[-1] + hold_s)
    q = np.vstack([q, q[-1]])
    grasps = [GraspEvent(m.object, m.side, t0 + m.t_grasp, t0 + m.t_release, RigidTransform(m.X_GO))
              for m, t0 in starts]
    final = plan.steps[-1].state_after if plan.steps else None
    return ExecutionPlan(JointTrajectory(times, q), tuple(grasps), start, final,
                         {"steps": [f"{s.action}/{s.template}" for s in plan.steps]})
