"""A plan drawn into Meshcat: goal ghosts, gripper and base paths, the motion models' mixture centres,
optionally the teacher's demonstrations, and (without a simulation) a kinematic playback of the planned
joint trajectory."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Rgba, Role
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from tai_drake.demos.format import Demonstration
from tai_drake.learning.learned import LearnedTask
from tai_drake.learning.motion import phase_frames
from tai_drake.planning.motion_plan import StepMotion, concatenate_motions
from tai_drake.planning.plan import Plan
from tai_drake.scenario import Scenario
from tai_drake.state import State
from tai_drake.visualization.replay import GHOST_RGBA, draw_ghost, draw_path, draw_spheres, object_shapes
from tai_drake.visualization.replay_page import LegendEntry, write_replay_page
from tai_drake.world.assembly import add_scenario_models

GHOST_INFLATE = 1.06  # goal ghosts a little larger than the object, visible round it once it is there
GRIPPER_RGBA = Rgba(0.85, 0.1, 0.75, 1.0)  # magenta, as in the paper's figures
BASE_RGBA = Rgba(0.1, 0.45, 0.95, 1.0)
DEMO_HAND_RGBA = Rgba(0.95, 0.5, 0.05, 0.8)  # orange: the teacher's hand
DEMO_TORSO_RGBA = Rgba(0.35, 0.35, 0.4, 0.8)  # grey, at the floor: the teacher's torso (the base's counterpart)
DEMO_OBJECT_RGBA = Rgba(0.55, 0.55, 0.55, 0.6)
# the motion models' mixture centres per phase; release is cyan, not green: green is the goal ghosts'
PHASE_RGBA = {"reach": Rgba(0.95, 0.75, 0.1, 0.55), "manipulate": Rgba(0.9, 0.2, 0.2, 0.55),
              "release": Rgba(0.1, 0.75, 0.85, 0.55)}

PLAN_LEGEND = (
    LegendEntry(GRIPPER_RGBA, "planned gripper path (tool frame)"),
    LegendEntry(BASE_RGBA, "planned base path (on the floor)"),
    LegendEntry(GHOST_RGBA, "goal pose of each moved object (translucent ghost)"),
    *(LegendEntry(rgba, f"motion model's mixture centres: {phase}") for phase, rgba in PHASE_RGBA.items()),
)
DEMO_LEGEND = (
    LegendEntry(DEMO_HAND_RGBA, "demonstrations: the teacher's hand"),
    LegendEntry(DEMO_TORSO_RGBA, "demonstrations: the teacher's torso (on the floor)"),
    LegendEntry(DEMO_OBJECT_RGBA, "demonstrations: the objects moved"),
)


def mixture_centres(learned: LearnedTask, step) -> dict[str, np.ndarray]:
    """World positions of the gripper means of each phase's mixture, re-anchored to the step's frames."""
    skill = learned.skills.get(step.action)
    if skill is None:
        return {}
    O_s = step.state_before.pose(step.action).GetAsMatrix4()
    O_g = step.state_after.pose(step.action).GetAsMatrix4()
    out = {}
    for phase, model in skill.motion.phases.items():
        frames = np.asarray(phase_frames(phase, O_s, O_g)).reshape(-1, 4, 4)
        centres = []
        for fm, T in zip(model.frame_models_, frames, strict=False):
            mix = fm.reanchored(T)[0]
            centres.append(np.asarray(mix.means)[:, 1:4])
        if centres:
            out[phase] = np.vstack(centres)
    return out


def draw_plan(meshcat: Meshcat, world, plan: Plan, learned: LearnedTask | None = None) -> None:
    """Overlay a plan on a Meshcat scene (under ``/plan``)."""
    meshcat.Delete("/plan")
    for i, step in enumerate(plan.steps):
        root = f"/plan/step{i + 1}_{step.action}"
        draw_ghost(meshcat, f"{root}/goal", object_shapes(world, step.action, Role.kProximity), step.goal_pose,
                   inflate=GHOST_INFLATE)
        m = step.payload
        if isinstance(m, StepMotion) and len(m.gripper_path) > 1:
            draw_path(meshcat, f"{root}/gripper_path", m.gripper_path.T, GRIPPER_RGBA, 4.0)
            base = np.column_stack([m.base_path[:, :2], np.full(len(m.base_path), 0.02)])
            draw_path(meshcat, f"{root}/base_path", base.T, BASE_RGBA, 4.0)
        if learned is not None:
            for phase, c in mixture_centres(learned, step).items():
                draw_spheres(meshcat, f"{root}/gmm_{phase}", c, 0.012, PHASE_RGBA.get(phase, PHASE_RGBA["reach"]))


def draw_demonstrations(meshcat: Meshcat, demonstrations: Mapping[str, Demonstration],
                        moved_at_least: float = 0.05) -> int:
    """The teacher's hand, torso (at the floor) and every object that moved more than ``moved_at_least`` m (the
    tracker's noise spans ~2 cm), as paths under ``/demos/<name>`` (toggle them in Meshcat's control panel);
    returns how many demonstrations were drawn."""
    meshcat.Delete("/demos")
    for name, demo in demonstrations.items():
        root = f"/demos/{name}"
        draw_path(meshcat, f"{root}/hand", np.asarray(demo.hand)[:, :3, 3].T, DEMO_HAND_RGBA, 2.0)
        torso = np.asarray(demo.torso)[:, :3, 3].copy()
        torso[:, 2] = 0.01
        draw_path(meshcat, f"{root}/torso", torso.T, DEMO_TORSO_RGBA, 2.0)
        for obj, T in demo.objects.items():
            p = np.asarray(T)[:, :3, 3]
            if np.ptp(p, axis=0).max() > moved_at_least:
                draw_path(meshcat, f"{root}/{obj}", p.T, DEMO_OBJECT_RGBA, 2.0)
    return len(demonstrations)


def kinematic_playback(scenario: Scenario, plan: Plan, meshcat: Meshcat, *, dt: float = 0.1,
                       start: State | None = None, q_start: np.ndarray | None = None) -> None:
    """Record the planned motion (no physics): robot joints from the plan, carried objects on the tool.

    An empty plan shows the start state (``start``, default the scenario's) with the robot at ``q_start``.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    models = add_scenario_models(plant, scenario, hinged=False)
    plant.Finalize()
    vis = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                         MeshcatVisualizerParams(role=Role.kIllustration))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    motions = [s.payload for s in plan.steps if isinstance(s.payload, StepMotion)]
    times, q, starts = concatenate_motions(motions)
    state = plan.steps[0].state_before if plan.steps else (start or scenario.initial())
    movable = set(scenario.movable_objects)

    def put(name, X):
        if name in movable:
            plant.SetFreeBodyPose(pc, models.object_bodies[name], X)

    if len(times) == 0:
        for name in movable:
            put(name, state.pose(name))
        if q_start is not None:
            plant.SetPositions(pc, models.robot, q_start)
        vis.ForcedPublish(vis.GetMyContextFromRoot(context))
        return

    for name in movable:
        put(name, state.pose(name))
    vis.StartRecording()
    tool_frames = {}
    for t in np.arange(0.0, times[-1] + 1e-9, dt):
        i = min(int(np.searchsorted(times, t)), len(times) - 1)
        plant.SetPositions(pc, models.robot, q[i])
        for (m, t0), step in zip(starts, [s for s in plan.steps if isinstance(s.payload, StepMotion)], strict=True):
            frame = tool_frames.setdefault(m.side, plant.GetFrameByName(f"{m.side}_gripper_tool_frame", models.robot))
            if t0 + m.t_grasp <= t < t0 + m.t_release:
                put(m.object, frame.CalcPoseInWorld(pc) @ RigidTransform(m.X_GO))
            elif t >= t0 + m.t_release:
                put(m.object, step.state_after.pose(m.object))
        context.SetTime(t)
        vis.ForcedPublish(vis.GetMyContextFromRoot(context))
    vis.StopRecording()
    vis.PublishRecording()


def write_replay(meshcat: Meshcat, path: str | os.PathLike, legend: Sequence[LegendEntry] = PLAN_LEGEND, *,
                 title: str = "", progress: Callable[[str], None] | None = None) -> Path:
    """Save what Meshcat shows as one self-contained HTML file: the animation compacted, ``legend`` (default:
    the plan's drawings; add ``DEMO_LEGEND`` with the demonstrations) in a corner, the controls open
    (``replay_page.write_replay_page``)."""
    return write_replay_page(meshcat, path, legend, title=title, progress=progress).path
