"""What the simulated teacher knows of the scene, and its draws of start states and goals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from tai_drake.demos.teacher_settings import DEFAULT_SETTINGS, GenerationError, TeacherSettings
from tai_drake.poses import yaw_of
from tai_drake.scenario import Scenario, TeacherActionSpec
from tai_drake.state import State
from tai_drake.success import world_bounds


@dataclass(frozen=True)
class SceneKnowledge:
    """What the person knows of the scene: frames of the models, geometry bounds, door hinges."""

    handles: dict[str, np.ndarray]  # object -> X_OH of its ``handle`` frame (4x4)
    hinges: dict[str, np.ndarray]  # door -> X_W of the hinge frame (door pose when closed)
    bounds: dict[str, tuple[np.ndarray, np.ndarray]]


def scene_knowledge(world, scenario: Scenario) -> SceneKnowledge:
    """What the simulated teacher knows of the scene: the doors' handles and hinges (never the learner's input)."""
    plant = world.plant
    handles, hinges = {}, {}
    init = scenario.initial()
    for o in scenario.objects:
        inst = world.models.object_instances[o.name]
        if plant.HasFrameNamed("handle", inst):
            handles[o.name] = plant.GetFrameByName("handle", inst).GetFixedPoseInBodyFrame().GetAsMatrix4()
        if o.hinge is not None:
            carrier = world.models.object_instances[o.hinge.parent]
            X_PH = plant.GetFrameByName(o.hinge.frame, carrier).GetFixedPoseInBodyFrame()
            hinges[o.name] = (init.pose(o.hinge.parent) @ X_PH).GetAsMatrix4()
    return SceneKnowledge(handles, hinges, world_bounds(world))


# ------------------------------------------------------------------------------ start states and goals


def sample_start_state(scenario: Scenario, world, rng: np.random.Generator, max_attempts: int | None = None) -> State:
    """A start state drawn from the scenario's ``sampling`` ranges, collision-free with every object supported."""
    init = scenario.initial()
    ranges = scenario.sampling.objects
    attempts = max_attempts or scenario.sampling.max_attempts
    hinged = {o.name for o in scenario.objects if o.hinge is not None}
    for _ in range(attempts):
        objects = dict(init.objects)
        for name, rng_spec in ranges.items():
            if rng_spec.follow:
                continue
            X0 = init.pose(name)
            p = X0.translation().copy()
            yaw = yaw_of(X0)
            if rng_spec.x:
                p[0] = rng.uniform(*rng_spec.x)
            if rng_spec.y:
                p[1] = rng.uniform(*rng_spec.y)
            if rng_spec.yaw_deg:
                yaw = np.radians(rng.uniform(*rng_spec.yaw_deg))
            objects[name] = RigidTransform(RotationMatrix.MakeZRotation(yaw), p)
        for name, rng_spec in ranges.items():
            if rng_spec.follow:  # keep the start pose relative to the followed object (a lid on its box)
                X_rel = init.pose(rng_spec.follow).inverse() @ init.pose(name)
                objects[name] = objects[rng_spec.follow] @ X_rel
        state = State(objects)
        world.set_state(state, robot_base=False)
        if world.object_contacts(list(scenario.movable_objects)):
            continue
        if all(world.is_supported(n) for n in scenario.movable_objects if n not in hinged):
            return state
    raise GenerationError(f"{scenario.source}: sampling.objects: no collision-free, supported start state in "
                          f"{attempts} draws from the sampling ranges")


def sample_goal(scenario: Scenario, world, state: State, action: TeacherActionSpec, rng: np.random.Generator,
                settings: TeacherSettings = DEFAULT_SETTINGS) -> tuple[RigidTransform, int]:
    """A goal pose for ``action.object`` (mode drawn at random, jittered), collision-free and supported."""
    name = action.object
    hinged = scenario.object(name).hinge is not None
    for _ in range(settings.max_goal_attempts):
        mode = int(rng.integers(len(action.modes))) if action.modes else 0
        X_mode = action.modes[mode].transform() if action.modes else RigidTransform()
        jx = np.asarray(action.jitter_xyz, float) * rng.uniform(-1.0, 1.0, 3)
        jyaw = np.radians(action.jitter_yaw_deg) * rng.uniform(-1.0, 1.0)
        X_ref = state.pose(name) if action.reference == "self" else state.pose(action.reference)
        if action.reference != "self" and scenario.object(action.reference).symmetry == "z":
            # a round reference's yaw is an arbitrary label nobody sees: modes are taken in the room's axes at
            # its position (else "next to the bowl" lands on a random side, the object turned at random)
            X_ref = RigidTransform(X_ref.translation())
        if hinged:  # a door turns about its hinge: only the angle of the mode counts
            angle = yaw_of(X_mode) + jyaw
            hinge = scenario.object(name).hinge
            angle = float(np.clip(angle, np.radians(hinge.lower_deg), np.radians(hinge.upper_deg)))
            X_goal = X_ref @ RigidTransform(RotationMatrix.MakeZRotation(angle))
        else:
            X_goal = X_ref @ X_mode @ RigidTransform(RotationMatrix.MakeZRotation(jyaw), jx)
        goal_state = state.with_object(name, X_goal)
        world.set_state(goal_state, robot_base=False)
        if world.object_contacts([name]):
            continue
        if not hinged and not world.is_supported(name):
            continue
        return X_goal, mode
    raise GenerationError(f"{scenario.source}: teacher action on {name!r}: no collision-free, supported goal in "
                          f"{settings.max_goal_attempts} draws (check teacher.actions modes and jitter)")

