"""Segmentation on noisy simulated demonstrations: the right objects, phase boundaries near the truth."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

from tai_drake.demos.format import load_demonstration  # noqa: E402
from tai_drake.demos.segmentation import PHASE_NAMES, segment_demonstration  # noqa: E402
from tai_drake.demos.teacher import generate_demonstration  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
HAND_TOL = 0.3  # s, reach start and retreat end
OBJECT_TOL = 0.2  # s, grasp and release of carried objects
DOOR_TOL = 0.7  # s, grasp and release of doors: a slowly starting rotation hides in orientation noise

CASES = [("task1_box_lid.yaml", "task", None), ("task2_cabinet_cereal.yaml", "task", None),
         ("task2_cabinet_cereal.yaml", "action", "cereal"), ("task3_door_cabinet.yaml", "action", "room_door")]


@pytest.fixture(scope="module")
def generated():
    out = []
    for f, kind, action in CASES:
        scenario = load_scenario(SCEN / f)
        world = PlanningWorld(scenario)
        for seed in range(3):
            g = generate_demonstration(scenario, np.random.default_rng([7, seed]), world=world, kind=kind,
                                       action=action)
            out.append((scenario, g))
    return out


def test_segmentation_recovers_actions_and_phases(generated):
    errors = []
    for scenario, g in generated:
        seg = segment_demonstration(g.demonstration)
        assert [a.object for a in seg.actions] == [a.object for a in g.truth]
        for a, t in zip(seg.actions, g.truth, strict=True):
            door = scenario.object(a.object).hinge is not None
            tol = DOOR_TOL if door else OBJECT_TOL
            assert abs(a.reach_start - t.reach_start) < HAND_TOL, (a.object, a.reach_start, t)
            assert abs(a.grasp - t.grasp) < tol, (a.object, a.grasp, t)
            assert abs(a.release - t.release) < tol, (a.object, a.release, t)
            assert abs(a.retreat_end - t.retreat_end) < HAND_TOL, (a.object, a.retreat_end, t)
            errors.append([a.reach_start - t.reach_start, a.grasp - t.grasp, a.release - t.release,
                           a.retreat_end - t.retreat_end])
            assert a.reach_start <= a.grasp < a.release <= a.retreat_end
            assert set(a.phases) == set(PHASE_NAMES)
            man = a.phases["manipulate"]
            assert man.hand.shape == (len(man.times), 4, 4) and man.object.shape == man.hand.shape
            # the states around the action: the object moved, the rest did not
            moved = np.linalg.norm(a.state_after.pose(a.object).translation()
                                   - a.state_before.pose(a.object).translation())
            turned = abs(np.degrees(np.arctan2(*(a.state_before.pose(a.object).rotation().matrix().T
                                                 @ a.state_after.pose(a.object).rotation().matrix())[[1, 0], 0])))
            assert moved > 0.1 or turned > 45
            for other in a.state_before.names:
                if other != a.object:
                    d = np.linalg.norm(a.state_after.pose(other).translation()
                                       - a.state_before.pose(other).translation())
                    assert d < 0.01
        np.testing.assert_allclose(seg.final_state.pose(g.truth[-1].object).translation(),
                                   g.final_state.pose(g.truth[-1].object).translation(), atol=0.01)
    assert len(errors) >= 12


def test_bumped_unheld_object_is_not_an_action(generated):
    scenario, g = generated[0]  # task 1: lid, then small box
    demo = g.demonstration
    t = demo.times
    t_bump = 0.5 * (g.truth[0].retreat_end + g.truth[1].grasp)  # the box is nudged while nobody holds it
    ramp = np.clip((t - t_bump) / 0.2, 0.0, 1.0)
    box = demo.objects["box"].copy()
    box[:, 0, 3] += 0.005 * (3 * ramp**2 - 2 * ramp**3)
    bumped = replace(demo, objects={**demo.objects, "box": box})
    seg = segment_demonstration(bumped)
    assert [a.object for a in seg.actions] == ["lid", "small_box"]


def test_shipped_demonstrations_segment():
    for f in sorted((SCEN / "demos").glob("task*/*.json"))[::4]:
        demo, _ = load_demonstration(f)
        seg = segment_demonstration(demo)
        name = f.stem
        if name.startswith("action_"):
            assert [a.object for a in seg.actions] == [name[len("action_"):-4]]
        else:
            assert len(seg.actions) == 2
