"""The closed loop's eyes and reflexes without planning: the tracker-noise observation, the monitor's
verdicts against a plan step's expectation, and the safe stops (a step run backwards, a new plan moved onto
the execution's clock)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RotationMatrix

from tai_drake.execution import ExecutionPlan, GraspEvent, JointTrajectory
from tai_drake.execution.monitoring import (
    ExecutionMonitor,
    MonitorTolerances,
    Observer,
    StepWindow,
    plan_needs,
    pose_offset,
)
from tai_drake.execution.recovery import STOP_S, choose_recovery, continued, undo_plan

TASK = "task1_box_lid"


@pytest.fixture(scope="module")
def step(scenarios):
    """Task 1's start, and a step that carries the lid 30 cm along y from 2 s to 6 s of a 10 s window."""
    before = scenarios[TASK].initial()
    X = before.pose("lid")
    after = before.with_object("lid", RigidTransform(X.rotation(), X.translation() + [0.0, 0.30, 0.0]))
    X_GO = RigidTransform([0.0, 0.0, 0.05])
    return StepWindow(0, "lid", "r", 0.0, 10.0, 2.0, 6.0, X_GO, before, after)


def _tools_holding(step: StepWindow, X_WO: RigidTransform) -> dict[str, RigidTransform]:
    X_WG = X_WO @ step.X_GO.inverse()
    return {"r": X_WG, "l": RigidTransform()}


def test_tracker_noise_stays_well_inside_the_tolerances_and_follows_its_seed(scenarios, step):
    """500 observations of Task 1's start: position errors of a few mm (RMS under 8 mm, none over 2 cm),
    angles under 6 deg, fixed furniture untouched; the same seed gives the same observations."""
    s = scenarios[TASK]
    truth = step.before
    obs = Observer(s.movable_objects, np.random.default_rng(4))
    errors = np.array([[pose_offset(obs.observe(truth, 0.1 * i).pose(n), truth.pose(n)) for n in s.movable_objects]
                       for i in range(500)])
    assert np.sqrt(np.mean(errors[..., 0] ** 2)) < 0.008
    assert errors[..., 0].max() < 0.02 and errors[..., 1].max() < 6.0
    assert obs.observe(truth, 0.0).pose("table").IsExactlyEqualTo(truth.pose("table"))
    a = Observer(s.movable_objects, np.random.default_rng(9)).observe(truth, 1.0)
    b = Observer(s.movable_objects, np.random.default_rng(9)).observe(truth, 1.0)
    assert all(a.pose(n).IsExactlyEqualTo(b.pose(n)) for n in truth.names)


def test_an_undisturbed_step_never_deviates_under_tracker_noise(scenarios, step):
    """A whole step observed every 0.1 s through the noise (the lid in the hand while held, at its place
    after): not one false deviation in 100 observations."""
    s = scenarios[TASK]
    obs, mon = Observer(s.movable_objects, np.random.default_rng(1)), ExecutionMonitor([step], s.movable_objects)
    for t in np.arange(0.0, 10.0, 0.1):
        X_lid = step.after.pose("lid") if t >= step.t_release else step.before.pose("lid")
        truth = step.before.with_object("lid", X_lid)
        assert mon.check(obs.observe(truth, t), _tools_holding(step, X_lid), t) is None, t


def test_the_monitor_names_a_moved_object_a_lost_grasp_and_a_missed_place(scenarios, step):
    s = scenarios[TASK]
    mon = ExecutionMonitor([step], s.movable_objects)
    X = step.before.pose("small_box")
    moved = step.before.with_object("small_box", RigidTransform(X.rotation(), X.translation() + [0.07, 0.0, 0.0]))
    d = mon.check(moved, _tools_holding(step, step.before.pose("lid")), 1.0)
    assert (d.kind, d.object, d.step) == ("moved", "small_box", 0) and abs(d.offset_m - 0.07) < 1e-9
    assert d.summary() == "small_box moved 7 cm at t=1 s"
    # held from 2 s: the lid must sit at its grasp pose in the tool frame; 5 cm away it is lost
    X_tool = _tools_holding(step, step.before.pose("lid"))
    lost = step.before.with_object("lid", RigidTransform(step.before.pose("lid").translation() + [0.0, 0.0, -0.05]))
    assert mon.check(lost, X_tool, 2.2) is None  # inside the grasp's grace period
    d = mon.check(lost, X_tool, 3.0)
    assert (d.kind, d.object) == ("grasp_lost", "lid") and abs(d.offset_m - 0.05) < 1e-9
    # released at 6 s: after settling, 4 cm from the planned place is a missed place; before, nothing
    X_goal = step.after.pose("lid")
    off = step.before.with_object("lid", RigidTransform(X_goal.rotation(), X_goal.translation() + [0.04, 0.0, 0.0]))
    assert mon.check(off, X_tool, 6.2) is None
    d = mon.check(off, X_tool, 7.0)
    assert (d.kind, d.object) == ("place_missed", "lid") and abs(d.offset_m - 0.04) < 1e-9
    # turned 15 deg in place is moved, too (angle tolerance 12 deg)
    turned = step.before.with_object("small_box", RigidTransform(RotationMatrix.MakeZRotation(math.radians(15))
                                                                  @ X.rotation(), X.translation()))
    d = mon.check(turned, X_tool, 1.0)
    assert d.kind == "moved" and abs(d.angle_deg - 15.0) < 1e-6
    assert MonitorTolerances().period_s <= 0.2  # a deviation is seen within 0.2 s


