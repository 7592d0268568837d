"""Checking a scenario's ``success`` relations on a state -- evaluation (and the simulated teacher) only.

The learner and the planner never import this module: they must infer the intention from demonstrations.
The relations are those documented in :class:`tai_drake.scenario.RelationSpec`. Geometry enters as each
object's axis-aligned bounds in its own body frame (read from a PlanningWorld, or passed in by tests), so
the core is a pure function of poses and boxes.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.poses import wrap_angle, yaw_of
from tai_drake.scenario import RelationSpec, Scenario
from tai_drake.state import State

Bounds = Mapping[str, tuple[np.ndarray, np.ndarray]]  # name -> (lo, hi) in the body frame


def relation_key(rel: RelationSpec) -> str:
    """The relation's name in reports and results: ``kind(object, reference)``."""
    return f"{rel.kind}({rel.object})" if rel.kind == "rotated" else f"{rel.kind}({rel.object}, {rel.reference})"


def _corners(X: RigidTransform, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])], float)
    return (X.rotation().matrix() @ c.T).T + X.translation()


def _centre(X: RigidTransform, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return X.multiply(0.5 * (np.asarray(lo) + np.asarray(hi)))


def _footprint(X: RigidTransform, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(4, 2) corners of the object's box projected on the floor (upright objects)."""
    c = _corners(X, lo, hi)[:, :2]
    return c[[0, 2, 6, 4]]  # the z=lo corners in order around the rectangle


def _in_footprint(p_xy: np.ndarray, X: RigidTransform, lo, hi, margin: float) -> bool:
    local = X.inverse().multiply(np.array([p_xy[0], p_xy[1], X.translation()[2]]))
    return bool(np.all(local[:2] >= np.asarray(lo)[:2] - margin) and np.all(local[:2] <= np.asarray(hi)[:2] + margin))


def _overlap_2d(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex quadrilaterals (4, 2)."""
    for poly in (a, b):
        for i in range(4):
            e = poly[(i + 1) % 4] - poly[i]
            n = np.array([-e[1], e[0]])
            pa, pb = a @ n, b @ n
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return False
    return True


def _disc_overlaps(c: np.ndarray, r: float, poly: np.ndarray) -> bool:
    """A disc (centre ``c``, radius ``r``) and a convex quadrilateral (4, 2) share area."""
    e = np.roll(poly, -1, axis=0) - poly  # edges
    d = c - poly
    side = e[:, 0] * d[:, 1] - e[:, 1] * d[:, 0]  # z of each edge x (centre - its start)
    if np.all(side >= 0.0) or np.all(side <= 0.0):  # the centre is inside
        return True
    for i in range(4):
        a, e = poly[i], poly[(i + 1) % 4] - poly[i]
        t = float(np.clip((c - a) @ e / (e @ e), 0.0, 1.0))
        if np.linalg.norm(c - (a + t * e)) < r:
            return True
    return False


def _apart(name_a: str, X_a: RigidTransform, name_b: str, X_b: RigidTransform, bounds: Bounds,
           round_objects: Collection[str]) -> bool:
    """The two floor footprints do not overlap. A round object (declared symmetric about z) is its disc:
    its box's footprint would turn with the arbitrary spin and reach 41 % further out at the corners."""
    (lo_a, hi_a), (lo_b, hi_b) = bounds[name_a], bounds[name_b]
    disc = {n: (_centre(X, lo, hi)[:2], 0.5 * float(np.max((np.asarray(hi) - np.asarray(lo))[:2])))
            for n, X, lo, hi in ((name_a, X_a, lo_a, hi_a), (name_b, X_b, lo_b, hi_b)) if n in round_objects}
    if name_a in disc and name_b in disc:
        (ca, ra), (cb, rb) = disc[name_a], disc[name_b]
        return bool(np.linalg.norm(ca - cb) >= ra + rb)
    if name_a in disc or name_b in disc:
        (c, r), (X, lo, hi) = (disc[name_a], (X_b, lo_b, hi_b)) if name_a in disc else (disc[name_b], (X_a, lo_a, hi_a))
        return not _disc_overlaps(c, r, _footprint(X, lo, hi))
    return not _overlap_2d(_footprint(X_a, lo_a, hi_a), _footprint(X_b, lo_b, hi_b))


def relation_holds(rel: RelationSpec, state: State, start_state: State, bounds: Bounds,
                   round_objects: Collection[str] = ()) -> bool:
    """Whether one relation holds in ``state`` (``start_state`` is needed by ``rotated``)."""
    X_o = state.pose(rel.object)
    if rel.kind == "rotated":
        turn = wrap_angle(yaw_of(X_o) - yaw_of(start_state.pose(rel.object)))
        return bool(abs(np.degrees(turn)) >= rel.min_angle_deg)
    lo_o, hi_o = bounds[rel.object]
    X_r = state.pose(rel.reference)
    lo_r, hi_r = bounds[rel.reference]
    tol = rel.tolerance
    c_o = _centre(X_o, lo_o, hi_o)
    z_o = _corners(X_o, lo_o, hi_o)[:, 2]
    z_r = _corners(X_r, lo_r, hi_r)[:, 2]
    if rel.kind == "inside":
        local = X_r.inverse().multiply(c_o)
        in_xy = np.all(local[:2] >= lo_r[:2] - tol) and np.all(local[:2] <= hi_r[:2] + tol)
        return bool(in_xy and z_o.min() >= z_r.min() - tol and c_o[2] <= z_r.max() + tol)
    if rel.kind in ("beside", "near"):
        same_support = abs(z_o.min() - z_r.min()) <= tol
        d = float(np.linalg.norm(c_o[:2] - _centre(X_r, lo_r, hi_r)[:2]))
        apart = _apart(rel.object, X_o, rel.reference, X_r, bounds, round_objects)
        return bool(same_support and rel.min_distance <= d <= rel.max_distance and apart)
    if rel.kind == "resting_on":
        on_top = abs(z_o.min() - z_r.max()) <= tol
        return bool(on_top and _in_footprint(c_o[:2], X_r, lo_r, hi_r, tol))
    raise ValueError(f"unknown relation kind {rel.kind!r}")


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
