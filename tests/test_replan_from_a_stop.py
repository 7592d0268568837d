"""Re-planning from where a disturbed execution stopped, on Task 2's real Drake world: the robot stands
where its last step left it, not where a first plan starts, and the goal check must drive from there."""

from __future__ import annotations

import numpy as np
import pytest

from tai_drake.planning.plan import state_from_json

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
