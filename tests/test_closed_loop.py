"""The closed loop on real Drake simulations: a lost grasp is seen within 0.2 s of simulated time, and a
disturbed object the task no longer needs moved is left alone (a whole closed-loop episode, a minute: an
``episode`` test, CI's step of its own). (The same re-plan for the same seed, end to end through ``run
--closed-loop``: ``test_closed_loop_run``.)"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform

from tai_drake.execution import ExecutionPlan, GraspEvent, JointTrajectory
from tai_drake.execution.disturbances import Disturbance, Disturber
from tai_drake.execution.monitoring import ExecutionMonitor, MonitorTolerances, Observer, StepWindow
from tai_drake.execution.plan_run import PlanRun
from tai_drake.execution.run_watch import RunWatch
from tai_drake.state import BasePose
from tai_drake.world.kinematics import Kinematics
from tai_drake.world.simulation_world import build_simulation

TASK = "task1_box_lid"


def _clear_start(world):
    """Task 1's start with the robot backed off until its ready arm clears the table."""
    kin, state = Kinematics(world, "r"), world.scenario.initial()
    for dx in (0.0, -0.05, -0.1, -0.15, -0.2):
        base = BasePose(state.base.x + dx, state.base.y, state.base.yaw)
        if not kin.collision_reason(world.robot_q(base, state.torso)):
            return state.with_base(base)
    raise AssertionError("no clear start")


def test_a_grasp_lost_in_the_simulation_is_seen_within_0_2_s(scenarios, worlds):
    """The small box welded to the gripper at 0.5 s, lifted 10 cm with the torso, then taken from the hand at
    3.0 s (``drop_held``): the monitor, observing through tracker noise every 0.1 s, reports the grasp lost
    between 3.0 and 3.2 s of simulated time."""
    s, w = scenarios[TASK], worlds[TASK]
    start = _clear_start(w)
    start = start.with_base(start.base, torso=start.torso - 0.1)  # room to lift by 10 cm
    q0 = w.robot_q(start.base, start.torso)
    q1 = q0.copy()
    q1[w.torso_index] += 0.1
    probe = build_simulation(s, start, ())
    c0 = probe.new_context(q0, start)
    X_GO = probe.tool_pose(c0, "r").inverse() @ probe.object_pose(c0, "small_box")
    grasp = GraspEvent("small_box", "r", 0.5, 5.5, X_GO)
    plan = ExecutionPlan(JointTrajectory([0.0, 1.0, 2.5, 6.0], np.vstack([q0, q0, q1, q1])), (grasp,), start, start)
    sim = build_simulation(s, start, plan.grasps)
    context = sim.new_context(q0, start)
    disturber = Disturber(sim, plan, [Disturbance("drop_held", 3.0, "small_box")])
    run = PlanRun(sim, plan, context, RunWatch(sim, plan, 0.3, 1.0), settle_s=0.5,
                  check_interval=s.simulation.monitor_period_s, disturber=disturber)
    window = StepWindow(0, "small_box", "r", 0.0, 6.0, 0.5, 5.5, X_GO, start, start)
    monitor, observer = ExecutionMonitor([window], s.movable_objects), Observer(s.movable_objects,
                                                                               np.random.default_rng(0))

    def observe(ctx, t):
        return monitor.check(observer.observe(sim.state(ctx), t), {"r": sim.tool_pose(ctx, "r"),
                                                                    "l": sim.tool_pose(ctx, "l")}, t)

    end = run.advance(observe=observe, observe_period=MonitorTolerances().period_s)
    d = end.observed
    assert d is not None and (d.kind, d.object) == ("grasp_lost", "small_box"), end
    assert 3.0 - 1e-6 <= d.t <= 3.2 + 1e-6
    assert abs(d.offset_m - 0.1) < 0.02  # the box is back on the table, 10 cm below the hand's grasp pose
    assert [a.applied for a in disturber.applied] == [True]


