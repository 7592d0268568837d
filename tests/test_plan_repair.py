"""Plan repair on Task 1's real Drake world: a disturbed plan's remaining steps, their goals carried along
with their templates, are checked and realised from where the world now is; which steps are done again;
a repair that cannot work says where and why, so that the re-planner searches instead."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from tai_drake.planning.motion_plan import StepMotion
from tai_drake.planning.plan_repair import RepairStep, repair, steps_to_redo

TASK = "task1_box_lid"
TOL_M, TOL_DEG = 0.03, 8.0  # the monitor's default tolerances


@pytest.fixture(scope="module")
def planned(scenarios, worlds, learned_models):
    """Task 1's plan from its start with seed 0: the lid, then the small box."""
    from tai_drake.improvise import improvise

    s, w, learned = scenarios[TASK], worlds[TASK], learned_models(TASK)
    plan = improvise(s, w, learned, s.initial(), seed=0).plan
    assert [st.action for st in plan.steps] == ["lid", "small_box"]
    return s, w, learned, plan


def _shifted(X: RigidTransform, dx: float, dy: float, yaw: float = 0.0) -> RigidTransform:
    R = RotationMatrix.MakeZRotation(yaw) @ X.rotation()
    return RigidTransform(R, X.translation() + np.array([dx, dy, 0.0]))


def test_a_goal_is_kept_in_its_templates_frame_and_a_self_templates_in_the_world(planned):
    _s, _w, _learned, plan = planned
    for step in plan.steps:
        r = RepairStep.of(step)
        assert np.allclose(r.goal(step.state_before).GetAsMatrix4(), step.goal_pose.GetAsMatrix4(), atol=1e-12)
        moved = step.state_before.with_object(step.template, _shifted(step.state_before.pose(step.template),
                                                                      0.1, 0.0))
        if step.template == step.action:  # the frame is where the step found the object: it stays put
            assert np.allclose(r.goal(moved).translation(), step.goal_pose.translation(), atol=1e-12)
        elif step.template not in ("table",):
            assert np.allclose(r.goal(moved).translation() - step.goal_pose.translation(), [0.1, 0, 0], atol=1e-12)
        assert RepairStep.from_dict(r.to_dict()).goal(step.state_before).IsNearlyEqualTo(step.goal_pose, 1e-12)


def test_steps_to_redo_are_the_rest_and_any_done_step_undone_since(planned):
    """From step 1 on the small box's step is redone, the lid's (still where it went) is not; the plan over,
    a lid pushed 5 cm from its goal is redone and one nudged 1 cm (inside the 3 cm tolerance) is not."""
    _s, _w, _learned, plan = planned
    lid, small = plan.steps
    final = small.state_after
    names = lambda redo: [r.action for r in redo]  # noqa: E731
    assert names(steps_to_redo(plan.steps, 1, small.state_before, TOL_M, TOL_DEG)) == ["small_box"]
    assert names(steps_to_redo(plan.steps, 0, lid.state_before, TOL_M, TOL_DEG)) == ["lid", "small_box"]
    assert names(steps_to_redo(plan.steps, 2, final, TOL_M, TOL_DEG)) == []
    pushed = final.with_object("lid", _shifted(final.pose("lid"), 0.05, 0.0))
    assert names(steps_to_redo(plan.steps, 2, pushed, TOL_M, TOL_DEG)) == ["lid"]
    nudged = final.with_object("lid", _shifted(final.pose("lid"), 0.01, 0.0))
    assert names(steps_to_redo(plan.steps, 2, nudged, TOL_M, TOL_DEG)) == []
    turned = final.with_object("lid", _shifted(final.pose("lid"), 0.0, 0.0, math.radians(12.0)))
    assert names(steps_to_redo(plan.steps, 2, turned, TOL_M, TOL_DEG)) == ["lid"]


def test_an_object_on_a_joint_keeps_its_goal_in_the_world_when_its_template_moves(planned):
    """A done step whose template was moved 10 cm is done again when its goal moves with the template, and
    left alone when the object is one whose goal stays in the world frame (a door's: ``world_goals``); the
    record of such a step says so and reads back the same goal."""
    _s, _w, _learned, plan = planned
    final = plan.steps[-1].state_after
    for i, step in enumerate(plan.steps):
        if step.template in (step.action, "table") or any(s.action == step.action for s in plan.steps[i + 1:]):
            continue
        if any(s.action == step.template for s in plan.steps):
            continue  # the template is itself a step's object: its own step would be redone too
        moved = final.with_object(step.template, _shifted(final.pose(step.template), 0.1, 0.0))
        assert [r.action for r in steps_to_redo(plan.steps, len(plan.steps), moved, TOL_M, TOL_DEG)] == [step.action]
        assert steps_to_redo(plan.steps, len(plan.steps), moved, TOL_M, TOL_DEG, {step.action}) == ()
        r = RepairStep.of(step, in_world=True)
        assert r.in_world and r.goal(moved).IsNearlyEqualTo(step.goal_pose, 1e-12)
        back = RepairStep.from_dict(r.to_dict())
        assert back.in_world and back.goal(moved).IsNearlyEqualTo(step.goal_pose, 1e-12)
        return
    pytest.fail(f"no step of {[(s.action, s.template) for s in plan.steps]} has a movable template")


