"""Base motion between actions: through Task 3's doorway, carrying the cereal box in Task 2, clear failures."""

import math
import time
from dataclasses import replace

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from tai_drake.planning.base_checker import straight_line_clear
from tai_drake.planning.base_lattice import Lattice, base_footprint, blocked_cells
from tai_drake.planning.base_motion import plan_base_path
from tai_drake.planning.base_path import BaseMotionConfig, BasePath
from tai_drake.state import BasePose
from tai_drake.world.kinematics import Carried

OUTSIDE = BasePose(-1.9, 0.0, 0.0)  # Task 3's start, in front of the room
INSIDE = BasePose(0.0, -0.2, 0.0)
WALL_X = -0.6


def _opened(state, name: str, degrees: float):
    """A door opened about its own +z (the planner knows no hinge: a door is just a pose)."""
    return state.with_object(name, state.pose(name) @ RigidTransform(RotationMatrix.MakeZRotation(math.radians(degrees))))


def _q(world, state):
    q = world.q_nominal.copy()
    q[world.torso_index] = state.torso
    return q


@pytest.fixture
def restore(worlds):
    """Put every world back to its scenario's initial state afterwards (the worlds are session-wide)."""
    yield
    for w in worlds.values():
        w.set_robot_positions(w.q_nominal)
        w.set_state(w.scenario.initial())


def _collisions_along(world, state, path: BasePath, q, carried=None) -> list[tuple[BasePose, list]]:
    """Independent check with the world's own queries, every 2 cm / 3 deg."""
    world.set_state(state, robot_base=False)
    bad = []
    for b in path.densify(0.02, math.radians(3.0)):
        qb = q.copy()
        qb[world.base_indices] = b.as_array()
        world.set_robot_positions(qb)
        if carried is None:
            hits = world.robot_contacts()
        else:
            world.set_object_pose(carried.name, world.tool_pose() @ carried.X_GO)
            with world.carrying(carried.name):
                hits = world.robot_contacts() + world.object_contacts([carried.name])
        if hits:
            bad.append((b, hits))
    return bad


# ------------------------------------------------------------------------------ Task 3: the doorway


@pytest.fixture
def task3(worlds, restore):
    w = worlds["task3_door_cabinet"]
    closed = w.scenario.initial()
    opened = _opened(closed, "room_door", 87.0)
    w.set_state(opened)
    assert w.object_contacts(["room_door"]) == [], "the opened door must not cut into the wall"
    return w, closed, opened, _q(w, closed)


def test_doorway_path_with_the_door_open(task3):
    w, _, opened, q = task3
    t = time.perf_counter()
    path = plan_base_path(w, opened, OUTSIDE, INSIDE, q)
    dt = time.perf_counter() - t
    assert path.feasible, path.reason
    assert dt < 5.0
    assert path.poses[0] == OUTSIDE and path.poses[-1] == INSIDE
    assert path.checks > 0
    dense = path.densify(0.02)
    assert any(abs(p.x - WALL_X) < 0.05 and abs(p.y) < 0.2 for p in dense), "must pass through the doorway"
    assert _collisions_along(w, opened, path, q) == []
    # the straight line grazes the opened door: the search had to bend the path
    assert not straight_line_clear(w, opened, OUTSIDE, INSIDE, q)
    assert path.length >= math.dist((OUTSIDE.x, OUTSIDE.y), (INSIDE.x, INSIDE.y)) - 1e-9
    assert path.length < 1.15 * math.dist((OUTSIDE.x, OUTSIDE.y), (INSIDE.x, INSIDE.y))


def test_doorway_path_keeps_the_base_clear_of_the_jambs_and_the_door(task3):
    """Away from its ends the base keeps ``base_clearance`` (4 cm) from the wall and the opened door, as an
    independent distance query along the path says (to 1 mm: the path is checked every 2 cm / 3 deg); with
    the margin off, the shortest path comes closer (it is what hit the door frame in the simulator)."""
    w, _, opened, q = task3
    cfg = BaseMotionConfig()
    assert cfg.base_clearance == pytest.approx(0.04)

    def clearance_away_from_ends(path):
        w.set_state(opened, robot_base=False)
        worst = np.inf
        for b in path.densify(0.02, math.radians(3.0)):
            if min(math.hypot(b.x - e.x, b.y - e.y) for e in (OUTSIDE, INSIDE)) <= cfg.end_radius:
                continue
            qb = q.copy()
            qb[w.base_indices] = b.as_array()
            w.set_robot_positions(qb)
            worst = min(worst, w.body_clearance("pr2/base_link", 0.2)[0])
        return worst

    kept = plan_base_path(w, opened, OUTSIDE, INSIDE, q, config=cfg)
    assert kept.feasible, kept.reason
    assert clearance_away_from_ends(kept) >= cfg.base_clearance - 1e-3
    bare = plan_base_path(w, opened, OUTSIDE, INSIDE, q, config=replace(cfg, base_clearance=0.0))
    assert bare.feasible
    assert clearance_away_from_ends(bare) < cfg.base_clearance - 0.005


