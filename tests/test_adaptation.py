"""Adaptation of synthetic human demonstrations to the PR2 (graph optimisation + node checks on the real model).

The synthetic teacher: a human hand (palm frame, NOT a PR2 tool frame: z = palm normal, x = fingers) reaches
with a min-jerk motion from its resting pose beside the hip to a palm-over grasp, carries (or pulls a door
along its hinge arc), releases and retreats; the torso walks with the person 0.35-0.5 m behind the hand.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from tai_drake.learning.adaptation import (
    AdaptationConfig,
    AdaptedAction,
    adapt_action,
    adapted_follow_error,
    build_nodes,
    human_grasp,
    ring_values,
)
from tai_drake.learning.adaptation.config import BASE_SPEED, BASE_YAW_RATE, HEADING_MIN_HORIZONTAL, RING
from tai_drake.learning.trajectory import PHASES
from tai_drake.poses import planar, slerp_matrices
from tai_drake.state import State

RATE = 30.0


@dataclass(frozen=True, eq=False)
class PhaseData:
    times: np.ndarray
    hand: np.ndarray
    torso: np.ndarray
    object: np.ndarray


@dataclass(frozen=True, eq=False)
class SyntheticAction:
    object: str
    reach_start: float
    grasp: float
    release: float
    retreat_end: float
    state_before: State
    state_after: State
    phases: dict


def min_jerk(s):
    s = np.clip(s, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _pose(R, p):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _path(waypoints: list[np.ndarray], durations: list[float], t: np.ndarray) -> np.ndarray:
    """Positions along straight segments, each timed min-jerk (at rest at every waypoint)."""
    out = np.empty((len(t), 3))
    edges = np.concatenate([[0.0], np.cumsum(durations)])
    for i, ti in enumerate(t):
        k = int(np.clip(np.searchsorted(edges, ti, side="right") - 1, 0, len(durations) - 1))
        s = min_jerk((ti - edges[k]) / durations[k])
        out[i] = waypoints[k] + s * (waypoints[k + 1] - waypoints[k])
    return out


def _torso(xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    T = np.tile(np.eye(4), (len(xy), 1, 1))
    c, s = np.cos(yaw), np.sin(yaw)
    T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
    T[:, :2, 3] = xy
    T[:, 2, 3] = 1.1
    return T


def _torso_behind(hand: np.ndarray, yaw: np.ndarray, offset=(0.40, -0.16)) -> np.ndarray:
    """The torso that holds the (right) hand ``offset`` ahead/right of it: ~0.43 m from the hand."""
    c, s = np.cos(yaw), np.sin(yaw)
    xy = hand[:, :2, 3] - np.stack([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]], axis=1)
    return _torso(xy, yaw)


def _times(t0, t1):
    return np.linspace(t0, t1, int(round((t1 - t0) * RATE)) + 1)


def _hand_rest(torso_T: np.ndarray) -> np.ndarray:
    """Right hand hanging beside the hip, palm toward the thigh (palm normal = torso +y), fingers down."""
    R_T = torso_T[:3, :3]
    R_TH = np.column_stack([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # x down, z = +y torso
    p = torso_T[:3, 3] + R_T @ np.array([0.12, -0.22, -0.32])
    return _pose(R_T @ R_TH, p)


def _reach(X_WH_grasp, torso_start_xy, torso_goal_xy, yaw0, yaw1, duration, approach_dir, rng):
    """Walk and reach: min-jerk to a pre-grasp 10 cm back along the approach, then in to the grasp."""
    t = _times(0.0, duration)
    s = min_jerk(np.clip(t / (0.8 * duration), 0, 1))
    xy = torso_start_xy + s[:, None] * (torso_goal_xy - torso_start_xy)
    yaw = yaw0 + s * (yaw1 - yaw0)
    torso = _torso(xy, yaw)
    rest = _hand_rest(torso[0])
    pre = X_WH_grasp[:3, 3] - 0.10 * approach_dir
    t_in = 0.3 * duration
    pos = np.empty((len(t), 3))
    R = np.empty((len(t), 3, 3))
    for i, ti in enumerate(t):
        rest_i = _hand_rest(torso[i])
        if ti <= duration - t_in:
            u = min_jerk(ti / (duration - t_in))
            pos[i] = rest_i[:3, 3] + u * (pre - rest_i[:3, 3])
            R[i] = slerp_matrices(rest[:3, :3], X_WH_grasp[:3, :3], u)
        else:
            u = min_jerk((ti - (duration - t_in)) / t_in)
            pos[i] = pre + u * (X_WH_grasp[:3, 3] - pre)
            R[i] = X_WH_grasp[:3, :3]
    pos += rng.normal(0, 0.002, pos.shape) * (1 - min_jerk(t / duration))[:, None]  # tracker noise, none at grasp
    hand = np.stack([_pose(R[i], pos[i]) for i in range(len(t))])
    return t, hand, torso


def _phase(t, hand, torso, obj):
    return PhaseData(np.asarray(t), np.asarray(hand), np.asarray(torso), np.asarray(obj))


def _release(t0, X_WH, torso_T, retreat, duration=0.9):
    t = _times(t0, t0 + duration)
    s = min_jerk((t - t0) / duration)
    hand = np.repeat(X_WH[None], len(t), 0)
    hand[:, :3, 3] += s[:, None] * retreat
    return t, hand, np.repeat(torso_T[None], len(t), 0)


def small_box_demo(scenario, rng: np.random.Generator, *, yaw_jitter_deg: float = 5.0,
                   sample_placement: bool = False) -> SyntheticAction:
    """Task 1, second action: pick the small box off the table and put it into the (open) box.

    ``sample_placement``: the small box and box drawn from the scenario's sampling ranges (else the initial state).
    """
    init = scenario.initial()
    if sample_placement:
        for name in ("box", "small_box"):
            r = scenario.sampling.objects[name]
            init = init.with_object(name, planar(rng.uniform(*r.x), rng.uniform(*r.y),
                                                 np.deg2rad(rng.uniform(*r.yaw_deg)), 0.72))
    X_box = init.pose("box").GetAsMatrix4()
    lid_beside = planar(0.80, X_box[1, 3] + 0.39, 0.0, 0.72)
    before = init.with_object("lid", lid_beside)
    X_O0 = before.pose("small_box").GetAsMatrix4()
    goal = X_box @ _pose(RotationMatrix.MakeZRotation(np.deg2rad(5)).matrix(), [0, 0, 0.01])
    # palm over the top, fingers across the 8 cm (object y), slightly yawed and tilted like a human hand
    jit = np.deg2rad(rng.normal(0, yaw_jitter_deg))
    R_OH = (RotationMatrix.MakeZRotation(jit) @ RotationMatrix(RollPitchYaw(np.pi, 0.05, np.pi / 2))).matrix()
    X_OH = _pose(R_OH, [0.005, 0.0, 0.10 + 0.012])
    X_WH_grasp = X_O0 @ X_OH
    t_r, hand_r, torso_r = _reach(X_WH_grasp, np.array([-0.15, -0.1]),
                                  X_WH_grasp[:2, 3] - np.array([0.40, -0.16]), 0.0, 0.0, 1.8,
                                  X_WH_grasp[:3, 2], rng)
    obj_r = np.repeat(X_O0[None], len(t_r), 0)
    # carry: lift, over the box, lower in
    t_g = t_r[-1]
    t_m = _times(t_g, t_g + 2.4)
    lift = 0.24
    wps = [X_O0[:3, 3], X_O0[:3, 3] + [0, 0, lift], goal[:3, 3] + [0, 0, lift - 0.01], goal[:3, 3]]
    pos = _path(wps, [0.7, 1.0, 0.7], t_m - t_g)
    s = min_jerk((t_m - t_g) / 2.4)
    obj_m = np.stack([_pose(slerp_matrices(X_O0[:3, :3], goal[:3, :3], si), p) for si, p in zip(s, pos, strict=True)])
    hand_m = obj_m @ X_OH
    torso_m = _torso_behind(hand_m, np.zeros(len(t_m)))
    t_rel = t_m[-1]
    t_l, hand_l, torso_l = _release(t_rel, hand_m[-1], torso_m[-1], np.array([-0.05, 0.0, 0.15]))
    obj_l = np.repeat(goal[None], len(t_l), 0)
    after = before.with_object("small_box", RigidTransform(goal))
    phases = {"reach": _phase(t_r, hand_r, torso_r, obj_r), "manipulate": _phase(t_m, hand_m, torso_m, obj_m),
              "release": _phase(t_l, hand_l, torso_l, obj_l)}
    return SyntheticAction("small_box", 0.0, float(t_g), float(t_rel), float(t_l[-1]), before, after, phases)


def door_demo(scenario, rng: np.random.Generator, *, angle_deg: float = 82.0) -> SyntheticAction:
    """Task 2, first action: pull the cabinet door open along its hinge arc by the bar handle."""
    init = scenario.initial()
    X_D0 = init.pose("cabinet_door").GetAsMatrix4()
    # palm facing the door (normal = door +x), fingers wrapping across the bar (door -y), 3.5 cm in front of it
    R_DH = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    R_DH = RotationMatrix.MakeXRotation(np.deg2rad(rng.normal(0, 4))).matrix() @ R_DH
    X_DH = _pose(R_DH, [-0.0525 - 0.035, 0.53, 0.83])
    X_WH_grasp = X_D0 @ X_DH
    t_r, hand_r, torso_r = _reach(X_WH_grasp, np.array([-0.1, 0.3]),
                                  X_WH_grasp[:2, 3] - np.array([0.40, -0.16]), 0.0, 0.0, 2.0,
                                  X_WH_grasp[:3, 2], rng)
    obj_r = np.repeat(X_D0[None], len(t_r), 0)
    t_g = t_r[-1]
    dur = 3.0
    t_m = _times(t_g, t_g + dur)
    th = np.deg2rad(angle_deg) * min_jerk((t_m - t_g) / dur)
    obj_m = np.stack([X_D0 @ _pose(RotationMatrix.MakeZRotation(a).matrix(), [0, 0, 0]) for a in th])
    hand_m = obj_m @ X_DH
    torso_m = _torso_behind(hand_m, 0.8 * th)
    t_rel = t_m[-1]
    approach = hand_m[-1][:3, 2]
    t_l, hand_l, torso_l = _release(t_rel, hand_m[-1], torso_m[-1], -0.12 * approach + [0, 0, -0.03])
    obj_l = np.repeat(obj_m[-1][None], len(t_l), 0)
    after = init.with_object("cabinet_door", RigidTransform(obj_m[-1]))
    phases = {"reach": _phase(t_r, hand_r, torso_r, obj_r), "manipulate": _phase(t_m, hand_m, torso_m, obj_m),
              "release": _phase(t_l, hand_l, torso_l, obj_l)}
    return SyntheticAction("cabinet_door", 0.0, float(t_g), float(t_rel), float(t_l[-1]), init, after, phases)


# ---------------------------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def small_box_adapted(scenarios, worlds):
    action = small_box_demo(scenarios["task1_box_lid"], np.random.default_rng(1))
    return action, adapt_action(worlds["task1_box_lid"], action)


@pytest.fixture(scope="module")
def door_adapted(scenarios, worlds):
    action = door_demo(scenarios["task2_cabinet_cereal"], np.random.default_rng(2))
    return action, adapt_action(worlds["task2_cabinet_cereal"], action)


CASES = ["small_box_adapted", "door_adapted"]
# the small box's case adapts it first (its fixture): over ~10 s, so out of the fast lane
FEASIBILITY_CASES = [pytest.param("small_box_adapted", marks=pytest.mark.slow), "door_adapted"]


# ---------------------------------------------------------------------------------------------- tests


def test_nodes_respect_spacing_and_share_boundaries(scenarios):
    action = small_box_demo(scenarios["task1_box_lid"], np.random.default_rng(0))
    from tai_drake.learning.adaptation.graph import MAX_NODES_PER_PHASE

    cfg = AdaptationConfig()
    nodes = build_nodes(action, cfg)
    sl = nodes.phase_slices
    assert sl["reach"].stop - 1 == sl["manipulate"].start and sl["manipulate"].stop - 1 == sl["release"].start
    for name in PHASES:
        t = nodes.times[sl[name]]
        assert 3 <= len(t) <= MAX_NODES_PER_PHASE
        assert np.all(np.diff(t) <= cfg.node_spacing * 1.5)
    assert nodes.times[sl["reach"].stop - 1] == pytest.approx(action.grasp)



def test_node_spacing_from_the_scenario_sets_the_node_count(scenarios):
    """The scenario's ``learning.adaptation.node_spacing`` reaches the graph: the demonstration's phases
    (reach 1.8 s, manipulate 2.4 s, release 0.9 s) get duration / spacing + 1 nodes each, within [3, 25],
    the two phase boundaries shared."""
    import dataclasses

    from tai_drake.learning.pipeline import adaptation_config
    from tai_drake.scenario import AdaptationSpec, LearningSpec

    s = scenarios["task1_box_lid"]
    action = small_box_demo(s, np.random.default_rng(0))

    def counts(spacing):
        cfg = adaptation_config(dataclasses.replace(s, learning=LearningSpec(AdaptationSpec(node_spacing=spacing))))
        nodes = build_nodes(action, cfg)
        return len(nodes.times), [nodes.phase_slices[p].stop - nodes.phase_slices[p].start for p in PHASES]

    assert [round(action.phases[p].times[-1] - action.phases[p].times[0], 6) for p in PHASES] == [1.8, 2.4, 0.9]
    assert len(build_nodes(action, adaptation_config(s)).times) == counts(0.15)[0] == 35  # the default spacing
    assert counts(0.15) == (35, [13, 17, 7])
    assert counts(0.3) == (18, [7, 9, 4])
    assert counts(0.05) == (67, [25, 25, 19])  # at most 25 per phase

@pytest.mark.parametrize("case", FEASIBILITY_CASES)
def test_feasible_at_95_percent_of_nodes(case, request):
    _, adapted = request.getfixturevalue(case)
    bad = [r for r in adapted.node_reports if not r.feasible]
    assert adapted.feasible_share >= 0.95, bad
    assert set(adapted.phases) == set(PHASES)


@pytest.mark.parametrize("case", CASES)
def test_grasp_constraint_holds_to_1mm(case, request):
    action, adapted = request.getfixturevalue(case)
    man = adapted.phases["manipulate"]
    ph = action.phases["manipulate"]
    from tai_drake.learning.adaptation.graph import interp_poses

    X_WO = interp_poses(ph.times, ph.object, man.times)
    expected = X_WO @ adapted.X_OG
    assert np.max(np.linalg.norm(man.positions - expected[:, :3, 3], axis=1)) <= 1e-3
    assert np.max(np.abs(man.gripper[:, :3, :3] - expected[:, :3, :3])) <= 1e-6
    # the reach ends and the release starts at the grasp
    assert np.linalg.norm(adapted.phases["reach"].gripper[-1] - expected[0]) <= 1e-3
    assert np.linalg.norm(adapted.phases["release"].gripper[0] - expected[-1]) <= 1e-3


@pytest.mark.parametrize("case", CASES)
def test_follows_the_hand_where_feasible(case, request):
    """Reach/release nodes stay within 6 cm (median 3 cm) of the hand mapped through the grasp offset."""
    action, adapted = request.getfixturevalue(case)
    err = adapted_follow_error(action, adapted)
    free = np.concatenate([err["reach"][:-1], err["release"][1:]])
    assert np.median(free) <= 0.03, free
    assert np.max(free) <= 0.12, free
    # the tail of the reach (last third, where the hand closes in) is followed closely
    tail = err["reach"][-len(err["reach"]) // 3:]
    assert np.max(tail) <= 0.03, tail


@pytest.mark.parametrize("case", CASES)
def test_base_speed_limits(case, request):
    _, adapted = request.getfixturevalue(case)
    for traj in adapted.phases.values():
        dt = np.diff(traj.times)
        v = np.linalg.norm(np.diff(traj.base[:, :2], axis=0), axis=1) / dt
        w = np.abs(np.diff(traj.base[:, 2])) / dt
        assert np.all(v <= BASE_SPEED + 1e-4), v.max()
        assert np.all(w <= BASE_YAW_RATE + 1e-4), w.max()


@pytest.mark.parametrize("case", CASES)
def test_ring_holds_at_every_node(case, request):
    """The reachability ring holds at every node, except where the repair moved a node off it onto a pose
    the real robot model verified (IK, limits, collisions): those nodes must then be feasible."""
    _, adapted = request.getfixturevalue(case)
    ring = RING
    feasible = {(r.phase, r.index): r.feasible for r in adapted.node_reports}
    tol = 1e-4
    for phase, traj in adapted.phases.items():
        rv = ring_values(traj, adapted.torso, ring)
        r_min, r_max, _ = ring.bands(traj.gripper[:, :3, 0])
        side = rv["horizontal"] >= HEADING_MIN_HORIZONTAL
        on_ring = ((rv["r"] >= r_min - tol) & (rv["r"] <= r_max + tol)
                   & (rv["bearing"] >= ring.bearing_min - tol) & (rv["bearing"] <= ring.bearing_max + tol)
                   & (rv["dz"] >= ring.dz_min - tol) & (rv["dz"] <= ring.dz_max + tol)
                   & (~side | (np.abs(rv["heading"]) <= ring.heading_max + tol)))
        off = [i for i in np.flatnonzero(~on_ring)]
        assert all(feasible.get((phase, int(i)), False) for i in off), (phase, off, rv["r"][off])
    assert ring.torso_min <= adapted.torso <= ring.torso_max


def test_grasp_chosen_near_the_human(small_box_adapted):
    action, adapted = small_box_adapted
    X_OG = adapted.X_OG
    assert X_OG[2, 0] == pytest.approx(-1.0, abs=1e-6)  # from above, like the palm
    assert abs(X_OG[1, 1]) == pytest.approx(1.0, abs=1e-6)  # closing across the 8 cm (object y)
    assert adapted.grasp_distance < 0.08
    assert human_grasp(action)[2, 3] > X_OG[2, 3]  # the palm is above the tool point


def test_door_arc_and_base_retreat(door_adapted):
    """The manipulate-phase gripper follows the hinge arc: constant distance from the hinge axis."""
    action, adapted = door_adapted
    hinge = action.state_before.pose("cabinet_door").translation()
    man = adapted.phases["manipulate"]
    radius = np.linalg.norm(man.positions[:, :2] - hinge[:2], axis=1)
    assert np.ptp(radius) < 1e-3
    assert man.base[-1, 0] < man.base[0, 0] - 0.2  # the robot steps back while pulling


def test_round_trip_dict(small_box_adapted):
    _, adapted = small_box_adapted
    back = AdaptedAction.from_dict(adapted.to_dict())
    assert back.object == adapted.object and back.feasible_share == adapted.feasible_share
    np.testing.assert_allclose(back.X_OG, adapted.X_OG)
    for name in PHASES:
        np.testing.assert_allclose(back.phases[name].gripper, adapted.phases[name].gripper)
        np.testing.assert_allclose(back.phases[name].base, adapted.phases[name].base)
    assert back.node_reports == adapted.node_reports


def test_world_state_restored(scenarios, worlds, small_box_adapted):
    w = worlds["task1_box_lid"]
    state = w.current_state()
    np.testing.assert_allclose(state.pose("small_box").GetAsMatrix4(),
                               scenarios["task1_box_lid"].initial().pose("small_box").GetAsMatrix4(), atol=1e-9)


def test_footprint_rows_keep_the_side_the_base_is_on():
    """The keep-out half-plane of a table leg is its face the base is beyond at the iterate (so a base beside
    the leg may pass it and slide under the table top), the spine counts against table tops only, and
    footprints out of range give no rows."""
    from types import SimpleNamespace

    from tai_drake.learning.adaptation.program import ROBOT_PARTS, footprint_rows
    from tai_drake.learning.adaptation.scene import Footprint

    cfg = AdaptationConfig()
    leg = Footprint(np.array([1.0, 0.0]), np.eye(2), np.array([0.025, 0.025]), "table", (0.0, 0.68))
    top = Footprint(np.array([1.4, 0.0]), np.eye(2), np.array([0.4, 0.7]), "table", (0.68, 0.72))
    tg = SimpleNamespace(footprints=(leg,))
    base = (0.0, 0.0), (0.334, 0.334)
    body = next(p for p in ROBOT_PARTS if p[:2] == base)
    rows = footprint_rows(tg, np.array([[1.2, 0.5, 0.0]]), cfg)  # beside the leg (+y), ahead of it in x
    assert len(rows) == 1  # the base body (the spine starts above the leg's bottom)
    i, n, _, bound = rows[0]
    np.testing.assert_allclose(n, [0.0, 1.0])
    assert bound == pytest.approx(0.025 + cfg.footprint_margin + body[1][1])
    assert footprint_rows(tg, np.array([[3.0, 3.0, 0.0]]), cfg) == []
    tg = SimpleNamespace(footprints=(top,))
    rows = footprint_rows(tg, np.array([[0.75, 0.0, 0.0]]), cfg)  # base front edge 8 cm under the top
    assert len(rows) == 1  # the spine; the base body passes under
    np.testing.assert_allclose(rows[0][1], [-1.0, 0.0])
    spine = next(p for p in ROBOT_PARTS if p[2][0] > 0.0)
    # n . b >= -(table edge) + margin + the spine's reach ahead of the base centre (its front: -0.06 m)
    assert rows[0][3] == pytest.approx(-1.0 + cfg.footprint_margin + spine[1][0] + spine[0][0])


# ---------------------------------------------------------------------------------------------- generated demos

DEMOS = Path(__file__).resolve().parents[1] / "scenarios" / "demos"


def _segmented(path: Path):
    from tai_drake.demos.format import load_demonstration
    from tai_drake.demos.segmentation import segment_demonstration

    demo, _ = load_demonstration(path)
    return segment_demonstration(demo).actions


@pytest.mark.slow
@pytest.mark.skipif(not (DEMOS / "task2" / "action_cabinet_door_000.json").exists(), reason="no generated demos")
@pytest.mark.parametrize("task,file,obj,share", [
    ("task2_cabinet_cereal", "task2/action_cabinet_door_000.json", "cabinet_door", 0.95),
    ("task1_box_lid", "task1/task_000.json", "lid", 0.95),
])
def test_generated_demonstrations(worlds, task, file, obj, share):
    """Segmented teacher demonstrations (tai_drake.demos): door opening and lid removal adapt to the PR2."""
    from tai_drake.learning.adaptation.graph import interp_poses

    action = next(a for a in _segmented(DEMOS / file) if a.object == obj)
    adapted = adapt_action(worlds[task], action)
    assert adapted.feasible_share >= share, [r for r in adapted.node_reports if not r.feasible]
    man = adapted.phases["manipulate"]
    ph = action.phases["manipulate"]
    expected = interp_poses(ph.times, ph.object, man.times) @ adapted.X_OG
    assert np.max(np.linalg.norm(man.positions - expected[:, :3, 3], axis=1)) <= 1e-3


@pytest.mark.slow
@pytest.mark.skipif(not (DEMOS / "task2" / "action_cereal_003.json").exists(), reason="no generated demos")
def test_weakest_cereal_demonstration_adapts_as_the_shipped_model_records(scenarios, worlds):
    """Issue 5, live: Task 2's weakest demonstration (action_cereal_003: the teacher's hand turns ~90 deg in
    its last 0.6 s into the shelf; 0.91 of nodes before the clamped second attempt) adapts with the learner's
    shared grasp (the shipped model's) at >= 95 % of nodes, the grasp constraint within 1 mm while carrying,
    and to exactly the share the shipped model records for it."""
    from tai_drake.learning.adaptation.graph import interp_poses
    from tai_drake.learning.grasps import grasp_candidates
    from tai_drake.learning.learned import LearnedTask
    from tai_drake.learning.pipeline import learning_inputs, shipped_models_dir

    s, world = scenarios["task2_cabinet_cereal"], worlds["task2_cabinet_cereal"]
    inputs = learning_inputs(s)
    model = LearnedTask.load(shipped_models_dir(s) / f"{s.name}-{inputs.digest()}.json")
    X_OG = model.skills["cereal"].grasp
    chosen = min(grasp_candidates(world, "cereal"), key=lambda c: float(np.abs(c.matrix() - X_OG).max()))
    assert np.abs(chosen.matrix() - X_OG).max() < 1e-9
    cereal = [(f.name, a) for f in inputs.action_files for a in _segmented(f) if a.object == "cereal"]
    k = [name for name, _ in cereal].index("action_cereal_003.json")
    action = cereal[k][1]
    adapted = adapt_action(world, action, candidates=[chosen])
    assert adapted.feasible_share >= 0.95, [r for r in adapted.node_reports if not r.feasible]
    assert adapted.feasible_share == pytest.approx(model.report["adaptation"]["cereal"]["shares"][k], abs=1e-12)
    man = adapted.phases["manipulate"]
    ph = action.phases["manipulate"]
    expected = interp_poses(ph.times, ph.object, man.times) @ adapted.X_OG
    assert np.max(np.linalg.norm(man.positions - expected[:, :3, 3], axis=1)) <= 1e-3


@pytest.mark.parametrize("task", ["task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet"])
def test_every_shipped_demonstration_adapts_to_the_pr2(scenarios, task):
    """Issue 5: every shipped action demonstration of every task adapted at >= 95 % of its nodes, as the
    shipped model (learned by this code from these demonstrations: its name is their digest) records it per
    demonstration. ``test_learning_pipeline`` re-learns Task 1 and finds the same shares; the test above
    re-adapts the weakest of all."""
    from tai_drake.learning.learned import LearnedTask
    from tai_drake.learning.pipeline import learning_inputs, shipped_models_dir

    s = scenarios[task]
    inputs = learning_inputs(s)
    path = shipped_models_dir(s) / f"{s.name}-{inputs.digest()}.json"
    assert path.is_file(), "the shipped model is stale: regenerate scenarios/models (see its README)"
    report = LearnedTask.load(path).report["adaptation"]
    examples = [a.object for f in inputs.action_files for a in _segmented(f)]
    assert set(report) == set(examples)
    for obj, entry in report.items():
        shares = entry["shares"]
        assert len(shares) == entry["demonstrations"] == examples.count(obj)
        assert min(shares) >= 0.95, (obj, shares)
        assert np.mean(shares) == pytest.approx(entry["feasible_share"], abs=1e-12)


def test_repair_deviates_a_free_node_out_of_the_table(worlds):
    """A free node whose targeted tool pose puts the fingers into the table top (Task 1's table, top at 0.72 m,
    top-down approach, tool point 5 mm above it): the exact chained IK finds nothing; allowed to deviate, the
    repair finds a collision-free pose within the 0.10 m box and 30 deg of the target, and no farther from it
    than it must be (it lifts the hand by less than the box allows)."""
    from tai_drake.learning.adaptation.repair import ik_step
    from tai_drake.state import BasePose
    from tai_drake.world.kinematics import Kinematics

    world = worlds["task1_box_lid"]
    kin = Kinematics(world)
    cfg = AdaptationConfig()
    world.set_state(world.scenario.initial())
    saved = world.robot_positions()
    torso = 0.2
    base = np.array([0.05, -0.35, 0.0])
    X = RigidTransform(RotationMatrix.MakeYRotation(np.pi / 2), [0.55, -0.60, 0.725])  # tool x pointing down
    seed = kin.solve(RigidTransform(X.rotation(), X.translation() + [0, 0, 0.15]), base=BasePose(*base),
                     torso=torso, restarts=2, rng=np.random.default_rng(0))
    assert seed.success
    half = np.array([0.05, 0.05, 0.1])
    try:
        assert ik_step(world, kin, X, seed.q, torso, base - half, base + half, base, None) is None
        q = ik_step(world, kin, X, seed.q, torso, base - half, base + half, base, None, deviation=cfg)
        assert q is not None
        reached = world.tool_pose(kin.side, q)
        offset = reached.translation() - X.translation()
        assert np.abs(offset).max() <= cfg.deviate_position + 1e-3
        assert RotationMatrix(X.rotation().inverse() @ reached.rotation()).ToAngleAxis().angle() <= (
            cfg.deviate_angle + np.deg2rad(1.0))
        assert 0.005 < offset[2] < 0.08, offset  # lifted clear of the top, not to the box's edge
        assert kin.collision_reason(q) == ""
        assert np.all(np.abs(q[world.base_indices] - base) <= half + 1e-6)
    finally:
        world.set_robot_positions(saved)


def test_base_nominal_moves_behind_a_gripper_the_teacher_faced_away_from():
    """``behind_the_gripper``: where the teacher's heading is within ``heading_max - 20 deg`` of the tool's
    approach the nominal base stays; 90 deg off (a box carried by its end, the teacher turned to walk on) it
    becomes the base facing the approach with the gripper at the nominal reach straight ahead of the
    shoulder; in between it blends (and never leaves the segment between the two)."""
    from tai_drake.learning.adaptation import RingModel
    from tai_drake.learning.adaptation.targets import behind_the_gripper

    ring = RingModel()
    G = np.tile(np.eye(4), (3, 1, 1))
    G[:, :3, 3] = [0.8, 0.8, 0.9]  # tool x = world x: a horizontal approach heading 0
    head = np.zeros(3)
    base_nom = np.array([[0.0, 0.0, np.deg2rad(30.0)], [0.1, -0.1, np.deg2rad(90.0)],
                         [0.05, 0.0, np.deg2rad(60.0)]])
    out = behind_the_gripper(base_nom, G, head, ring)
    np.testing.assert_allclose(out[0], base_nom[0])  # 30 deg off: kept
    assert out[1, 2] == pytest.approx(0.0, abs=1e-12)  # 90 deg off: faces the approach ...
    _, _, r_nom = ring.bands(G[:, :3, 0])
    shoulder = out[1, :2] + np.array(ring.shoulder_xy)  # yaw 0: the base frame is the world's
    np.testing.assert_allclose(G[1, :2, 3] - shoulder, [r_nom[1], 0.0], atol=1e-12)  # ... reach straight ahead
    assert 0.0 < np.deg2rad(60.0) - out[2, 2] < np.deg2rad(60.0)  # 60 deg off (in the 50-70 deg ease): blended
    behind = G[2, :2, 3] - (np.array([ring.shoulder_xy[0] + r_nom[2], ring.shoulder_xy[1]]))
    t = (out[2, :2] - base_nom[2, :2]) @ (behind - base_nom[2, :2]) / np.sum((behind - base_nom[2, :2]) ** 2)
    assert 0.0 < t < 1.0
    np.testing.assert_allclose(out[2, :2], base_nom[2, :2] + t * (behind - base_nom[2, :2]), atol=1e-12)
