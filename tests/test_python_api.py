"""The Python API (``tai_drake.task``): Task 1 from the scenario file to a replay, with the shipped model."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, scenario_path

ITERATIONS = 40  # as the run CLI tests: enough for Task 1's two-step plan from its start state


@pytest.fixture(scope="module")
def task():
    import tai_drake as tai

    return tai.load_task(scenario_path("task1_box_lid"))


@pytest.fixture(scope="module")
def episode(task):
    return task.improvise(seed=0, iterations=ITERATIONS)


def test_import_is_cheap_and_the_api_loads_on_first_use():
    code = ("import sys, tai_drake as tai; a = 'pydrake' in sys.modules; f = tai.load_task; "
            "print(a, 'pydrake' in sys.modules, f.__module__, 'load_task' in dir(tai))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert out.stdout.split() == ["False", "True", "tai_drake.task", "True"], out.stderr
    import tai_drake

    with pytest.raises(AttributeError, match="no attribute 'lod_task'"):
        tai_drake.lod_task  # noqa: B018


def test_task_loads_the_scenario_world_and_shipped_model(task):
    assert task.name == "task1_box_lid" and task.model_cached
    assert sorted(task.learned.skills) == ["lid", "small_box"]
    assert set(task.timings) == {"world_s", "learn_s"}
    assert task.timings["world_s"] > 0.01 and task.timings["learn_s"] > 1e-4  # a Drake world, a model file read
    assert "task1_box_lid" in repr(task) and len(repr(task)) < 200


def test_improvise_plans_task1_like_the_cli(episode):
    from test_run_cli import REQUIRED

    plan = episode.plan
    assert plan.feasible and plan.complete and len(plan.steps) >= 1
    assert {s.action for s in plan.steps} == {"lid", "small_box"}
    assert episode.execution is None and episode.success_relations and all(episode.success_relations.values())
    doc = episode.to_dict()
    assert set(REQUIRED) <= set(doc) and doc["seed"] == 0 and doc["psi_final_simulated"] is None
    assert doc["psi_final_planned"] == pytest.approx(plan.psi_final) and doc["psi_final_planned"] > doc["psi_start"]
    assert [s["object"] for s in doc["steps"]] == [s.action for s in plan.steps]
    assert doc["html"] is None and doc["plan_file"] is None and doc["execution"] is None
    assert {"world_s", "learn_s", "plan_s"} <= set(doc["timings"])
    json.dumps(doc, allow_nan=True)  # JSON-ready as it is
    text = episode.summary()
    assert text.splitlines()[0] == "task1_box_lid (seed 0): complete plan"
    assert f"  {len(plan.steps)}. move {plan.steps[-1].action} relative to {plan.steps[-1].template}" in text
    assert "simulated final" not in text and "execution:" not in text
    assert repr(episode) == f"Episode('task1_box_lid', seed 0: complete plan of {len(plan.steps)} steps, not simulated)"


def test_the_same_seed_gives_the_same_plan(task, episode):
    from tai_drake.planning.plan import plans_close

    again = task.improvise(seed=0, iterations=ITERATIONS)
    assert plans_close(again.plan, episode.plan)


def test_start_states_are_the_evaluations(task):
    from tai_drake.evaluation.sampling import draw_trial_start

    s = task.start_state(trial=3)
    ref = draw_trial_start(task.scenario, task.world, task.scenario.planner.seed, 3)
    for name in task.scenario.movable_objects:
        assert np.allclose(s.pose(name).GetAsMatrix4(), ref.pose(name).GetAsMatrix4())
    assert not np.allclose(s.pose("box").translation(), task.start_state().pose("box").translation())
    other = task.start_state(trial=3, seed=1)
    assert not np.allclose(other.pose("box").translation(), s.pose("box").translation())


def test_save_and_replay_then_execute_the_saved_plan(task, episode, tmp_path):
    from tai_drake.visualization.replay import html_has_animation

    result_file = episode.save(tmp_path)
    html = episode.save_replay(tmp_path / "replay.html", demonstrations=True)
    assert html.stat().st_size > 100_000 and html_has_animation(html.read_text())  # the kinematic playback
    doc = json.loads(result_file.read_text())
    assert doc["plan_file"] == str(tmp_path / "plan.json") and doc["html"] is None  # saved before the replay
    from tai_drake.learning.pipeline import learning_inputs

    assert episode.to_dict()["html"] == str(html)
    assert episode.demonstrations_drawn == len(learning_inputs(task.scenario).task_files) >= 3
    again = task.execute_plan(tmp_path / "plan.json", simulate=False)
    assert again.replayed_plan == str(tmp_path / "plan.json") and again.outcome.search is None
    assert [(s.action, s.template) for s in again.plan.steps] == [(s.action, s.template) for s in episode.plan.steps]
    assert again.to_dict()["timings"]["plan_s"] == 0.0 and again.to_dict()["time_cap"] is None


def test_bad_input_raises_scenario_errors_naming_the_field(task, tmp_path):
    import tai_drake as tai
    from tai_drake.state import State

    cases = [
        (lambda: tai.load_task(tmp_path / "missing.yaml"), "missing.yaml: "),
        (lambda: task.improvise(seed=-1), "Task.improvise(): seed: must be an integer of at least 0, got -1"),
        (lambda: task.improvise(iterations=0), "Task.improvise(): iterations: must be positive, got 0"),
        (lambda: task.improvise(iterations=2.5), "Task.improvise(): iterations: must be an integer, got 2.5"),
        (lambda: task.improvise(time_budget=float("nan")), "Task.improvise(): time_budget: must be positive"),
        (lambda: task.improvise(start="initial"), "Task.improvise(): start: expected a State"),
        (lambda: task.improvise(start=State({"lid": task.start_state().pose("lid")})),
         "Task.improvise(): start: objects ['lid'] are not the scenario's"),
        (lambda: task.start_state(trial=-2), "Task.start_state(): trial: must be an integer of at least 0"),
        (lambda: task.execute_plan(tmp_path / "missing.json"), "missing.json: plan: plan file not found"),
    ]
    for call, message in cases:
        with pytest.raises(tai.ScenarioError) as e:
            call()
        assert message in str(e.value), (message, str(e.value))
    from pydrake.math import RigidTransform

    inside_walls = task.start_state().with_object("small_box", RigidTransform([0.72, 0.08, 0.72]))
    with pytest.raises(tai.ScenarioError, match="Task.improvise\\(\\): initial_state: start state is not valid"):
        task.improvise(start=inside_walls)


@pytest.mark.slow
def test_simulate_executes_the_plan_and_the_replay_records_it(episode, tmp_path):
    """The notebook's five lines: improvise, simulate, save the replay (about 40 s of simulation)."""
    import tai_drake as tai
    from tai_drake.visualization.replay import html_has_animation

    execution = episode.simulate()
    assert execution is not None and execution.succeeded, execution.summary()
    assert episode.simulate() is execution  # simulated once
    with pytest.raises(tai.ScenarioError, match="Episode.simulate\\(\\): disturb: must be an integer of at least 0"):
        episode.simulate(disturb=-1)
    assert all(episode.success_relations.values()), episode.success_relations
    doc = episode.to_dict()
    assert doc["execution"]["succeeded"] and doc["psi_final_simulated"] > doc["psi_start"]
    assert "simulate_s" in doc["timings"] and "  execution: ok" in episode.summary()
    html = episode.save_replay(tmp_path / "replay.html")
    assert html_has_animation(html.read_text())
    assert repr(episode).endswith("executed ok)")
