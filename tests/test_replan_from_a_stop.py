"""Re-planning from where a disturbed execution stopped, on Task 2's real Drake world: the robot stands
where its last step left it, not where a first plan starts, and the goal check must drive from there; an
object a person turned on its shelf is drawn straight out toward the robot, not along its own axes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform, RotationMatrix

from tai_drake.planning.drake_problem.carry_fallbacks import ways_out
from tai_drake.planning.plan import state_from_json
from tai_drake.state import BasePose

TASK = "task2_cabinet_cereal"

# Task 2 after the cereal was put beside the bowl and a person swung the door 32 deg back (closed-loop
# evaluation seed 2, trial 22): the robot stands at the table, its right arm still over the top.
_OBSERVED = {
    "objects": {
        "table": {"xyz": [0.85, 1.0, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        "cabinet": {"xyz": [1.1, -0.8, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        "cabinet_door": {"xyz": [0.85, -1.1, 0.02], "wxyz": [0.9114396166369647, 0.0, 0.0, 0.4114338649463154]},
        "cereal": {"xyz": [0.7866222619421603, 0.8392307969176458, 0.7205139753208459],
                   "wxyz": [0.6416228149872731, 0.0019559143149780033, 0.001493119866830539, 0.7670163676741607]},
        "bowl": {"xyz": [0.7599054352356451, 1.0382642166119358, 0.7187781413729858],
                 "wxyz": [0.15948690350717135, 0.0003394545302489755, -0.0007946189042088435, 0.9871996662079627]},
    },
    "base": [0.11514902173653367, 0.540302001453523, 0.6607481714624628],
    "torso": 0.1999999153536676,
}
_Q_ROBOT = [0.11514902173653367, 0.540302001453523, 0.6607481714624628, 0.1999999153536676, -4.24e-05, 8.89e-06,
            -1.0803184661989178, 0.4764474867720472, -1.6188629071051401, -1.8914200301251223, 2.7044186635997285,
            -1.2835790670379432, 1.4621109817681806, 0.045, 0.045, 1.199992381686873, 1.3500225770885255,
            0.8000014421584861, -2.2500050222422514, 6.5e-07, -1.0000003733383178, 5.6e-08, 0.0, 0.0]


@pytest.fixture(scope="module")
def stopped(scenarios, worlds, learned_models):
    from tai_drake.improvise import ScenarioReplanner

    s, w = scenarios[TASK], worlds[TASK]
    replanner = ScenarioReplanner(s, w, learned_models(TASK), 7)
    observed = state_from_json(_OBSERVED)
    return replanner, observed, np.array(_Q_ROBOT)


def test_a_drive_from_a_stop_at_the_table_starts_where_the_arm_can_fold(stopped):
    """Folded where it stands, the arm meets the table top, and a drive from there is refused: the drive
    starts 0.25 m behind, on the same heading, where the folded robot is free; a robot standing free starts
    where it is."""
    from tai_drake.planning.drake_problem.arm_posture import RETRACT_BASE_BACKOFF

    replanner, observed, q = stopped
    problem = replanner.problem(observed, q)
    w, start = problem.world, problem.ctx.start.base
    q_tucked = problem.ctx.q_tucked
    w.set_state(observed, robot_base=False)
    w.set_robot_positions(w.robot_q(start, float(q_tucked[w.torso_index]), template=q_tucked))
    assert w.robot_contacts(), "the folded arm no longer meets the table: the premise of this test is gone"
    from_here = problem.ctx.paths.plan(w, observed, start, problem.stands.drive_origin(observed, start, q_tucked),
                                       q_tucked)
    assert not from_here.feasible and "start in collision" in from_here.reason
    origin = problem.stands.drive_origin(observed, start, q_tucked)
    assert abs(np.hypot(origin.x - start.x, origin.y - start.y) - RETRACT_BASE_BACKOFF) < 1e-9
    assert abs(origin.yaw - start.yaw) < 1e-12
    ahead = np.array([np.cos(start.yaw), np.sin(start.yaw)]) @ [origin.x - start.x, origin.y - start.y]
    assert ahead < 0.0  # behind the robot, away from the table it faces
    w.set_robot_positions(w.robot_q(origin, float(q_tucked[w.torso_index]), template=q_tucked))
    assert not w.robot_contacts()
    free = problem.stands.drive_origin(observed, origin, q_tucked)
    assert (free.x, free.y, free.yaw) == (origin.x, origin.y, origin.yaw)


def test_a_door_swung_back_while_the_robot_stood_at_the_table_is_opened_again(stopped):
    """The re-plan from that stop opens the door again in a realised, complete plan that meets every
    success relation (the door 60 deg or more from the closed start)."""
    from tai_drake.success import check_success

    replanner, observed, q = stopped
    plan = replanner.plan(observed, q, 0)
    assert [st.action for st in plan.steps] == ["cabinet_door"], plan.stats
    assert plan.complete and all(st.payload is not None for st in plan.steps)
    final = plan.steps[-1].state_after
    relations = check_success(replanner.scenario, final, replanner.scenario.initial(), world=replanner.world)
    assert all(relations.values()), relations


# Task 2 with the door open and the cereal pushed 7 cm and turned 26 deg on its shelf while the robot let go
# of the door (evaluation seed 2, trial 42): the robot stands back from the door, the cereal's step to do again
_TURNED = {
    "objects": {
        "table": {"xyz": [0.85, 1.0, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        "cabinet": {"xyz": [1.1, -0.8, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        "cabinet_door": {"xyz": [0.85, -1.1, 0.02], "wxyz": [0.7593645378073195, 0.0, 0.0, 0.6506654276359518]},
        "cereal": {"xyz": [1.0472775047551663, -0.8802889868284953, 0.7487014868372324],
                   "wxyz": [0.5698805476454736, 0.0001769846338883125, -0.0007511083614297752, 0.8217271846105395]},
        "bowl": {"xyz": [0.8682905932905669, 0.7517383240377333, 0.7196397276719441],
                 "wxyz": [0.1621608020815931, 0.0012343705353161062, 0.001726566387867945, 0.9867620632990226]},
    },
    "base": [-0.18637059491973443, -1.8096585394553313, 1.48732451436151],
    "torso": 0.19999990742230198,
}
_TURNED_Q = [-0.18637059491973443, -1.8096585394553313, 1.48732451436151, 0.19999990742230198, 0.000378, -0.000106,
             -0.5841112066854958, 1.0988045788420562, -0.7522806725063781, -1.9551824835034735, 2.890528174039078,
             -0.8174183186931584, 0.49516903446853666, 0.045, 0.045, 1.2001883379404163, 1.3499501922532497,
             0.7999710165538539, -2.2500109807763278, -3.3e-06, -1.0000046817531127, -1.3e-07, 0.0, 0.0]
_TURNED_REDO = {"action": "cereal", "template": "table", "strategy": "direct",
                "goal_in_template": {"xyz": [-0.05399000420427591, -0.10809179804491187, 0.7196018715060498],
                                     "wxyz": [0.6500775975295429, 0.0, 0.0, 0.759867828763804]}}


def test_a_box_turned_on_its_shelf_is_drawn_straight_out_toward_the_robot(scenarios, worlds, learned_models,
                                                                          monkeypatch):
    """The cereal turned 26 deg: backed out along the gripper's approach it grazes the cabinet or swings the
    forearm into the door, and no strategy realises its step; drawn toward the robot's base it comes out,
    and the step is repaired (by a withdrawing carry)."""
    from tai_drake.improvise import ScenarioReplanner
    from tai_drake.planning.drake_problem import carry_fallbacks
    from tai_drake.planning.plan_repair import RepairStep, repair

    s, w = scenarios[TASK], worlds[TASK]
    replanner = ScenarioReplanner(s, w, learned_models(TASK), 0)
    observed, q = state_from_json(_TURNED), np.array(_TURNED_Q)
    redo = (RepairStep.from_dict(_TURNED_REDO),)
    out = repair(replanner.problem(observed, q, redo), redo)
    assert out.plan is not None, out.reason
    assert out.plan.steps[0].payload.carry in ("withdraw_then_carry", "withdraw_drive_place")
    with monkeypatch.context() as m:
        m.setattr(carry_fallbacks, "ways_out", lambda X, here: (None,))
        along = repair(replanner.problem(observed, q, redo), redo)
    assert along.plan is None and "cabinet" in along.reason, along.reason


# Task 2's plan of evaluation seed 2, trial 39: the door opened to a goal sampled beside the bowl, then the
# cereal put beside the bowl; a person moved the bowl 18 cm (and turned it 19 deg) while the cereal was
# carried, and the robot put the cereal back on its shelf (the loop's "undo") before planning again.
_T39_START = {
    "objects": {
        "table": {"xyz": [0.85, 1.0, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        "cabinet": {"xyz": [1.1, -0.8, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        "cabinet_door": {"xyz": [0.85, -1.1, 0.02], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        "cereal": {"xyz": [1.0248112450947857, -0.7067597636156775, 0.75],
                   "wxyz": [0.6714557441567829, 0.0, 0.0, 0.741044656980172]},
        "bowl": {"xyz": [0.7015566673137158, 1.1273189357376063, 0.72],
                 "wxyz": [0.45718847228905035, -0.0, -0.0, -0.8893698335372098]},
    },
    "base": [0.062170064820818216, 0.011452692993516311, -0.09944638747208369],
    "torso": 0.2,
}
_T39_DOOR_GOAL = {"xyz": [0.8485183184141197, -1.1022217081743606, 0.02],
                  "wxyz": [0.7627886512055451, 0.0, 0.0, 0.6466478744974155]}
_T39_CEREAL_GOAL = {"xyz": [0.7308202349728766, 0.9205622551910198, 0.719605350661639],
                    "wxyz": [0.6414652558027094, 0.0, 0.0, 0.7671520876579588]}
_T39_OBSERVED = {
    "objects": {
        "table": {"xyz": [0.85, 1.0, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        "cabinet": {"xyz": [1.1, -0.8, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        "cabinet_door": {"xyz": [0.8500000000000003, -1.1000000000000005, 0.020000000000000007],
                         "wxyz": [0.7598617121537977, 0.0, 0.0, 0.6500847470927917]},
        "cereal": {"xyz": [1.0238039166507857, -0.707037525875007, 0.750083964030809],
                   "wxyz": [0.671800420975801, -0.0013564731970778761, -0.0015585171688593522, 0.7407293199147962]},
        "bowl": {"xyz": [0.5175641271757498, 1.1333855738222904, 0.7208565501401604],
                 "wxyz": [0.6011808518361194, -0.0016854095530922488, -0.0007612238624385979, -0.7991108579655689]},
    },
    "base": [-0.1859741045695024, -1.8097470500657329, 1.4876258110953788],
    "torso": 0.19999999987383021,
}
_T39_Q = [-0.1859741045695024, -1.8097470500657329, 1.4876258110953788, 0.19999999987383021, 3.05e-07, 9.8e-08,
          -0.5841874810644724, 1.0986802752138076, -0.7522764753930544, -1.9551686480815689, 2.8905241752761466,
          -0.817423853051014, 0.4951782206775426, 0.045, 0.045, 1.200000008318862, 1.349999957895028,
          0.7999999868820141, -2.2499999839110587, -2.3e-09, -0.9999999967689457, 1.3e-10, 0.0, 0.0]


def test_a_door_opened_beside_a_bowl_stays_open_when_the_bowl_is_moved(scenarios, worlds, learned_models):
    """The door is still open where its step left it, so it is not done again: its goal is an angle about
    the hinge, and carried along with the moved bowl (the frame its goal was sampled in) it would leave the
    door's arc, where no reach gets it and the repair failed. The repair puts the cereal beside the bowl where
    the bowl now stands, and the plan meets every success relation."""
    from tai_drake.execution.monitoring import MonitorTolerances
    from tai_drake.improvise import ScenarioReplanner
    from tai_drake.planning.plan import PlanStep, pose_from_json
    from tai_drake.planning.plan_repair import repair, steps_to_redo
    from tai_drake.success import check_success

    s, w = scenarios[TASK], worlds[TASK]
    replanner = ScenarioReplanner(s, w, learned_models(TASK), 0)
    assert replanner.world_goals == {"cabinet_door"}
    start = state_from_json(_T39_START)
    door_goal, cereal_goal = pose_from_json(_T39_DOOR_GOAL), pose_from_json(_T39_CEREAL_GOAL)
    opened = start.with_object("cabinet_door", door_goal)
    steps = (PlanStep("cabinet_door", "bowl", door_goal, start, opened),
             PlanStep("cereal", "bowl", cereal_goal, opened, opened.with_object("cereal", cereal_goal)))
    observed, q, tol = state_from_json(_T39_OBSERVED), np.array(_T39_Q), MonitorTolerances()
    carried = steps_to_redo(steps, 1, observed, tol.position_m, tol.angle_deg)
    assert [(r.action, r.template) for r in carried] == [("cabinet_door", "bowl"), ("cereal", "bowl")]
    assert repair(replanner.problem(observed, q, carried), carried).plan is None  # the door's goal off its arc
    redo = steps_to_redo(steps, 1, observed, tol.position_m, tol.angle_deg, replanner.world_goals)
    assert [(r.action, r.template) for r in redo] == [("cereal", "bowl")]
    plan = replanner.plan(observed, q, 0, redo)
    assert plan.stats.get("repaired") == 1 and [st.action for st in plan.steps] == ["cereal"], plan.stats
    final = plan.steps[-1].state_after
    relations = check_success(s, final, s.initial(), world=w)
    assert all(relations.values()), relations
    # the cereal where its goal sits in the moved bowl's frame (to 1 mm), 18 cm from where it first went
    expected = observed.pose("bowl") @ start.pose("bowl").inverse() @ cereal_goal
    assert np.linalg.norm(final.pose("cereal").translation() - expected.translation()) < 1e-3
    assert np.linalg.norm(final.pose("cereal").translation() - cereal_goal.translation()) > 0.1


@settings(max_examples=80, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi), st.floats(0.3, 1.5), st.floats(-0.5, 0.5))
def test_the_way_out_toward_the_base_is_level_and_offered_only_when_it_differs(grasp_yaw, bearing, distance, pitch):
    """For a grasp at the origin with its approach at ``grasp_yaw`` (tilted by ``pitch``) and a base
    ``distance`` m away at ``bearing``: the first way is always the approach's (None); a second way is a
    level unit vector pointing at the base, offered exactly when it turns more than 10 deg (1e-9) from the
    reversed approach in the floor plane."""
    R = RotationMatrix.MakeZRotation(grasp_yaw) @ RotationMatrix.MakeYRotation(pitch)
    X = RigidTransform(R, [0.0, 0.0, 0.75])
    here = BasePose(distance * math.cos(bearing), distance * math.sin(bearing), 0.0)
    ways = ways_out(X, here)
    assert ways[0] is None
    back_yaw = grasp_yaw + math.pi
    turn = abs(math.remainder(bearing - back_yaw, 2 * math.pi))
    if abs(turn - math.radians(10.0)) < 1e-9:
        return
    assert (len(ways) == 2) == (turn > math.radians(10.0))
    if len(ways) == 2:
        v = ways[1]
        assert abs(np.linalg.norm(v) - 1.0) < 1e-12 and abs(v[2]) < 1e-12
        assert abs(math.remainder(math.atan2(v[1], v[0]) - bearing, 2 * math.pi)) < 1e-9
