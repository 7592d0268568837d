"""Success relations on hand-made states (pure core) and on the scenario's own initial state (Drake geometry)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

from tai_drake.poses import from_xyz_rpy_deg  # noqa: E402
from tai_drake.scenario import RelationSpec, load_scenario  # noqa: E402
from tai_drake.state import State  # noqa: E402
from tai_drake.success import all_hold, check_relations, check_success  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BOUNDS = {"table": (np.array([-0.4, -0.7, 0.0]), np.array([0.4, 0.7, 0.72])),
          "box": (np.array([-0.15, -0.11, 0.0]), np.array([0.15, 0.11, 0.15])),
          "lid": (np.array([-0.16, -0.12, 0.0]), np.array([0.16, 0.12, 0.072])),
          "small_box": (np.array([-0.06, -0.04, 0.0]), np.array([0.06, 0.04, 0.1]))}
RELS = [RelationSpec(kind="inside", object="small_box", reference="box"),
        RelationSpec(kind="beside", object="lid", reference="box", min_distance=0.22, max_distance=0.5),
        RelationSpec(kind="resting_on", object="lid", reference="table"),
        RelationSpec(kind="rotated", object="box", min_angle_deg=60)]


def _state(lid_xyz, small_xyz, box_yaw=0.0):
    return State({"table": from_xyz_rpy_deg([0.85, 0, 0], [0, 0, 0]),
                  "box": from_xyz_rpy_deg([0.72, 0.08, 0.72], [0, 0, box_yaw]),
                  "lid": from_xyz_rpy_deg(lid_xyz, [0, 0, 10]),
                  "small_box": from_xyz_rpy_deg(small_xyz, [0, 0, 0])})


def test_goal_state_holds_and_start_fails():
    start = _state([0.72, 0.08, 0.87], [0.68, -0.42, 0.72])
    goal = _state([0.72, 0.45, 0.72], [0.72, 0.08, 0.73], box_yaw=75)
    ok = check_relations(RELS, goal, start, BOUNDS)
    assert ok == {"inside(small_box, box)": True, "beside(lid, box)": True, "resting_on(lid, table)": True,
                  "rotated(box)": True}
    bad = check_relations(RELS, start, start, BOUNDS)
    assert not any(bad.values())


def test_beside_needs_distance_and_no_overlap():
    start = _state([0.72, 0.08, 0.87], [0.68, -0.42, 0.72])
    too_close = _state([0.72, 0.20, 0.72], [0.72, 0.08, 0.73])  # 12 cm: footprints overlap
    too_far = _state([0.72, 0.70, 0.72], [0.72, 0.08, 0.73])
    assert not check_relations(RELS[1:2], too_close, start, BOUNDS)["beside(lid, box)"]
    assert not check_relations(RELS[1:2], too_far, start, BOUNDS)["beside(lid, box)"]


def test_inside_rejects_small_box_on_the_rim():
    start = _state([0.72, 0.08, 0.87], [0.68, -0.42, 0.72])
    on_rim = _state([0.72, 0.38, 0.72], [0.72, 0.08, 0.87])
    assert not check_relations(RELS[:1], on_rim, start, BOUNDS)["inside(small_box, box)"]


def test_scenario_initial_state_with_drake_geometry():
    scenario = load_scenario(ROOT / "scenarios" / "task1_box_lid.yaml")
    init = scenario.initial()
    res = check_success(scenario, init, init)
    assert set(res) == {"inside(small_box, box)", "beside(lid, box)", "resting_on(lid, table)"}
    assert not all_hold(scenario, init, init)
    assert not res["inside(small_box, box)"] and not res["resting_on(lid, table)"]


def test_a_round_bowl_is_its_disc_whatever_its_spin():
    """``near(cereal, bowl)`` with the bowl declared round: a box 14 cm from the bowl's centre, broad side
    toward it (2.5 cm from the rim), holds at every spin of the bowl; judged by the bowl's box it fails at
    45 deg (the square's corner reaches 11.3 cm); a box into the rim fails either way."""
    bounds = {"bowl": (np.array([-0.08, -0.08, 0.0]), np.array([0.08, 0.08, 0.06])),
              "cereal": (np.array([-0.035, -0.095, 0.0]), np.array([0.035, 0.095, 0.28]))}
    near = [RelationSpec(kind="near", object="cereal", reference="bowl", min_distance=0.10, max_distance=0.35)]
    key = "near(cereal, bowl)"
    for spin in (0.0, 20.0, 45.0, 70.0):
        s = State({"bowl": from_xyz_rpy_deg([0.0, 0.0, 0.72], [0, 0, spin]),
                   "cereal": from_xyz_rpy_deg([0.14, 0.0, 0.72], [0, 0, 0])})
        assert check_relations(near, s, s, bounds, round_objects={"bowl"})[key], spin
        if spin == 45.0:
            assert not check_relations(near, s, s, bounds)[key]
    into_rim = State({"bowl": from_xyz_rpy_deg([0.0, 0.0, 0.72], [0, 0, 0]),
                      "cereal": from_xyz_rpy_deg([0.112, 0.0, 0.72], [0, 0, 0])})
    assert not check_relations(near, into_rim, into_rim, bounds, round_objects={"bowl"})[key]


def test_a_registered_relation_is_validated_and_judged_through_the_registry(monkeypatch):
    """Adding a relation is one registry entry: the scenario validation checks its fields and the judge
    evaluates its predicate on real poses, under its key."""
    import pytest

    from tai_drake.relations import RELATIONS, Relation
    from tai_drake.scenario import ScenarioError, validate_scenario

    def above(rel, scene):  # the object's origin at least min_distance higher than the reference's
        z = scene.state.pose(rel.object).translation()[2] - scene.state.pose(rel.reference).translation()[2]
        return bool(z >= rel.min_distance)

    monkeypatch.setitem(RELATIONS, "above", Relation("above", above, reads=("min_distance",)))
    rel = RelationSpec(kind="above", object="lid", reference="table", min_distance=0.1)
    start = _state([0.72, 0.08, 0.87], [0.68, -0.42, 0.72])  # the lid on the box, 0.87 m over the table's 0
    on_floor = _state([0.72, 0.45, 0.05], [0.72, 0.08, 0.73])
    assert check_relations([rel], start, start, BOUNDS) == {"above(lid, table)": True}
    assert check_relations([rel], on_floor, start, BOUNDS) == {"above(lid, table)": False}
    assert check_relations([RelationSpec(kind="above", object="lid", reference="table", min_distance=0.9)],
                           start, start, BOUNDS) == {"above(lid, table)": False}

    s = load_scenario(ROOT / "scenarios" / "task1_box_lid.yaml")
    s.success = [*s.success, rel]
    validate_scenario(s)  # a registered kind with known objects passes
    s.success[-1] = RelationSpec(kind="above", object="lid", reference="shelf")
    with pytest.raises(ScenarioError, match=r"success\[3\]\.reference: unknown object 'shelf'"):
        validate_scenario(s)
    s.success[-1] = RelationSpec(kind="below", object="lid", reference="table")
    with pytest.raises(ScenarioError, match=r"success\[3\]\.kind: unknown relation 'below' \(known: inside, "
                                            r"beside, near, resting_on, rotated, above\)"):
        validate_scenario(s)
    assert RELATIONS["rotated"].key(RelationSpec(kind="rotated", object="box")) == "rotated(box)"
