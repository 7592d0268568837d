"""The teach-and-improvise planner on the real Drake worlds of the paper's tasks."""

import numpy as np
import pytest

from tai_drake.improvise import improvise, make_problem
from tai_drake.success import check_success


def _plan(scenarios, worlds, learned_models, task, *, start=None, seed=0, iterations=None, problem_hook=None):
    s, w = scenarios[task], worlds[task]
    learned = learned_models(task)
    start = start or s.initial()
    problem = make_problem(s, learned, w, start)
    if problem_hook:
        problem_hook(problem)
    return improvise(s, w, learned, start, seed=seed, iterations=iterations, problem=problem)


@pytest.fixture(scope="module")
def task1_seed3_twice(scenarios, worlds, learned_models):
    """Task 1 planned twice from its initial state with seed 3 and 40 iterations (each plan ~50 s: the
    tests below share them)."""
    return [_plan(scenarios, worlds, learned_models, "task1_box_lid", seed=3, iterations=40) for _ in range(2)]


@pytest.mark.slow
def test_task1_complete_plan_satisfies_the_teachers_intention(task1_seed3_twice, learned_models):
    out = task1_seed3_twice[0]
    plan = out.plan
    assert plan.feasible and plan.complete, plan.stats.get("pruned_by_reason")
    assert [s.action for s in plan.steps][:1] == ["lid"]  # the lid comes off before the small box goes in
    assert {s.action for s in plan.steps} == {"lid", "small_box"}
    assert all(out.success_relations.values()), out.success_relations
    # as good as the demonstrations themselves (their median Psi), not just above the completeness threshold
    assert plan.psi_final > 0.8 * learned_models("task1_box_lid").task.reference_score() > plan.psi_start
    for step in plan.steps:  # every waypoint was tracked and checked on the robot model
        m = step.payload
        assert m is not None and len(m.q) > 10
        assert np.all(np.diff(m.times) > 0)


@pytest.mark.slow
def test_task2_door_step_keeps_the_door_on_its_hinge(scenarios, worlds, learned_models):
    """The learned door opening (no hinge model given: the axis is learned from the demonstrated door
    poses) realised on the PR2 holds the door on its real hinge: the door frame's origin, which sits on
    the hinge axis, moves < 5 mm at every tracked waypoint while the door turns ~80 degrees. Where the
    wrist turns over at its flex stop (a singularity: the arm cannot hold the hand's pose exactly there) the
    in-between configurations (``manipulate jump`` ranges) keep the axis within 2.5 cm; a straight
    joint-space step through the turn-over swung it 7 cm off."""
    from pydrake.math import RigidTransform

    from tai_drake.planning.plan import PlanStep

    task = "task2_cabinet_cereal"
    s, w = scenarios[task], worlds[task]
    learned = learned_models(task)
    art = learned.skills["cabinet_door"].motion.articulation
    assert art is not None and art.residual < 0.015
    start = s.initial()
    X0 = start.pose("cabinet_door").GetAsMatrix4()
    goal = RigidTransform(art.pose_at(X0, np.deg2rad(80.0)))
    problem = make_problem(s, learned, w, start)
    after = start.with_object("cabinet_door", goal)
    assert problem.check_goal(start, "cabinet_door", "cabinet", after).feasible
    real = problem.realize_step(None, PlanStep("cabinet_door", "cabinet", goal, start, after))
    assert real.feasible, real.reason
    m = real.payload
    X_GO = RigidTransform(m.X_GO)
    held = [(t, w.tool_pose(m.side, q) @ X_GO) for t, q in zip(m.times, m.q, strict=True)
            if m.t_grasp <= t <= m.t_release]
    in_jump = np.zeros(len(m.q), bool)
    for name, (a, b) in m.segments.items():
        if name.startswith("manipulate jump"):
            in_jump[a:b] = True
    in_jump = in_jump[(m.times >= m.t_grasp) & (m.times <= m.t_release)]
    drift = np.array([np.linalg.norm(X.translation() - X0[:3, 3]) for _, X in held])
    assert drift[~in_jump].max() < 0.005, drift[~in_jump].max()
    assert drift.max() < 0.025, drift.max()
    turned = np.rad2deg(art.angle_of(X0, held[-1][1].GetAsMatrix4()))
    assert turned == pytest.approx(80.0, abs=2.0)
    assert np.all(np.diff(m.times) > 0)
    from tai_drake.planning.drake_problem import position_speed_limits

    speed = np.abs(np.diff(m.q, axis=0)) / np.diff(m.times)[:, None]  # timed within the joints' limits
    assert np.all(speed <= problem.config.speed_fraction * position_speed_limits(w) + 1e-6)