def test_the_planner_restores_the_world(task3):
    w, _, opened, q = task3
    w.set_state(w.scenario.initial())
    w.set_robot_positions(w.q_nominal)
    before_q = w.robot_positions()
    before = w.current_state()
    plan_base_path(w, opened, OUTSIDE, INSIDE, q)
    assert np.array_equal(w.robot_positions(), before_q)
    after = w.current_state()
    for n in before.names:
        assert np.allclose(after.pose(n).GetAsMatrix4(), before.pose(n).GetAsMatrix4())


def test_closed_door_means_no_path_and_fails_fast(task3):
    w, closed, _, q = task3
    t = time.perf_counter()
    path = plan_base_path(w, closed, OUTSIDE, INSIDE, q)
    assert not path.feasible
    assert "no passage" in path.reason
    assert time.perf_counter() - t < 1.0
    # the plain A* (Euclidean heuristic) proves nothing but stops at its expansion limit
    cfg = BaseMotionConfig(obstacle_aware=False, max_expansions=2000)
    t = time.perf_counter()
    path = plan_base_path(w, closed, OUTSIDE, INSIDE, q, config=cfg)
    assert not path.feasible and "2000 expansions" in path.reason
    assert path.expansions <= 2001
    assert time.perf_counter() - t < 5.0


def test_relaxation_only_blocks_cells_that_collide_at_every_yaw(task3):
    """The 2-D relaxation skips checks and prunes the search: it must never block a free pose."""
    w, _, opened, q = task3
    w.set_state(opened, robot_base=False)
    lattice = Lattice(OUTSIDE, 0.05, 16, (-20, 50), (-30, 30))
    blocked = blocked_cells(w, lattice, base_footprint(w))
    assert 0.1 < blocked.mean() < 0.6
    rng = np.random.default_rng(0)
    cells = np.argwhere(blocked)
    for ci, cj in cells[rng.choice(len(cells), 40, replace=False)]:
        p = lattice.pose(int(ci) + lattice.i_range[0], int(cj) + lattice.j_range[0], 0)
        for yaw in rng.uniform(-math.pi, math.pi, 3):
            qb = q.copy()
            qb[w.base_indices] = (p.x, p.y, yaw)
            w.set_robot_positions(qb)
            assert w.robot_contacts(), (p, yaw)


def test_start_in_collision_is_a_clear_failure(task3):
    w, _, opened, q = task3
    in_wall = BasePose(WALL_X, 1.0, 0.0)
    path = plan_base_path(w, opened, in_wall, INSIDE, q)
    assert not path.feasible
    assert path.reason.startswith("start in collision") and "room" in path.reason
    path = plan_base_path(w, opened, OUTSIDE, in_wall, q)
    assert not path.feasible and path.reason.startswith("goal in collision")


def test_straight_line_agrees_with_search_on_open_floor(task3):
    w, closed, _, q = task3
    a, b = BasePose(-2.5, -0.8, 0.0), BasePose(-1.6, 0.7, 0.4)
    assert straight_line_clear(w, closed, a, b, q)
    straight = plan_base_path(w, closed, a, b, q)
    assert straight.feasible and straight.expansions == 0 and len(straight.poses) == 2
    searched = plan_base_path(w, closed, a, b, q, config=BaseMotionConfig(try_straight=False))
    assert searched.feasible and searched.expansions > 0
    d = math.dist((a.x, a.y), (b.x, b.y))
    assert straight.length == pytest.approx(d)
    assert d - 1e-9 <= searched.length <= 1.05 * d


def test_timing_respects_limits_and_round_trips(task3):
    w, _, opened, q = task3
    path = plan_base_path(w, opened, OUTSIDE, INSIDE, q)
    cfg = BaseMotionConfig()
    assert np.all(np.diff(path.times) > 0)
    dt = 0.02
    poses = path.sample(dt)
    assert poses[0] == path.poses[0] and poses[-1] == path.poses[-1]
    xy = np.array([[p.x, p.y] for p in poses[:-1]])
    yaw = np.unwrap([p.yaw for p in poses[:-1]])
    assert np.max(np.linalg.norm(np.diff(xy, axis=0), axis=1)) / dt <= cfg.max_speed * 1.01
    assert np.max(np.abs(np.diff(yaw))) / dt <= cfg.max_yaw_rate * 1.01
    back = BasePath.from_dict(path.to_dict())
    assert back.to_dict() == path.to_dict()
    assert back.pose_at(0.5 * path.duration) == path.pose_at(0.5 * path.duration)
    again = plan_base_path(w, opened, OUTSIDE, INSIDE, q)
    assert again.to_dict()["poses"] == path.to_dict()["poses"]  # deterministic