def _line_plan(step: StepWindow, n: int = 11) -> ExecutionPlan:
    times = np.linspace(step.t_start, step.t_end, n)
    q = np.outer(times, np.ones(4))
    grasp = GraspEvent("lid", "r", step.t_grasp, step.t_release, step.X_GO)
    return ExecutionPlan(JointTrajectory(times, q), (grasp,), step.before, step.after)


def test_a_step_run_backwards_retraces_its_path_and_puts_the_held_object_down_at_its_grasp(step):
    """Undo at 5 s (holding since 2 s): a 0.3 s stop, then the knots back to the step's start at the planned
    pace; the lid stays in the hand until the reversed path reaches the grasp (3 s later) and is let go."""
    plan = _line_plan(step)
    q_now = np.full(4, 5.02)
    undo = undo_plan(plan, step, 5.0, q_now, "lid")
    traj = undo.trajectory
    assert traj.start_time == 5.0 and abs(traj.end_time - (5.0 + STOP_S + 5.0)) < 1e-12
    np.testing.assert_allclose(traj.q[0], q_now)
    np.testing.assert_allclose(traj.value(traj.end_time), plan.trajectory.value(step.t_start), atol=1e-12)
    for t in (1.0, 3.0, 4.0):  # the reversed path passes where the plan was at t
        np.testing.assert_allclose(traj.value(5.0 + STOP_S + (5.0 - t)), plan.trajectory.value(t), atol=1e-9)
    (g,) = undo.grasps
    assert (g.object, g.t_grasp) == ("lid", 5.0) and abs(g.t_release - (5.0 + STOP_S + 3.0)) < 1e-12
    assert undo.metadata["held_at_start"] == ["lid"]
    assert undo_plan(plan, step, 1.0, q_now, None).grasps == ()


def test_the_safe_stop_fits_what_the_robot_is_doing(scenarios, step):
    """Before the grasp: undo. Carrying, the moved object far from the place and the path clear: finish;
    near the place, or in the path: undo. Retreating: finish. A lost grasp: undo."""
    s = scenarios[TASK]
    mon = ExecutionMonitor([step], s.movable_objects)
    X = step.before.pose("small_box")

    def moved_by(dx, dy):
        return step.before.with_object("small_box", RigidTransform(X.rotation(), X.translation() + [dx, dy, 0.0]))

    far = moved_by(0.0, -0.10)  # away from the lid's place (30 cm along +y of the box)
    X_tool = _tools_holding(step, step.before.pose("lid"))

    def recovery(state, t, clear=True):
        d = mon.check(state, X_tool, t)
        return choose_recovery(d, step, state, lambda *_: clear).kind

    assert recovery(far, 1.0) == "undo"
    assert recovery(far, 4.0) == "finish"
    assert recovery(far, 4.0, clear=False) == "undo"
    near_goal = step.before.with_object("small_box", RigidTransform(X.rotation(),
                                                                    step.after.pose("lid").translation() - [0, 0, 0.15]))
    assert recovery(near_goal, 4.0) == "undo"
    placed = far.with_object("lid", step.after.pose("lid"))
    assert mon.check(placed, X_tool, 8.0).kind == "moved"
    assert recovery(placed, 8.0) == "finish"
    assert recovery(placed, 8.0, clear=False) == "hold"


def test_a_plan_needs_what_it_still_moves_and_what_it_still_places_beside(step):
    """The lid's step placed relative to the small box (its template): until the lid is let go at 6 s the
    plan needs the lid and the box it goes beside; once it is let go, neither (the intention judges where
    they ended); the big box, never named by the step, not at all."""
    from dataclasses import replace

    beside = [replace(step, template="small_box")]
    assert plan_needs(beside, "lid", 1.0) and plan_needs(beside, "small_box", 1.0)
    assert plan_needs(beside, "small_box", 5.9)
    assert not plan_needs(beside, "small_box", 6.1) and not plan_needs(beside, "lid", 6.1)
    assert not plan_needs(beside, "box", 1.0)
    own = [replace(step, template="lid")]  # the self template: the goal is relative to where the lid started
    assert plan_needs(own, "lid", 3.0) and not plan_needs(own, "small_box", 3.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(-3, 3), min_size=3, max_size=3), st.floats(-3.0, 3.0), st.floats(0.0, 50.0))
def test_a_new_plan_joins_the_robot_by_whole_turns_of_its_continuous_joints(turns, angle, t0):
    """The planner reads wrapped angles, the simulation does not: the new plan is turned by whole turns on
    the continuous joints only, to within pi of where the robot is, and moved onto the clock at ``t0``."""
    q_plan = np.array([0.1, angle, 0.3, angle, -angle])
    q_now = q_plan.copy()
    continuous = [1, 3, 4]
    q_now[continuous] += 2 * math.pi * np.array(turns) + 0.01
    plan = ExecutionPlan(JointTrajectory([0.0, 2.0], np.vstack([q_plan, q_plan + 0.2])),
                         (GraspEvent("lid", "r", 0.5, 1.5, RigidTransform()),), None)
    out = continued(plan, t0, q_now, continuous)
    assert abs(out.trajectory.start_time - t0) < 1e-9 and abs(out.grasps[0].t_grasp - (t0 + 0.5)) < 1e-9
    assert np.all(np.abs(out.trajectory.q[0] - q_now) < math.pi)
    np.testing.assert_allclose(out.trajectory.q[:, [0, 2]], plan.trajectory.q[:, [0, 2]])
    np.testing.assert_allclose(np.diff(out.trajectory.q, axis=0), np.diff(plan.trajectory.q, axis=0), atol=1e-9)