@pytest.mark.slow
def test_task2_opens_the_cabinet_before_taking_the_cereal(scenarios, worlds, learned_models):
    """From the scenario's initial state: the door first, then the cereal beside the bowl; a complete plan
    whose planned final state meets every success relation (which the planner never sees)."""
    out = _plan(scenarios, worlds, learned_models, "task2_cabinet_cereal")
    actions = [s.action for s in out.plan.steps]
    assert "cabinet_door" in actions and "cereal" in actions, out.plan.stats.get("pruned_by_reason")
    assert actions.index("cabinet_door") < actions.index("cereal")
    assert out.plan.complete and out.plan.feasible
    assert all(out.success_relations.values()), out.success_relations


def test_task2_with_ungraspable_cereal_is_the_partial_open_the_cabinet(scenarios, worlds, learned_models):
    out = _plan(scenarios, worlds, learned_models, "task2_cabinet_cereal",
                problem_hook=lambda p: p.exclude_action("cereal"))
    plan = out.plan
    assert [s.action for s in plan.steps] == ["cabinet_door"]
    assert plan.partial and not plan.complete and plan.feasible
    rel = check_success(scenarios["task2_cabinet_cereal"], out.final_state, plan.steps[0].state_before,
                        world=worlds["task2_cabinet_cereal"])
    assert rel["rotated(cabinet_door)"] and not rel["near(cereal, bowl)"]


@pytest.mark.slow
def test_same_seed_same_plan(task1_seed3_twice):
    a, b = (out.plan for out in task1_seed3_twice)
    assert [(s.action, s.template) for s in a.steps] == [(s.action, s.template) for s in b.steps]
    for sa, sb in zip(a.steps, b.steps, strict=True):
        assert np.allclose(sa.goal_pose.GetAsMatrix4(), sb.goal_pose.GetAsMatrix4(), atol=1e-12)
    assert a.psi_final == pytest.approx(b.psi_final, abs=1e-12)


def test_a_place_next_to_an_unreachable_one_is_judged_without_ik(scenarios, worlds, learned_models):
    """Task 1's lid set down on the table turned a quarter turn at (0.6, 0.37) puts the forearm into the table
    with its rim grasp, wherever the base stands: the place check fails after asking IK. A second place 8 mm
    and 0.8 deg from it (other objects unmoved) fails without any IK query, and IK agrees (checked on a
    problem without the memory); the lid unturned there is asked of IK again and is reachable. Both solvers
    (the closed form and Drake's multi-seed program) judge the three places alike."""
    from dataclasses import replace

    from pydrake.math import RigidTransform, RollPitchYaw

    task = "task1_box_lid"
    s, w, learned = scenarios[task], worlds[task], learned_models(task)
    start = s.initial()

    def lid_at(x, y, yaw):
        return start.with_object("lid", RigidTransform(RollPitchYaw(0, 0, yaw), [x, y, 0.72]))

    for ik in ("closed_form", "drake"):
        scenario = replace(s, planner=replace(s.planner, ik=ik))
        problem = make_problem(scenario, learned, w, start)
        first = problem.check_goal(start, "lid", "table", lid_at(0.6, 0.366, 1.5))
        assert not first.feasible and first.reason.startswith("place unreachable (collision"), first.reason
        assert first.counts["ik"] >= 1
        near = lid_at(0.608, 0.366, 1.514)
        second = problem.check_goal(start, "lid", "table", near)
        assert second.reason == "place unreachable (near an unreachable place)" and second.counts["ik"] == 0
        alone = make_problem(scenario, learned, w, start)
        alone.config = replace(alone.config, place_failure_radius=0.0)
        alone.check_goal(start, "lid", "table", lid_at(0.6, 0.366, 1.5))
        assert not alone.check_goal(start, "lid", "table", near).feasible
        assert alone.counts.goal_infeasible == {"place unreachable": 2}
        away = problem.check_goal(start, "lid", "table", lid_at(0.6, 0.366, -0.034))
        assert away.feasible and away.counts["ik"] > 0, away.reason
