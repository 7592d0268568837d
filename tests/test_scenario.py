"""Scenario files: the shipped ones load; each kind of bad input stops with a message naming file and field."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import SCENARIOS, TASKS, scenario_path

from tai_drake.scenario import ScenarioError, load_initial_state, load_scenario


@pytest.mark.parametrize("task", TASKS)
def test_shipped_scenarios_load(task):
    s = load_scenario(scenario_path(task))
    assert s.name == task
    assert set(s.movable_objects) <= set(s.object_names)
    state = s.initial()
    assert set(state.names) == set(s.object_names)
    assert all(r.object in s.object_names for r in s.success)
    assert s.planner.iterations > 0 and s.planner.action_cost > 0


def _write_variant(tmp_path, mutate, task="task1_box_lid"):
    raw = yaml.safe_load(scenario_path(task).read_text())
    mutate(raw)
    path = tmp_path / "bad.yaml"
    text = yaml.safe_dump(raw, sort_keys=False).replace("'.nan'", ".nan")
    # relative demo globs and model paths resolve against the file: keep the shipped location semantics
    path.write_text(text)
    return path


def _error(path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    return info.value


def test_unknown_field(tmp_path):
    p = _write_variant(tmp_path, lambda r: r["planner"].update(iteratons=10))
    e = _error(p)
    assert e.file == str(p) and e.field == "planner.iteratons" and "unknown field" in e.problem


def test_wrong_type(tmp_path):
    p = _write_variant(tmp_path, lambda r: r["planner"].update(iterations="many"))
    e = _error(p)
    assert e.field == "planner.iterations" and "integer" in e.problem


def test_a_re_plan_budget_below_one_iteration_is_refused(tmp_path):
    p = _write_variant(tmp_path, lambda r: r["planner"].update(replan_iterations=0))
    e = _error(p)
    assert e.file == str(p) and e.field == "planner.replan_iterations" and "at least 1" in e.problem
    p = _write_variant(tmp_path, lambda r: r["planner"].update(replan_iterations=None))
    assert load_scenario(p).planner.replan_iterations is None


def test_unknown_ik_solver(tmp_path):
    p = _write_variant(tmp_path, lambda r: r["planner"].update(ik="ikfast"))
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    e = ei.value
    assert e.file == str(p) and e.field == "planner.ik" and "'closed_form' or 'drake'" in e.problem


def test_negative_regrow_rounds(tmp_path):
    p = _write_variant(tmp_path, lambda r: r["planner"].update(regrow_rounds=-1))
    e = _error(p)
    assert e.file == str(p) and e.field == "planner.regrow_rounds" and "at least 0" in e.problem


def test_missing_section(tmp_path):
    p = _write_variant(tmp_path, lambda r: r.pop("success"))
    e = _error(p)
    assert e.field == "success" and "missing" in e.problem


def test_unknown_object_name(tmp_path):
    p = _write_variant(tmp_path, lambda r: r["success"][0].update(reference="crate"))
    e = _error(p)
    assert e.field == "success[0].reference" and "crate" in e.problem


def test_unknown_object_in_initial_state(tmp_path):
    p = _write_variant(tmp_path, lambda r: r["initial_state"]["objects"].update(mug={"xyz": [0, 0, 0]}))
    e = _error(p)
    assert e.field == "initial_state.objects.mug"


def test_unreadable_model_file(tmp_path):
    p = _write_variant(tmp_path, lambda r: r["objects"][1].update(model="package://tai_drake/models/objects/nope.sdf"))
    e = _error(p)
    assert e.field == "objects[1].model" and "not readable" in e.problem


def test_nan_in_pose(tmp_path):
    def mutate(r):
        r["initial_state"]["objects"]["box"]["xyz"] = [0.7, ".nan", 0.72]

    p = _write_variant(tmp_path, mutate)
    e = _error(p)
    assert e.field == "initial_state.objects.box.xyz[1]" and "finite" in e.problem


def test_bad_yaml_syntax(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("objects: [\n  {name: a\n")
    e = _error(p)
    assert e.file == str(p) and "line" in e.field and "YAML" in e.problem


def test_missing_file(tmp_path):
    e = _error(tmp_path / "absent.yaml")
    assert "not found" in e.problem


def test_initial_state_file_overrides_and_validates(tmp_path, scenarios):
    s = scenarios["task1_box_lid"]
    good = tmp_path / "start.yaml"
    good.write_text("robot: {base: [0.1, -0.1, 5.0], torso: 0.1}\nobjects:\n  small_box: {xyz: [0.6, -0.4, 0.72], rpy: [0, 0, 30]}\n")
    st = load_initial_state(good, s)
    assert np.allclose(st.pose("small_box").translation(), [0.6, -0.4, 0.72])
    assert st.base.yaw == pytest.approx(np.radians(5.0))
    assert np.allclose(st.pose("box").translation(), s.initial().pose("box").translation())  # omitted: kept
    bad = tmp_path / "bad_start.yaml"
    bad.write_text("objects:\n  small_box: {xyz: [0.6, -0.4]}\n")
    with pytest.raises(ScenarioError) as info:
        load_initial_state(bad, s)
    assert info.value.field == "initial_state.objects.small_box.xyz"
    fixed = tmp_path / "move_table.yaml"
    fixed.write_text("objects:\n  table: {xyz: [0, 0, 0]}\n")
    with pytest.raises(ScenarioError, match="fixed"):
        load_initial_state(fixed, s)
    torso = tmp_path / "torso.yaml"
    torso.write_text("robot: {base: [0, 0, 0], torso: 0.5}\n")
    with pytest.raises(ScenarioError) as info:
        load_initial_state(torso, s)
    assert info.value.field == "initial_state.robot.torso"


def test_cli_bad_input_exits_2_without_traceback(tmp_path):
    p = _write_variant(tmp_path, lambda r: r["planner"].update(iteratons=10))
    out = subprocess.run([sys.executable, "-m", "tai_drake.run", str(p)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "planner.iteratons" in out.stderr and "Traceback" not in out.stderr
    out = subprocess.run([sys.executable, "-m", "tai_drake.run", str(SCENARIOS / "missing.yaml")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "not found" in out.stderr and "Traceback" not in out.stderr


def test_unknown_symmetry(tmp_path):
    p = _write_variant(tmp_path, lambda r: r["objects"][1].update(symmetry="x"))
    e = _error(p)
    assert e.field == "objects[1].symmetry" and "'z'" in e.problem


def test_declared_symmetry_reaches_the_learner_and_its_cache_key():
    from tai_drake.learning.pipeline import learning_inputs

    s = load_scenario(scenario_path("task2_cabinet_cereal"))
    inputs = learning_inputs(s)
    assert inputs.symmetric == ("bowl",)
    undeclared = dataclasses.replace(inputs, symmetric=())
    assert undeclared.digest() != inputs.digest()  # a model learned without it is not reused


def test_planner_sub_sections_reach_the_search_and_the_problem(tmp_path):
    """``planner.search``, ``planner.goals`` and ``planner.motion`` are typed YAML sections: what a scenario sets
    reaches the configurations the planner runs with, and what it leaves unset keeps the planner's default."""
    from tai_drake.improvise import problem_config, search_config
    from tai_drake.planning.drake_problem import ProblemConfig
    from tai_drake.planning.search import SearchConfig

    def mutate(r):
        r["planner"]["search"] = {"tau0": 0.5, "repeat_actions": True}
        r["planner"]["goals"] = {"complete_fraction": 0.8}
        r["planner"]["motion"] = {"speed_fraction": 0.25, "release_dwell": 0.2, "strategies": ["stand", "direct"]}

    s = load_scenario(_write_variant(tmp_path, mutate))
    pc, sc, default = problem_config(s), search_config(s), ProblemConfig()
    assert (pc.speed_fraction, pc.release_dwell, pc.strategies) == (0.25, 0.2, ("stand", "direct"))
    assert pc.complete_fraction == 0.8 and pc.goals.goal_samples == s.planner.goal_samples == 30
    assert pc.goals.settle_range == default.goals.settle_range and pc.tracking == default.tracking
    assert (sc.tau0, sc.repeat_actions, sc.tau_decay) == (0.5, True, SearchConfig().tau_decay)
    assert (sc.max_depth, sc.retrieve_attempts) == (s.planner.max_depth, s.planner.retrieve_attempts)
    shipped = load_scenario(scenario_path("task1_box_lid"))  # sets none of them: the defaults, unchanged
    shipped_pc = problem_config(shipped)
    assert (shipped_pc.speed_fraction, shipped_pc.release_dwell) == (default.speed_fraction, default.release_dwell)
    assert shipped_pc.goals == default.goals and search_config(shipped).tau0 == SearchConfig().tau0


