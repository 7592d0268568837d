"""Collision filters the planning world declares once, when it is built."""

from __future__ import annotations

from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, SceneGraph
from pydrake.multibody.plant import MultibodyPlant

from tai_drake.scenario import Scenario
from tai_drake.world.assembly import ScenarioModels


def filter_hinged_pairs(plant: MultibodyPlant, scene_graph: SceneGraph, scenario: Scenario,
                        models: ScenarioModels) -> frozenset[str]:
    """Doors never collide with the furniture they hang on, as in the simulator, where Drake filters the
    pair a joint connects (the hinge knuckle gives that clearance: a free slab turned about its edge would
    sweep its inner corner ~1 cm through the carcass). The planner still learns nothing of the hinge."""
    hinged = []
    for o in scenario.objects:
        if o.hinge is None or o.name not in models.object_bodies:
            continue
        parent = plant.GetModelInstanceByName(o.hinge.parent)
        door = GeometrySet(plant.GetCollisionGeometriesForBody(models.object_bodies[o.name]))
        carrier = GeometrySet([g for b in plant.GetBodyIndices(parent)
                               for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))])
        scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeBetween(door, carrier))
        hinged.append(o.name)
    return frozenset(hinged)
