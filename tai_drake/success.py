"""Judging a scenario's ``success`` relations on a state -- evaluation (and the simulated teacher) only.

The learner and the planner never judge with this module: they must infer the intention from
demonstrations. The relations, their checks and predicates are the registry in :mod:`tai_drake.relations`.
Geometry enters as each object's axis-aligned bounds in its own body frame (read from a PlanningWorld, or
passed in by tests), so the core is a pure function of poses and boxes.
"""

from __future__ import annotations

from collections.abc import Collection
from typing import TYPE_CHECKING

import numpy as np

from tai_drake.relations import Bounds, relation_holds, relation_key
from tai_drake.state import State

if TYPE_CHECKING:
    from tai_drake.scenario import Scenario


def check_relations(relations, state: State, start_state: State, bounds: Bounds,
                    round_objects: Collection[str] = ()) -> dict[str, bool]:
    """Pure core of :func:`check_success`."""
    return {relation_key(r): relation_holds(r, state, start_state, bounds, round_objects) for r in relations}


def world_bounds(world) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Body-frame bounds of every task object of a PlanningWorld, from its Drake collision geometry."""
    from tai_drake.world.shapes import geometry_bounds_in_body

    return {n: geometry_bounds_in_body(world, n) for n in world.object_names}


def check_success(scenario: Scenario, state: State, start_state: State, *, world=None,
                  bounds: Bounds | None = None) -> dict[str, bool]:
    """Each of the scenario's success relations, keyed like ``"inside(small_box, box)"``.

    Geometry: ``bounds`` if given, else read from ``world`` (a PlanningWorld; built here if omitted).
    """
    if bounds is None:
        if world is None:
            from tai_drake.world.planning_world import PlanningWorld

            world = PlanningWorld(scenario)
        bounds = world_bounds(world)
    round_objects = {o.name for o in scenario.objects if o.symmetry == "z"}
    return check_relations(scenario.success, state, start_state, bounds, round_objects)


def all_hold(scenario: Scenario, state: State, start_state: State, *, world=None,
             bounds: Bounds | None = None) -> bool:
    """Whether every success relation of the scenario holds in ``state``."""
    return all(check_success(scenario, state, start_state, world=world, bounds=bounds).values())