@pytest.mark.parametrize("section, values, field, message", [
    ("motion", {"speed_fraction": 1.5}, "planner.motion.speed_fraction", "must lie in (0, 1]"),
    ("motion", {"strategies": ["learned", "teleport"]}, "planner.motion.strategies", "must be distinct entries"),
    ("motion", {"strategies": []}, "planner.motion.strategies", "must be distinct entries"),
    ("goals", {"complete_fraction": 0.0}, "planner.goals.complete_fraction", "must lie in (0, 1]"),
    ("search", {"tau0": -1.0}, "planner.search.tau0", "must be positive"),
    ("search", {"tau_decay": -0.1}, "planner.search.tau_decay", "must be at least 0"),
    ("search", {"tua0": 1.0}, "planner.search", "tua0"),
])
def test_bad_planner_sub_section_values_name_their_field(tmp_path, section, values, field, message):
    p = _write_variant(tmp_path, lambda r: r["planner"].update({section: values}))
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    assert field in str(e.value) and message in str(e.value) and str(p) in str(e.value)


def test_the_strategies_a_scenario_may_name_are_the_planners():
    from tai_drake.planning.drake_problem import ProblemConfig
    from tai_drake.scenario.schema import REALISATION_STRATEGIES

    assert REALISATION_STRATEGIES == ProblemConfig().strategies


