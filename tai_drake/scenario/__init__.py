"""Scenario files: a typed schema loaded the Drake way, and the checks that turn bad input into one clear message.

A scenario YAML file describes one task: the robot and static scenery as Drake model directives, the task
objects, the start state, the ranges new start states are drawn from, where the demonstrations live, the
teacher's true intention (``success``, read only by evaluation and by the simulated teacher), and the
planner's and the learner's knobs. The schema is a tree of dataclasses loaded with
``pydrake.common.yaml.yaml_load_typed``; before that, the raw YAML is walked against the same dataclasses so an error can name the exact field.
"""

from tai_drake.scenario.error import ScenarioError
from tai_drake.scenario.model_urls import resolve_model_url
from tai_drake.scenario.reading import load_initial_state, load_scenario
from tai_drake.scenario.schema import (
    AdaptationSpec,
    DemonstrationsSpec,
    HingeSpec,
    InitialStateSpec,
    LearningSpec,
    ObjectSpec,
    PlannerSpec,
    PoseSpec,
    RangeSpec,
    RelationSpec,
    RobotStateSpec,
    SamplingSpec,
    Scenario,
    SimulationSpec,
    TeacherActionSpec,
    TeacherSpec,
    state_from_spec,
)
from tai_drake.scenario.validation import validate_initial_state, validate_robot_state, validate_scenario

__all__ = [
    "AdaptationSpec", "DemonstrationsSpec", "HingeSpec", "InitialStateSpec", "LearningSpec", "ObjectSpec", "PlannerSpec", "PoseSpec", "RangeSpec",
    "RelationSpec", "RobotStateSpec", "SamplingSpec", "Scenario", "ScenarioError", "SimulationSpec",
    "TeacherActionSpec", "TeacherSpec", "load_initial_state", "load_scenario", "resolve_model_url",
    "state_from_spec", "validate_initial_state", "validate_robot_state", "validate_scenario",
]
