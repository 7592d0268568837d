"""The scene as the adaptation sees it: the objects per phase, furniture footprints, the ready arm.

Objects a demonstration did not record (Task 3 learns from Task 2's, without the room) are posed as in the
scenario's initial state, for the node checks and the footprints alike.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from tai_drake.learning.adaptation.config import SegmentedActionLike
from tai_drake.state import BasePose, State
from tai_drake.world.shapes import object_primitives


@dataclass(frozen=True, eq=False)
class Footprint:
    """A piece of furniture seen from above: rectangle centre (2,), axes (2, 2) as columns, half sizes (2,)."""

    centre: np.ndarray
    axes: np.ndarray
    half: np.ndarray
    owner: str
    z_range: tuple[float, float] = (0.0, np.inf)


def complete_state(world, state: State) -> State:
    """``state`` with the objects it lacks taken from the scenario's initial state (Task 3 learns from Task 2's
    action demonstrations, recorded without the room and its door: ``set_state`` would fail on them)."""
    missing = {n: X for n, X in world.scenario.initial().objects.items() if n not in state.objects}
    return replace(state, objects={**missing, **state.objects}) if missing else state


def set_phase_scene(world, action: SegmentedActionLike, name: str) -> None:
    """The objects as the node checks of phase ``name`` see them (the carried one is moved by the check)."""
    world.set_state(complete_state(world, action.state_after if name == "release" else action.state_before),
                    robot_base=False)


def ready_tool_in_base(world, torso: float) -> np.ndarray:
    """``X_B_tool`` (4x4) of the ready arm (the world's nominal configuration, where the planner starts every
    reach after retracting) in ``base_footprint``, at the given torso lift."""
    q = world.robot_q(BasePose(0.0, 0.0, 0.0), torso)
    return world.tool_pose(world.arm, q).GetAsMatrix4()


def furniture_footprints(world, action: SegmentedActionLike, *, top_min: float = 0.02,
                         bottom_max: float = 1.6) -> list[Footprint]:
    """Floor footprints of what the base must not drive into: every primitive of the fixed objects and of the
    hinged ones (doors) other than the acting object, posed as in ``state_before``, that spans heights the
    robot occupies (top above ``top_min``: no floor plates; bottom below ``bottom_max``: no lintels above the
    PR2's ~1.4 m head). Table tops count: the base spine would hit them if the base slid under. Objects a
    demonstration did not record (Task 3 learns from Task 2's, without the room) are posed as in the
    scenario's initial state, as the node checks pose them."""
    names = [o.name for o in world.scenario.objects
             if (o.fixed or o.hinge is not None) and o.name != action.object]
    before = complete_state(world, action.state_before)  # as the node checks pose the scene
    out = []
    for name in names:
        if name not in before.objects:
            continue
        X_WO = before.pose(name).GetAsMatrix4()
        for prim in object_primitives(world, name):
            X = X_WO @ prim.X_BG.GetAsMatrix4()
            corners = (X_WO[:3, :3] @ prim.corners().T).T + X_WO[:3, 3]
            if corners[:, 2].max() < top_min or corners[:, 2].min() > bottom_max:
                continue
            if prim.kind == "box":
                h = 0.5 * np.asarray(prim.size, float)
            else:
                h = np.array([prim.size[0], prim.size[1], 0.5 * prim.size[2]]) if prim.kind != "sphere" \
                    else np.full(3, prim.size[0])
            R = X[:3, :3]
            # the body axis closest to vertical is dropped; the other two span the footprint
            kz = int(np.argmax(np.abs(R[2, :])))
            ks = [k for k in range(3) if k != kz]
            axes = R[:2, ks]
            axes = axes / np.maximum(np.linalg.norm(axes, axis=0, keepdims=True), 1e-9)
            half = np.array([np.sum(h * np.abs(R[:2, :].T @ axes[:, j])) for j in range(2)])
            out.append(Footprint(X[:2, 3].copy(), axes, half, name,
                                  (float(corners[:, 2].min()), float(corners[:, 2].max()))))
    return out
