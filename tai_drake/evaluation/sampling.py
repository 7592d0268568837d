"""Start states of evaluation trials: the scenario's ``sampling`` ranges, for the objects and the robot.

The objects are drawn by the simulated teacher's sampler (collision and support rejection, ``follow``);
the robot's base is then drawn from ``sampling.robot`` (absolute x, y, yaw intervals; a missing interval
keeps the initial state's value) and rejected while the PR2 in its nominal posture touches anything.
Every trial owns its generator ``default_rng([seed, index])``, so a trial's start state depends on
``(seed, index)`` only -- not on the order trials run in, the number of workers or the backend.
"""

from __future__ import annotations

import math

import numpy as np

from tai_drake.demos.teacher_scene import sample_start_state
from tai_drake.demos.teacher_settings import GenerationError
from tai_drake.scenario import Scenario
from tai_drake.state import BasePose, State
from tai_drake.world.planning_world import PlanningWorld

PLANNING_STREAM = 1  # the third entry of the planning seed's key: a stream apart from the start-state draw


def trial_rng(seed: int, index: int) -> np.random.Generator:
    """The generator trial ``index`` draws its start state from."""
    return np.random.default_rng([seed, index])


def planning_seed(seed: int, index: int) -> int:
    """The search seed of trial ``index``: derived like the start state, from its own stream."""
    return int(np.random.default_rng([seed, index, PLANNING_STREAM]).integers(2**31 - 1))


def _robot_free(world: PlanningWorld, state: State) -> bool:
    from tai_drake.world.kinematics import Kinematics

    world.set_state(state, robot_base=False)
    q = world.robot_q(state.base, state.torso)
    return not Kinematics(world).collision_reason(q)


def sample_trial_start(scenario: Scenario, world: PlanningWorld, rng: np.random.Generator) -> State:
    """A collision-free, supported start state with the robot placed from ``sampling.robot``."""
    objects = sample_start_state(scenario, world, rng)
    init = scenario.initial()
    r = scenario.sampling.robot
    attempts = scenario.sampling.max_attempts
    for _ in range(attempts):
        x = rng.uniform(*r.x) if r.x else init.base.x
        y = rng.uniform(*r.y) if r.y else init.base.y
        yaw = math.radians(rng.uniform(*r.yaw_deg)) if r.yaw_deg else init.base.yaw
        state = State(dict(objects.objects), BasePose(float(x), float(y), float(yaw)), init.torso)
        if _robot_free(world, state):
            return state
    raise GenerationError(f"{scenario.source}: sampling.robot: the robot collides in all {attempts} base poses "
                          "drawn from these ranges")


def draw_trial_start(scenario: Scenario, world: PlanningWorld, seed: int, index: int) -> State:
    """Trial ``index``'s start state (reproducible from ``seed`` and ``index`` alone)."""
    return sample_trial_start(scenario, world, trial_rng(seed, index))