# ------------------------------------------------------------------------------ Task 2: carrying the box


def test_carrying_the_cereal_box_from_the_cabinet_to_the_table(worlds, restore):
    w = worlds["task2_cabinet_cereal"]
    state = _opened(w.scenario.initial(), "cabinet_door", 95.0)
    w.set_state(state)
    assert w.object_contacts(["cabinet_door"]) == []
    q = _q(w, state)
    start = BasePose(-0.05, -0.7, 0.0)  # backed out in front of the cabinet, box in hand
    goal = BasePose(0.85, 2.2, -math.pi / 2)  # across the table, facing it
    q[w.base_indices] = start.as_array()
    X_WG = w.tool_pose(q=q)
    X_WO = RigidTransform(RotationMatrix.MakeZRotation(math.pi / 2), X_WG.translation() - [0.0, 0.0, 0.14])
    carried = Carried("cereal", X_WG.inverse() @ X_WO)  # held at its middle, upright
    path = plan_base_path(w, state, start, goal, q, carried=carried)
    assert path.feasible, path.reason
    assert path.expansions > 0  # the table is in the way: a real search
    assert _collisions_along(w, state, path, q, carried) == []
    # the box was really carried along: it ends over the table, not on the shelf
    w.set_state(state, robot_base=False)
    qg = q.copy()
    qg[w.base_indices] = goal.as_array()
    p_box = (w.tool_pose(q=qg) @ carried.X_GO).translation()
    table = state.pose("table").translation()
    assert abs(p_box[0] - table[0]) < 0.4 and abs(p_box[1] - table[1]) < 0.7


def test_a_carried_box_keeps_its_clearance(worlds, restore):
    """``carried_clearance``: a base pose is free only if the carried box is that far from the furniture; the
    same carry from the cabinet to the table keeps the box >= 4 cm from everything at every sample of the
    path (signed distances, 1 mm tolerance)."""
    from dataclasses import replace


    w = worlds["task2_cabinet_cereal"]
    state = _opened(w.scenario.initial(), "cabinet_door", 95.0)
    q = _q(w, state)
    start = BasePose(-0.05, -0.7, 0.0)
    goal = BasePose(0.85, 2.2, -math.pi / 2)
    q[w.base_indices] = start.as_array()
    X_WG = w.tool_pose(q=q)
    X_WO = RigidTransform(RotationMatrix.MakeZRotation(math.pi / 2), X_WG.translation() - [0.0, 0.0, 0.14])
    carried = Carried("cereal", X_WG.inverse() @ X_WO)
    cfg = replace(BaseMotionConfig(), carried_clearance=0.04)
    # the margin is what decides: a pose where the box is 4.1 cm from the cabinet passes a 3 cm margin, not 5
    from tai_drake.planning.base_checker import BaseChecker

    near = BasePose(0.1, -0.4, -0.3)
    qn = q.copy()
    qn[w.base_indices] = near.as_array()
    X_near = w.tool_pose(q=qn) @ carried.X_GO
    for margin, free in ((0.0, True), (0.03, True), (0.05, False)):
        with BaseChecker(w, state, q, carried, replace(cfg, carried_clearance=margin)).active() as checker:
            assert checker.free(near) is free, margin
    w.set_state(state, robot_base=False)
    w.set_object_pose("cereal", X_near)
    with w.carrying("cereal"):
        assert 0.03 < w.object_clearance("cereal", 0.1)[0] < 0.05
    path = plan_base_path(w, state, start, goal, q, carried=carried, config=cfg)
    assert path.feasible, path.reason
    w.set_state(state, robot_base=False)
    worst = np.inf
    with w.carrying("cereal"):
        for b in path.sample(0.05):
            qi = q.copy()
            qi[w.base_indices] = b.as_array()
            w.set_robot_positions(qi)
            w.set_object_pose("cereal", w.tool_pose() @ carried.X_GO)
            worst = min(worst, w.object_clearance("cereal", 0.1)[0])
    assert worst >= 0.04 - 1e-3, worst