def test_a_displaced_small_box_is_repaired_in_one_step_to_the_same_place_in_its_templates_frame(planned):
    """The small box pushed 8 cm along the table before its step: the repair realises that one step from
    where the robot stands (at most its three strategies), with the goal where the template puts it (to
    1e-9 m), the end complete; done twice, the same goal and motion."""
    from tai_drake.improvise import make_problem

    s, w, learned, plan = planned
    lid, small = plan.steps
    before = small.state_before
    observed = before.with_object("small_box", _shifted(before.pose("small_box"), -0.08, 0.0))
    q = lid.payload.q[-1]
    redo = steps_to_redo(plan.steps, 1, observed, TOL_M, TOL_DEG)
    outs = []
    for _ in range(2):
        problem = make_problem(s, learned, w, observed, q)
        out = repair(problem, redo)
        assert out.plan is not None, out.reason
        assert problem.counts.realize <= 3
        outs.append(out.plan)
    p = outs[0]
    assert p.complete and p.feasible and p.stats == {"repaired": 1}
    (step,) = p.steps
    assert (step.action, step.template) == ("small_box", small.template)
    expected = redo[0].goal(observed)
    assert np.linalg.norm(step.goal_pose.translation() - expected.translation()) < 1e-9
    assert isinstance(step.payload, StepMotion) and step.payload.object == "small_box"
    assert np.allclose(step.payload.q[0], q, atol=1e-9)  # it starts where the robot stands
    assert np.array_equal(step.payload.q, outs[1].steps[0].payload.q)


def test_a_repair_whose_goal_is_taken_fails_at_that_step_without_realising(planned):
    """The lid put where the small box is to go: the repair stops at its goal check (step 0, a collision)
    and realises nothing, so the re-planner goes on to search."""
    from tai_drake.improvise import make_problem

    s, w, learned, plan = planned
    lid, small = plan.steps
    redo = steps_to_redo(plan.steps, 1, small.state_before, TOL_M, TOL_DEG)
    goal = redo[0].goal(small.state_before)
    blocked = small.state_before.with_object("lid", RigidTransform(small.state_before.pose("lid").rotation(),
                                                                   goal.translation() + [0, 0, 0.01]))
    problem = make_problem(s, learned, w, blocked, lid.payload.q[-1])
    out = repair(problem, redo)
    assert out.plan is None and out.failed_step == 0 and problem.counts.realize == 0
    assert "collision" in out.reason or "unsupported" in out.reason, out.reason


def test_a_repaired_step_tries_first_the_strategy_that_realised_it_before(planned):
    """Each realised step names its strategy (kept through plan.json). A re-plan's problem tries for each
    object the strategy its redone step was realised by first: the displaced small box remembered as
    realised "direct" is repaired by the direct strategy, where the scenario's order realises it by
    another; without the memory (``strategy_memory=False``) the order is the scenario's."""
    from dataclasses import replace

    from tai_drake.improvise import ScenarioReplanner
    from tai_drake.planning.plan import Plan

    s, w, learned, plan = planned
    lid, small = plan.steps
    assert {st.payload.strategy for st in plan.steps} <= set(s.planner.motion.strategies or ("learned", "stand",
                                                                                               "direct"))
    loaded = Plan.from_dict(plan.to_dict(), payload_loader=StepMotion.from_dict)
    assert [st.payload.strategy for st in loaded.steps] == [st.payload.strategy for st in plan.steps]
    assert RepairStep.of(small).strategy == small.payload.strategy != ""
    observed = small.state_before.with_object("small_box", _shifted(small.state_before.pose("small_box"), -0.08, 0))
    q = lid.payload.q[-1]
    redo = steps_to_redo(plan.steps, 1, observed, TOL_M, TOL_DEG)
    plain = repair(ScenarioReplanner(s, w, learned, 0, strategy_memory=False).problem(observed, q, redo), redo)
    assert plain.plan is not None and plain.plan.steps[0].payload.strategy != "direct"
    remembered = tuple(replace(r, strategy="direct") for r in redo)
    replanner = ScenarioReplanner(s, w, learned, 0)
    problem = replanner.problem(observed, q, remembered)
    assert problem.config.first_strategies == (("small_box", "direct"),)
    assert problem.realiser.order("small_box")[0] == "direct" and problem.realiser.order("lid")[0] == "learned"
    out = repair(problem, remembered)
    assert out.plan is not None and out.plan.steps[0].payload.strategy == "direct", out.reason
    assert problem.counts.realize == 1
    off = ScenarioReplanner(s, w, learned, 0, strategy_memory=False).problem(observed, q, remembered)
    assert off.config.first_strategies == () and off.realiser.order("small_box")[0] == "learned"


