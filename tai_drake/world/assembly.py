"""Adding a scenario's robot, scenery and task objects to a MultibodyPlant.

Two flavours share this code: the *planning* world, where every movable task object (doors included) is a
free 6-DoF body whose pose is set from a state, and the *simulation* world, where doors hang on revolute
hinges at their carrier's ``door_hinge`` frame. Fixed furniture is welded where the initial state puts it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.parsing import (
    AddModel,
    ModelDirective,
    ModelDirectives,
    Parser,
    ProcessModelDirectives,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Body, ModelInstanceIndex, RevoluteJoint

from tai_drake.model_paths import offline_parser
from tai_drake.scenario import Scenario, ScenarioError, resolve_model_url

ROBOT_MODEL_NAME = "pr2"


@dataclass(frozen=True)
class ScenarioModels:
    """What was added to the plant, by the names the rest of the code uses."""

    robot: ModelInstanceIndex
    object_bodies: dict[str, Body]
    object_instances: dict[str, ModelInstanceIndex]
    hinges: dict[str, RevoluteJoint]


def make_parser(plant: MultibodyPlant) -> Parser:
    """A Drake ``Parser`` that resolves our packages offline (no ``drake_models`` download)."""
    return offline_parser(plant)


def add_scenario_models(plant: MultibodyPlant, scenario: Scenario, *, hinged: bool) -> ScenarioModels:
    """Add directives (robot, scenery) and task objects; weld furniture; hinge doors when ``hinged``."""
    parser = make_parser(plant)
    directives = list(scenario.directives)
    for o in scenario.objects:
        url = o.model
        if not url.startswith("package://"):
            url = str(resolve_model_url(url, scenario.directory))
        directives.append(ModelDirective(add_model=AddModel(file=url, name=o.name)))
    try:
        ProcessModelDirectives(ModelDirectives(directives=directives), plant, parser)
    except RuntimeError as e:
        raise ScenarioError(scenario.source, "directives", f"Drake could not load the models ({e})") from None
    if not plant.HasModelInstanceNamed(ROBOT_MODEL_NAME):
        raise ScenarioError(scenario.source, "directives", f"no model named {ROBOT_MODEL_NAME!r} (the PR2)")
    robot = plant.GetModelInstanceByName(ROBOT_MODEL_NAME)

    bodies: dict[str, Body] = {}
    instances: dict[str, ModelInstanceIndex] = {}
    for i, o in enumerate(scenario.objects):
        inst = plant.GetModelInstanceByName(o.name)
        body_indices = plant.GetBodyIndices(inst)
        if len(body_indices) != 1:
            raise ScenarioError(scenario.source, f"objects[{i}].model",
                                f"a task object must be one rigid body, {o.model!r} has {len(body_indices)}")
        bodies[o.name] = plant.get_body(body_indices[0])
        instances[o.name] = inst

    initial = scenario.initial()
    for o in scenario.objects:
        if o.fixed:
            plant.WeldFrames(plant.world_frame(), bodies[o.name].body_frame(), initial.pose(o.name))
    hinges: dict[str, RevoluteJoint] = {}
    if hinged:
        for o in scenario.objects:
            if o.hinge is None:
                continue
            carrier = plant.GetModelInstanceByName(o.hinge.parent)
            frame = plant.GetFrameByName(o.hinge.frame, carrier)
            joint = plant.AddJoint(RevoluteJoint(
                f"{o.name}_hinge", frame, bodies[o.name].body_frame(), [0.0, 0.0, 1.0],
                np.deg2rad(o.hinge.lower_deg), np.deg2rad(o.hinge.upper_deg), o.hinge.damping))
            hinges[o.name] = joint
    return ScenarioModels(robot, bodies, instances, hinges)
