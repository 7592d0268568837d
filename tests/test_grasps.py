"""PR2 grasp candidates from object primitives, and the human-hand-to-robot-grasp map."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from tai_drake.learning.grasps import (
    HandModel,
    boxes_overlap,
    grasp_candidates,
    grasp_distance,
    gripper_boxes,
    gripper_collides,
    human_to_tool,
    nearest_grasp,
    rank_grasps,
)
from tai_drake.world import pr2
from tai_drake.world.kinematics import Kinematics
from tai_drake.world.shapes import object_primitives

CASES = [("task1_box_lid", "small_box"), ("task1_box_lid", "lid"), ("task2_cabinet_cereal", "cereal"),
         ("task2_cabinet_cereal", "cabinet_door"), ("task3_door_cabinet", "room_door")]


@pytest.fixture(scope="module")
def candidates(worlds):
    return {(t, o): grasp_candidates(worlds[t], o) for t, o in CASES + [("task1_box_lid", "box")]}


@pytest.mark.parametrize("task,obj", CASES)
def test_objects_get_narrow_candidates(candidates, task, obj):
    cands = candidates[(task, obj)]
    assert cands
    for c in cands:
        assert c.width <= pr2.GRIPPER_MAX_OPENING
        R = c.X_OG.rotation().matrix()
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)
        np.testing.assert_allclose(R[:, 0], c.approach, atol=1e-9)
        assert c.approach[2] <= 0.5 + 1e-9  # never from below


def test_specific_parts(candidates, worlds):
    lid = candidates[("task1_box_lid", "lid")]
    prims = object_primitives(worlds["task1_box_lid"], "lid")
    bar = int(np.argmin([np.prod(p.size) if p.kind == "box" and p.size[0] > 0.1 and p.size[1] < 0.03 else 1.0
                         for p in prims]))
    top = [c for c in lid if c.primitive == bar and c.approach[2] < -0.99]
    assert top and all(c.width == pytest.approx(0.025) for c in top)  # across the 2.5 cm bar
    cereal = candidates[("task2_cabinet_cereal", "cereal")]
    assert {round(c.width, 3) for c in cereal} == {0.07}  # only across its 7 cm
    door = candidates[("task2_cabinet_cereal", "cabinet_door")]
    handle = [c for c in door if c.width == pytest.approx(0.025) and c.approach[0] > 0.99]
    assert handle  # the bar, approached along door +x, like the handle frame says
    p = np.array([c.X_OG.translation() for c in handle])
    assert np.all(np.abs(p[:, 1] - 0.53) < 1e-6) and np.all(np.abs(p[:, 0] + 0.0525) < 0.02)


def test_box_only_by_its_walls(candidates, worlds):
    cands = candidates[("task1_box_lid", "box")]
    assert cands
    assert all(c.width <= 0.0101 for c in cands)  # never across the 30 x 22 cm body, only the 1 cm walls
    assert all(c.approach[2] < -0.99 for c in cands)  # pinching the rim from above


def test_gripper_boxes_and_overlap_test(worlds):
    boxes = gripper_boxes(worlds["task1_box_lid"])
    assert len(boxes) >= 3
    I3 = np.eye(3)
    assert boxes_overlap(np.zeros(3), I3, [0.1] * 3, [0.15, 0, 0], I3, [0.1] * 3)
    assert not boxes_overlap(np.zeros(3), I3, [0.1] * 3, [0.25, 0, 0], I3, [0.1] * 3)
    R = RotationMatrix.MakeZRotation(np.pi / 4).matrix()
    assert boxes_overlap(np.zeros(3), I3, [0.1] * 3, [0.23, 0, 0], R, [0.1] * 3)  # corner reaches in
    assert not boxes_overlap(np.zeros(3), I3, [0.1] * 3, [0.25, 0, 0], R, [0.1] * 3)


@pytest.mark.parametrize("task,obj", CASES)
def test_candidates_clear_of_their_object_geometrically(worlds, candidates, task, obj):
    w = worlds[task]
    prims = object_primitives(w, obj)
    boxes = gripper_boxes(w)
    for c in candidates[(task, obj)]:
        assert not gripper_collides(c.X_OG, prims, boxes, clearance=0.0)
    # a grasp pushed 6 cm deeper along its approach is caught (the palm enters the part)
    c = candidates[(task, obj)][0]
    deeper = c.X_OG @ RigidTransform([0.06, 0, 0])
    assert gripper_collides(deeper, prims, boxes, clearance=0.0)


def test_pads_clear_of_the_object_on_the_robot(worlds, candidates):
    """The real PR2 at a small-box candidate (IK, base free): its gripper touches nothing of the small box."""
    w = worlds["task1_box_lid"]
    kin = Kinematics(w)
    saved_q, saved_state = w.robot_positions(), w.current_state()
    try:
        X_WO = w.object_pose("small_box")
        top = [c for c in candidates[("task1_box_lid", "small_box")] if c.approach[2] < -0.99]
        res = kin.reachable(X_WO @ top[0].X_OG, rng=np.random.default_rng(0))
        assert res.success, res.reason
        w.set_robot_positions(res.q)
        touching = [c for c in w.robot_contacts() if "small_box" in (c.a, c.b)]
        assert not touching
    finally:
        w.set_state(saved_state)
        w.set_robot_positions(saved_q)


def test_nearest_grasp_follows_the_palm(candidates):
    cands = candidates[("task1_box_lid", "small_box")]
    # palm over the top, fingers along object y: the top grasp closing across y (8 cm)
    X_OH = RigidTransform(RollPitchYaw(np.pi, 0.0, np.pi / 2), [0.0, 0.0, 0.112])
    best = cands[nearest_grasp(cands, X_OH)]
    assert best.approach[2] == pytest.approx(-1.0)
    assert abs(best.X_OG.rotation().matrix()[1, 1]) == pytest.approx(1.0)
    # palm against the +x side (normal -x): the horizontal grasp from +x
    X_OH_side = RigidTransform(RotationMatrix(np.column_stack([[0, 1, 0], [0, 0, 1], [-1, 0, 0]])),
                               [0.10, 0.0, 0.05])
    side = cands[nearest_grasp(cands, X_OH_side)]
    np.testing.assert_allclose(side.approach, [-1, 0, 0], atol=1e-9)
    order, d = rank_grasps(cands, X_OH)
    assert np.all(np.diff(d) >= 0) and sorted(order.tolist()) == list(range(len(cands)))


def test_hand_model_and_distance():
    X_HG = HandModel(grip_depth=0.05).X_HG()
    R = X_HG.rotation().matrix()
    np.testing.assert_allclose(R[:, 0], [0, 0, 1])  # tool approaches along the palm normal
    np.testing.assert_allclose(R[:, 1], [1, 0, 0])  # closes along the fingers
    T = human_to_tool(RigidTransform(), HandModel(grip_depth=0.05))
    np.testing.assert_allclose(T[:3, 3], [0, 0, 0.05])
    A = np.eye(4)
    B = RigidTransform(RotationMatrix.MakeZRotation(0.5), [0.03, 0.04, 0]).GetAsMatrix4()
    assert grasp_distance(A, B) == pytest.approx(0.05 + 0.1 * 0.5)
