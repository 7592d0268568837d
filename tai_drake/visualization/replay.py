"""Plan overlays in Meshcat (goal ghosts, tool paths, GMM centres) and recorded executions as static HTML.

Everything here only draws: shapes come from a world's SceneGraph (planning or simulation world, anything with
``plant``, ``scene_graph`` and ``models.object_bodies``), so a ghost is exactly the object the planner saw.
``record_execution`` runs the simulation with Meshcat recording on, so ``meshcat.StaticHtml()`` holds the
animation and replays in a browser without a server.
"""

from __future__ import annotations

import base64
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, Rgba, Role, Shape, Sphere
from pydrake.math import RigidTransform

from tai_drake.atomic_files import write_text_atomic
from tai_drake.execution.simulate import ExecutionResult, execute
from tai_drake.execution.trajectory import ExecutionPlan, JointTrajectory
from tai_drake.scenario import Scenario
from tai_drake.world import pr2
from tai_drake.world.simulation_world import build_simulation

GHOST_RGBA = Rgba(0.15, 0.75, 0.3, 0.35)
PATH_RGBA = Rgba(0.95, 0.55, 0.1, 1.0)
SPHERE_RGBA = Rgba(0.2, 0.4, 0.95, 0.5)


def object_shapes(world, name: str, role: Role = Role.kIllustration) -> list[tuple[Shape, RigidTransform]]:
    """The object's shapes and their poses in its body frame (illustration role; proximity as fall-back)."""
    plant = world.plant
    inspector = world.scene_graph.model_inspector()
    frame = plant.GetBodyFrameIdOrThrow(world.models.object_bodies[name].index())
    gids = inspector.GetGeometries(frame, role) or inspector.GetGeometries(frame, Role.kProximity)
    return [(inspector.GetShape(g), inspector.GetPoseInFrame(g)) for g in gids]


def draw_ghost(meshcat: Meshcat, path: str, shapes: Sequence[tuple[Shape, RigidTransform]], X_WO: RigidTransform,
               rgba: Rgba = GHOST_RGBA, inflate: float = 1.0) -> None:
    """A translucent copy of an object at a goal pose, one Meshcat child per shape. ``inflate`` > 1 scales
    each shape about its own frame, so the ghost stays visible as a shell round the object once the object
    has reached the goal (a ghost exactly the object's size hides inside it)."""
    meshcat.Delete(path)
    for i, (shape, X_BG) in enumerate(shapes):
        child = f"{path}/{i}"
        meshcat.SetObject(child, shape, rgba)
        meshcat.SetTransform(child, X_WO @ X_BG)
        if inflate != 1.0:
            meshcat.SetProperty(child, "scale", [inflate] * 3)


def draw_path(meshcat: Meshcat, path: str, points: np.ndarray, rgba: Rgba = PATH_RGBA, width: float = 3.0) -> None:
    """A polyline through ``points`` (3 x N), e.g. a planned tool path."""
    points = np.asarray(points, float)
    if points.ndim != 2 or points.shape[0] != 3:
        raise ValueError(f"points must be 3 x N, got {points.shape}")
    meshcat.SetLine(path, points, width, rgba)


def draw_spheres(meshcat: Meshcat, path: str, centres: np.ndarray, radius: float = 0.01,
                 rgba: Rgba = SPHERE_RGBA) -> None:
    """Spheres at ``centres`` (N x 3), e.g. the means of a learned GMM."""
    centres = np.asarray(centres, float).reshape(-1, 3)
    meshcat.Delete(path)
    for i, c in enumerate(centres):
        meshcat.SetObject(f"{path}/{i}", Sphere(radius), rgba)
        meshcat.SetTransform(f"{path}/{i}", RigidTransform(c))


def tool_path(world, trajectory: JointTrajectory, side: str = "r", dt: float = 0.05) -> np.ndarray:
    """Tool-frame positions (3 x N) along a robot trajectory, by forward kinematics on the world's plant."""
    plant = world.plant
    robot = world.models.robot
    context = plant.CreateDefaultContext()
    frame = plant.GetFrameByName(pr2.tool_frame(side), robot)
    times = np.append(np.arange(trajectory.start_time, trajectory.end_time, dt), trajectory.end_time)
    out = np.zeros((3, len(times)))
    for i, t in enumerate(times):
        plant.SetPositions(context, robot, trajectory.value(t))
        out[:, i] = frame.CalcPoseInWorld(context).translation()
    return out


def write_html(meshcat: Meshcat, path: str | os.PathLike) -> Path:
    """``meshcat.StaticHtml()`` (scene plus any published recording) written atomically."""
    return write_text_atomic(path, meshcat.StaticHtml())


def html_has_animation(text: str) -> bool:
    """Does a StaticHtml page hold a recording? Meshcat embeds its commands as base64 msgpack blobs; the word
    "animation" alone is no proof (three.js mentions it), a decoded ``set_animation`` command is."""
    for blob in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", text):
        if b"set_animation" in base64.b64decode(blob):
            return True
    return False


def record_execution(scenario: Scenario, plan: ExecutionPlan, meshcat: Meshcat,
                     html_path: str | os.PathLike | None = None, *, overlays: bool = True,
                     **execute_kwargs) -> ExecutionResult:
    """Simulate ``plan`` with Meshcat recording (Start/Stop/PublishRecording inside ``execute``), with ghosts
    of the expected final poses and the planned tool paths drawn; optionally save the replay as HTML."""
    world = build_simulation(scenario, plan.start_state, plan.grasps, meshcat=meshcat)
    if overlays:
        if plan.expected_final is not None:
            for name in scenario.movable_objects:
                X_goal = plan.expected_final.pose(name)
                X_start = plan.start_state.pose(name)
                if np.linalg.norm(X_goal.translation() - X_start.translation()) > 1e-3 or not np.allclose(
                        X_goal.rotation().matrix(), X_start.rotation().matrix(), atol=1e-3):
                    draw_ghost(meshcat, f"plan/goal/{name}", object_shapes(world, name), X_goal)
        for side in sorted({g.side for g in plan.grasps} or {scenario.planner.arm}):
            draw_path(meshcat, f"plan/tool_path/{side}", tool_path(world, plan.trajectory, side))
    result = execute(scenario, plan, world=world, record=True, **execute_kwargs)
    if html_path is not None:
        write_html(meshcat, html_path)
    return result