def test_a_repaired_step_carries_first_the_way_it_was_carried_before(planned):
    """Each realised step names how its carry was realised (as learned, or a fall-back), kept through
    plan.json and the redo records. A re-plan's carry tries that one first: the small box nudged 6 cm,
    remembered as carried by withdraw-drive-place, is carried so, where the fixed order carries it as
    learned; without the memory (``carry_memory=False``) the order is the fixed one."""
    from dataclasses import replace

    from tai_drake.improvise import ScenarioReplanner
    from tai_drake.planning.drake_problem.carry import CARRIES
    from tai_drake.planning.plan import Plan

    s, w, learned, plan = planned
    lid, small = plan.steps
    assert {st.payload.carry for st in plan.steps} <= set(CARRIES)
    loaded = Plan.from_dict(plan.to_dict(), payload_loader=StepMotion.from_dict)
    assert [st.payload.carry for st in loaded.steps] == [st.payload.carry for st in plan.steps]
    assert RepairStep.of(small).carry == small.payload.carry != ""
    assert RepairStep.from_dict(RepairStep.of(small).to_dict()).carry == small.payload.carry
    observed = small.state_before.with_object("small_box", _shifted(small.state_before.pose("small_box"), 0, 0.06))
    q = lid.payload.q[-1]
    redo = tuple(replace(r, strategy="", carry="withdraw_drive_place")
                 for r in steps_to_redo(plan.steps, 1, observed, TOL_M, TOL_DEG))
    plain = ScenarioReplanner(s, w, learned, 0, carry_memory=False).problem(observed, q, redo)
    assert plain.config.first_carries == () and plain.realiser.carrier.order("small_box") == CARRIES
    fixed = repair(plain, redo)
    assert fixed.plan is not None and fixed.plan.steps[0].payload.carry == "learned", fixed.reason
    problem = ScenarioReplanner(s, w, learned, 0).problem(observed, q, redo)
    assert problem.config.first_carries == (("small_box", "withdraw_drive_place"),)
    assert problem.realiser.carrier.order("small_box")[0] == "withdraw_drive_place"
    assert problem.realiser.carrier.order("lid") == CARRIES
    out = repair(problem, redo)
    assert out.plan is not None and out.plan.steps[0].payload.carry == "withdraw_drive_place", out.reason


def test_a_re_plan_searches_with_the_re_plan_budget(planned):
    """A re-plan that searches grows its tree ``planner.replan_iterations`` iterations per round (a round
    more while incomplete: ``regrow_rounds``), ``planner.iterations`` when that is unset, and the
    replanner's own ``iterations`` over both; the budget counts iterations, so the same seed gives the same
    plan."""
    from dataclasses import replace

    from tai_drake.improvise import ScenarioReplanner

    s, w, learned, plan = planned
    lid, small = plan.steps
    observed = small.state_before.with_object("small_box", _shifted(small.state_before.pose("small_box"), 0, 0.05))
    q = lid.payload.q[-1]
    rounds = 1 + s.planner.regrow_rounds

    def grown(planner_spec, **options):
        out = ScenarioReplanner(replace(s, planner=planner_spec), w, learned, 3, **options).plan(observed, q, 0)
        assert not out.stats.get("repaired")
        return out.stats["iterations"], out

    small_budget = replace(s.planner, iterations=12, replan_iterations=4)
    its, first = grown(small_budget)
    assert its in range(4, 4 * rounds + 1, 4), its
    its_again, again = grown(small_budget)
    assert its_again == its and again.to_dict()["steps"] == first.to_dict()["steps"]
    its, _ = grown(replace(small_budget, replan_iterations=None))
    assert its in range(12, 12 * rounds + 1, 12), its
    its, _ = grown(small_budget, iterations=6)
    assert its in range(6, 6 * rounds + 1, 6), its