def test_learning_adaptation_section_reaches_the_adaptation_config(tmp_path):
    """``learning.adaptation`` is a typed YAML section: what a scenario sets reaches the ``AdaptationConfig``
    learning runs with, what it leaves unset keeps the learner's default."""
    from tai_drake.learning.adaptation import AdaptationConfig
    from tai_drake.learning.pipeline import adaptation_config

    def mutate(r):
        r["learning"] = {"adaptation": {"node_spacing": 0.2, "w_follow": 50, "fix_torso": False,
                                        "torso_nominal": 0.2, "k_grasps": 2, "solver": "ipopt"}}

    cfg, default = adaptation_config(load_scenario(_write_variant(tmp_path, mutate))), AdaptationConfig()
    assert (cfg.node_spacing, cfg.w_follow, cfg.fix_torso, cfg.torso_nominal, cfg.k_grasps, cfg.solver) == (
        0.2, 50.0, False, 0.2, 2, "ipopt")
    assert isinstance(cfg.w_follow, float)
    assert (cfg.w_base, cfg.rounds, cfg.deviate_position, cfg.max_turn) == (
        2.0, 3, 0.10, default.max_turn) == (default.w_base, default.rounds, default.deviate_position, default.max_turn)
    assert dataclasses.replace(cfg, node_spacing=0.15, w_follow=100.0, fix_torso=True, torso_nominal=0.28,
                               k_grasps=3, solver="scp") == default
    for task in TASKS:  # the shipped scenarios set none of them
        assert adaptation_config(load_scenario(scenario_path(task))) == default


@pytest.mark.parametrize("values, field, message", [
    ({"node_spacing": 0.0}, "learning.adaptation.node_spacing", "must be positive"),
    ({"node_spacing": "fast"}, "learning.adaptation.node_spacing", "expected a number"),
    ({"w_follow": -1.0}, "learning.adaptation.w_follow", "must be at least 0"),
    ({"footprint_margin": -0.01}, "learning.adaptation.footprint_margin", "must be at least 0"),
    ({"torso_nominal": 0.5}, "learning.adaptation.torso_nominal", "must lie in [0.0, 0.31] m"),
    ({"k_grasps": 0}, "learning.adaptation.k_grasps", "must be at least 1"),
    ({"rounds": -1}, "learning.adaptation.rounds", "must be at least 0"),
    ({"deviate_angle": 30.0}, "learning.adaptation.deviate_angle", "an angle in rad"),
    ({"solver": "cvx"}, "learning.adaptation.solver", "must be one of scp, snopt, ipopt"),
    ({"w_folow": 1.0}, "learning.adaptation.w_folow", "unknown field"),
])
def test_bad_learning_adaptation_values_name_their_field(tmp_path, values, field, message):
    p = _write_variant(tmp_path, lambda r: r.update(learning={"adaptation": values}))
    with pytest.raises(ScenarioError) as e:
        load_scenario(p)
    assert field in str(e.value) and message in str(e.value) and str(p) in str(e.value)
