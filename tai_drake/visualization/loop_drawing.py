"""A closed-loop execution drawn into its replay: each disturbance where it struck, each re-planned path.

The drawings appear in the animation when their event happens (Meshcat ``visible`` keys in the recorded
animation): a red ghost where a disturbed object was and a red line to where it went, from the moment it
was moved; the re-planned gripper and base paths in orange from the moment of the re-plan, when the first
plan's drawings go out.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Meshcat, Rgba, Role

from tai_drake.execution.closed_loop import ClosedLoopRun
from tai_drake.planning.motion_plan import StepMotion
from tai_drake.visualization.replay import draw_ghost, draw_path, object_shapes
from tai_drake.visualization.replay_page import LegendEntry

DISTURBANCE_RGBA = Rgba(0.9, 0.1, 0.1, 0.4)
DISTURBANCE_LINE_RGBA = Rgba(0.9, 0.1, 0.1, 1.0)
REPLAN_GRIPPER_RGBA = Rgba(1.0, 0.55, 0.0, 1.0)
REPLAN_BASE_RGBA = Rgba(0.75, 0.4, 0.0, 1.0)

LOOP_LEGEND = (
    LegendEntry(DISTURBANCE_RGBA, "disturbance: where the object was (red ghost) and where it went (line)"),
    LegendEntry(REPLAN_GRIPPER_RGBA, "re-planned gripper path (from the re-plan on)"),
    LegendEntry(REPLAN_BASE_RGBA, "re-planned base path (on the floor)"),
)


def draw_closed_loop(meshcat: Meshcat, world, run: ClosedLoopRun) -> int:
    """Draw ``run``'s disturbances and re-plans under ``/loop`` and key their visibility into the recorded
    animation; returns how many drawings were keyed."""
    meshcat.Delete("/loop")
    animation = meshcat.get_mutable_recording()
    keyed = 0
    for k, a in enumerate(run.execution.disturbances, 1):
        if not a.applied or a.moved < 1e-3:
            continue
        obj = a.disturbance.object
        root = f"/loop/disturbance{k}_{obj}"
        draw_ghost(meshcat, f"{root}/was", object_shapes(world, obj, Role.kProximity), a.before, DISTURBANCE_RGBA)
        draw_path(meshcat, f"{root}/moved", np.array([a.before.translation(), a.after.translation()]).T,
                  DISTURBANCE_LINE_RGBA, 6.0)
        _visible_between(animation, root, a.disturbance.time_s, None)
        keyed += 1
    made = [r for r in run.replans if r.outcome == "new plan"]
    times = [r.t for r in made]
    for k, (t, plan) in enumerate(zip(times, run.plans, strict=True), 1):
        root = f"/loop/replan{k}"
        for i, step in enumerate(plan.steps, 1):
            m = step.payload
            if isinstance(m, StepMotion) and len(m.gripper_path) > 1:
                draw_path(meshcat, f"{root}/step{i}_{step.action}/gripper_path", m.gripper_path.T,
                          REPLAN_GRIPPER_RGBA, 4.0)
                base = np.column_stack([m.base_path[:, :2], np.full(len(m.base_path), 0.025)])
                draw_path(meshcat, f"{root}/step{i}_{step.action}/base_path", base.T, REPLAN_BASE_RGBA, 4.0)
        _visible_between(animation, root, t, times[k] if k < len(times) else None)
        keyed += 1
    if times:
        _visible_between(animation, "/plan", None, times[0])
    if keyed:
        meshcat.PublishRecording()
    return keyed


def _visible_between(animation, path: str, t_on: float | None, t_off: float | None) -> None:
    """``path`` shown in the animation from ``t_on`` (None: the start) until ``t_off`` (None: the end)."""
    animation.SetProperty(0, path, "visible", t_on is None)
    if t_on is not None:
        animation.SetProperty(animation.frame(t_on), path, "visible", True)
    if t_off is not None:
        animation.SetProperty(animation.frame(t_off), path, "visible", False)
