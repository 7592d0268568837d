"""The success relations as one registry: each kind with the fields it reads, its checks, its predicate
and its key (its name in reports and results).

A scenario's ``success`` entries (``tai_drake.scenario.RelationSpec``) are checked against the registry when
the scenario loads, and judged through it (``tai_drake.success``). Geometry enters as each object's
axis-aligned bounds in its own body frame, so a predicate is a pure function of poses and boxes.

Adding a relation is one edit plus its test: write its predicate ``holds(rel, scene) -> bool`` and add a
``Relation(kind=..., holds=..., reads=(...))`` to ``RELATIONS`` below (``reference=False`` when it is about
one object alone); then test that it is validated and judged (tests/test_success.py).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.poses import wrap_angle, yaw_of
from tai_drake.state import State

Bounds = Mapping[str, tuple[np.ndarray, np.ndarray]]  # name -> (lo, hi) in the body frame


@dataclass(frozen=True)
class Scene:
    """What a predicate judges: the state, the start state (``rotated`` compares with it), the objects'
    body-frame bounds and which objects are round (symmetric about z)."""

    state: State
    start_state: State
    bounds: Bounds
    round_objects: Collection[str] = ()


@dataclass(frozen=True)
class Relation:
    """One kind of success relation.

    ``reference``: whether it relates ``object`` to a ``reference`` object (both must name task objects);
    ``reads``: the numeric fields of the spec its predicate reads (documentation and the tests' check).
    """

    kind: str
    holds: Callable[[object, Scene], bool]
    reference: bool = True
    reads: tuple[str, ...] = field(default=("tolerance",))

    def key(self, rel) -> str:
        """The relation's name in reports and results: ``kind(object, reference)`` or ``kind(object)``."""
        return f"{rel.kind}({rel.object}, {rel.reference})" if self.reference else f"{rel.kind}({rel.object})"

    def problem(self, rel, names: Collection[str]) -> tuple[str, str] | None:
        """The first field of ``rel`` at fault and what is wrong with it, or None when it is valid."""
        if rel.object not in names:
            return "object", f"unknown object {rel.object!r}"
        if self.reference and rel.reference not in names:
            return "reference", f"unknown object {rel.reference!r}"
        return None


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


def _rotated(rel, scene: Scene) -> bool:
    """Turned about the vertical by at least ``min_angle_deg`` from its start pose."""
    turn = wrap_angle(yaw_of(scene.state.pose(rel.object)) - yaw_of(scene.start_state.pose(rel.object)))
    return bool(abs(np.degrees(turn)) >= rel.min_angle_deg)


def _boxes(rel, scene: Scene):
    """The object's and the reference's poses and bounds."""
    (lo_o, hi_o), (lo_r, hi_r) = scene.bounds[rel.object], scene.bounds[rel.reference]
    return scene.state.pose(rel.object), lo_o, hi_o, scene.state.pose(rel.reference), lo_r, hi_r


def _inside(rel, scene: Scene) -> bool:
    """The object's centre within the reference's interior footprint and below its rim."""
    X_o, lo_o, hi_o, X_r, lo_r, hi_r = _boxes(rel, scene)
    tol = rel.tolerance
    c_o = _centre(X_o, lo_o, hi_o)
    z_o = _corners(X_o, lo_o, hi_o)[:, 2]
    z_r = _corners(X_r, lo_r, hi_r)[:, 2]
    local = X_r.inverse().multiply(c_o)
    in_xy = np.all(local[:2] >= lo_r[:2] - tol) and np.all(local[:2] <= hi_r[:2] + tol)
    return bool(in_xy and z_o.min() >= z_r.min() - tol and c_o[2] <= z_r.max() + tol)


def _beside(rel, scene: Scene) -> bool:
    """On the same support as the reference, horizontal centre distance in [min_distance, max_distance],
    the footprints apart."""
    X_o, lo_o, hi_o, X_r, lo_r, hi_r = _boxes(rel, scene)
    c_o = _centre(X_o, lo_o, hi_o)
    z_o = _corners(X_o, lo_o, hi_o)[:, 2]
    z_r = _corners(X_r, lo_r, hi_r)[:, 2]
    same_support = abs(z_o.min() - z_r.min()) <= rel.tolerance
    d = float(np.linalg.norm(c_o[:2] - _centre(X_r, lo_r, hi_r)[:2]))
    apart = _apart(rel.object, X_o, rel.reference, X_r, scene.bounds, scene.round_objects)
    return bool(same_support and rel.min_distance <= d <= rel.max_distance and apart)


def _resting_on(rel, scene: Scene) -> bool:
    """The object's bottom on the reference's top, its centre over the reference's footprint."""
    X_o, lo_o, hi_o, X_r, lo_r, hi_r = _boxes(rel, scene)
    tol = rel.tolerance
    c_o = _centre(X_o, lo_o, hi_o)
    z_o = _corners(X_o, lo_o, hi_o)[:, 2]
    z_r = _corners(X_r, lo_r, hi_r)[:, 2]
    on_top = abs(z_o.min() - z_r.max()) <= tol
    return bool(on_top and _in_footprint(c_o[:2], X_r, lo_r, hi_r, tol))


DISTANCES = ("min_distance", "max_distance", "tolerance")
RELATIONS: dict[str, Relation] = {r.kind: r for r in (
    Relation("inside", _inside),
    Relation("beside", _beside, reads=DISTANCES),
    Relation("near", _beside, reads=DISTANCES),  # beside, with a different reading in reports
    Relation("resting_on", _resting_on),
    Relation("rotated", _rotated, reference=False, reads=("min_angle_deg",)),
)}


def relation(kind: str) -> Relation:
    """The registered relation of ``kind`` (a ValueError naming the known ones otherwise)."""
    try:
        return RELATIONS[kind]
    except KeyError:
        raise ValueError(f"unknown relation kind {kind!r}") from None


def relation_key(rel) -> str:
    """The relation's name in reports and results: ``kind(object, reference)``."""
    return relation(rel.kind).key(rel)


def relation_holds(rel, state: State, start_state: State, bounds: Bounds, round_objects: Collection[str] = ()) -> bool:
    """Whether one relation holds in ``state`` (``start_state`` is needed by ``rotated``)."""
    return relation(rel.kind).holds(rel, Scene(state, start_state, bounds, round_objects))
