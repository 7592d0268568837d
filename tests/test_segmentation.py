"""Segmentation on noisy simulated demonstrations: the right objects, phase boundaries near the truth."""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

from tai_drake.demos.format import load_demonstration  # noqa: E402
from tai_drake.demos.segmentation import PHASE_NAMES, segment_demonstration  # noqa: E402
from tai_drake.demos.teacher import generate_demonstration  # noqa: E402
from tai_drake.demos.teacher_settings import TeacherSettings  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
TOL = 0.2  # s: every phase boundary of every action (reach start, grasp, release, retreat end), doors too
BOUNDARIES = ("reach_start", "grasp", "release", "retreat_end")

CASES = [("task1_box_lid.yaml", "task", None), ("task2_cabinet_cereal.yaml", "task", None),
         ("task2_cabinet_cereal.yaml", "action", "cereal"), ("task2_cabinet_cereal.yaml", "action", "cabinet_door"),
         ("task3_door_cabinet.yaml", "action", "room_door")]
SEEDS = 3


@pytest.fixture(scope="module")
def generated():
    out = []
    for f, kind, action in CASES:
        scenario = load_scenario(SCEN / f)
        world = PlanningWorld(scenario)
        for seed in range(SEEDS):
            g = generate_demonstration(scenario, np.random.default_rng([7, seed]), world=world, kind=kind,
                                       action=action)
            out.append((scenario, g))
    return out


def test_segmentation_recovers_actions_and_phases(generated):
    errors = []
    for _scenario, g in generated:
        seg = segment_demonstration(g.demonstration)
        assert [a.object for a in seg.actions] == [a.object for a in g.truth]
        for a, t in zip(seg.actions, g.truth, strict=True):
            for k in BOUNDARIES:
                assert abs(getattr(a, k) - getattr(t, k)) < TOL, (g.demonstration.meta.get("source"), a.object, k,
                                                                   getattr(a, k), t)
            errors.append([getattr(a, k) - getattr(t, k) for k in BOUNDARIES])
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
    assert len(errors) >= 18
    # no bias left (reach start was ~0.12 s late, door grasp/release ~0.25 s late/early) and small typical errors
    errors = np.abs(np.array(errors))
    assert np.all(errors.mean(axis=0) < 0.06), errors.mean(axis=0)


def test_noise_free_demonstration_segments_exactly():
    """Without tracker noise (a zero noise floor) the boundaries are found to a few frames' accuracy."""
    scenario = load_scenario(SCEN / "task2_cabinet_cereal.yaml")
    g = generate_demonstration(scenario, np.random.default_rng(3), settings=TeacherSettings(noise=False))
    seg = segment_demonstration(g.demonstration)
    assert [a.object for a in seg.actions] == [a.object for a in g.truth]
    for a, t in zip(seg.actions, g.truth, strict=True):
        for k in BOUNDARIES:
            assert abs(getattr(a, k) - getattr(t, k)) < 0.05, (a.object, k, getattr(a, k), t)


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


SHIPPED = sorted((SCEN / "demos").glob("task*/*.json"))


def test_all_demonstrations_are_shipped_with_truth():
    assert len(SHIPPED) == 30
    for f in SHIPPED:
        assert (f.parent / "truth" / f"{f.stem}.truth.json").is_file(), f


@pytest.mark.parametrize("path", SHIPPED, ids=[f"{f.parent.name}/{f.stem}" for f in SHIPPED])
def test_shipped_demonstrations_segment_within_tolerance(path):
    """Every boundary of every action of every shipped file (tracker noise and dropouts as loaded) within 0.2 s
    of the teacher's truth; the segmenter never reads the truth sidecar."""
    demo, _ = load_demonstration(path)
    truth = json.loads((path.parent / "truth" / f"{path.stem}.truth.json").read_text())["actions"]
    seg = segment_demonstration(demo)
    assert [a.object for a in seg.actions] == [t["object"] for t in truth]
    if path.stem.startswith("action_"):
        assert [a.object for a in seg.actions] == [path.stem[len("action_"):-4]]
    else:
        assert len(seg.actions) == 2
    for a, t in zip(seg.actions, truth, strict=True):
        for k in BOUNDARIES:
            assert abs(getattr(a, k) - t[k]) < TOL, (a.object, k, getattr(a, k), t[k])
        assert a.reach_start <= a.grasp < a.release <= a.retreat_end