@pytest.fixture(scope="module")
def planned(scenarios, worlds, learned_models):
    """Task 1's plan from its start with seed 0 (lid beside the box, then the small box into it) and the
    second step's window."""
    from tai_drake.execution.monitoring import step_windows
    from tai_drake.improvise import improvise

    s, w, learned = scenarios[TASK], worlds[TASK], learned_models(TASK)
    out = improvise(s, w, learned, s.initial(), seed=0)
    assert [st.action for st in out.plan.steps] == ["lid", "small_box"]
    return s, w, learned, out.plan, step_windows(out.plan)[1]


def _closed_loop(planned, seed: int, disturbance):
    from tai_drake.execution.closed_loop import execute_closed_loop
    from tai_drake.improvise import ScenarioReplanner

    s, w, learned, plan, _second = planned
    return execute_closed_loop(s, w, plan, ScenarioReplanner(s, w, learned, seed), seed=seed,
                               disturbances=[disturbance])


@pytest.mark.episode
def test_a_disturbed_object_the_task_no_longer_needs_moved_is_left_alone(planned):
    """The lid, already beside the box, pushed 4-6 cm (the first push among a few that the learned
    intention still accepts) 1 s into the second step: the loop sees it move, keeps its plan (nothing left
    of it handles the lid, its end still meets the intention, its path clears the lid), never plans
    again, and the lid ends within 1 cm of where it was pushed; every success relation holds."""
    from tai_drake.improvise import ScenarioReplanner
    from tai_drake.success import check_success

    s, w, learned, plan, second = planned
    judge = ScenarioReplanner(s, w, learned, 5)
    lid, box = second.before.pose("lid").translation(), second.before.pose("box").translation()
    side = math.atan2(lid[1] - box[1], lid[0] - box[0])
    final = plan.steps[-1].state_after
    push = None
    for distance in (0.04, 0.05, 0.06):
        for direction in (side + math.pi / 2, side - math.pi / 2, side, side + math.pi):
            X = final.pose("lid")
            moved = final.with_object("lid", RigidTransform(X.rotation(), X.translation() + distance * np.array(
                [math.cos(direction), math.sin(direction), 0.0])))
            if push is None and judge.is_complete(moved):
                push = Disturbance("displace", second.t_start + 1.0, "lid", distance, direction, 0.0)
    assert push is not None, "no push of 4-6 cm keeps the intention: the premise of this test is gone"
    run = _closed_loop(planned, 5, push)
    assert [r.outcome for r in run.replans] == ["plan kept"] and run.replans[0].deviation.object == "lid"
    (pushed,) = run.execution.disturbances
    assert pushed.applied and abs(pushed.moved - push.distance) < 1e-6
    assert np.linalg.norm(run.execution.final_state.pose("lid").translation() - pushed.after.translation()) < 0.01
    relations = check_success(s, run.execution.final_state, plan.steps[0].state_before, world=w)
    assert all(relations.values()), relations


def test_closed_loop_options_are_checked_before_any_work(tmp_path):
    import subprocess
    import sys

    from conftest import ROOT, scenario_path

    run = subprocess.run([sys.executable, "-m", "tai_drake.run", str(scenario_path(TASK)), "--closed-loop",
                          "--no-simulate", "--out", str(tmp_path / "a")], capture_output=True, text=True, cwd=ROOT,
                         timeout=120)
    assert run.returncode == 2 and "--closed-loop: watches the execution; not with --no-simulate" in run.stderr
    assert "Traceback" not in run.stderr and not (tmp_path / "a").exists()
    ev = subprocess.run([sys.executable, "-m", "tai_drake.evaluate", str(scenario_path(TASK)), "--trials", "1",
                         "--closed-loop", "--out", str(tmp_path / "b")], capture_output=True, text=True, cwd=ROOT,
                        timeout=120)
    assert ev.returncode == 2 and "--closed-loop: only with --simulate" in ev.stderr
    both = subprocess.run([sys.executable, "-m", "tai_drake.run", str(scenario_path(TASK)), "--closed-loop",
                           "--open-loop", "--check"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert both.returncode == 2 and "not allowed with argument" in both.stderr
