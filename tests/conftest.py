"""Shared fixtures: real Drake worlds of the shipped scenarios, built once per test session."""

import os

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")  # an accidental download fails fast; Meshcat still works

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
TASKS = ("task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet")


def scenario_path(task: str) -> Path:
    return SCENARIOS / f"{task}.yaml"


@pytest.fixture(scope="session")
def scenarios():
    from tai_drake.scenario import load_scenario

    return {t: load_scenario(scenario_path(t)) for t in TASKS}


@pytest.fixture(scope="session")
def worlds(scenarios):
    from tai_drake.world.planning_world import PlanningWorld

    return {t: PlanningWorld(s) for t, s in scenarios.items()}


@pytest.fixture(scope="session")
def learned_models(scenarios, worlds):
    """Learned task + skills per task, learned once (or loaded from the content-keyed cache)."""

    from tai_drake.learning.pipeline import learn_or_load

    cache: dict = {}

    def get(task: str):
        if task not in cache:
            cache[task] = learn_or_load(scenarios[task], worlds[task])[0]
        return cache[task]

    return get


TASK1_DEMO = ROOT / "scenarios" / "demos" / "task1" / "task_000.json"


def task1_with_one_demo(directory: Path) -> Path:
    """Task 1's scenario copied into ``directory`` with its first demonstration only (fast to check)."""
    import shutil

    (directory / "demos" / "task1").mkdir(parents=True, exist_ok=True)
    shutil.copy(TASK1_DEMO, directory / "demos" / "task1")
    shutil.copy(scenario_path("task1_box_lid"), directory / "task1.yaml")
    return directory / "task1.yaml"


def one_step_plan(scenario):
    """A one-step plan of Task 1 from its initial state with a two-waypoint joint trajectory: enough for a
    plan file that loads and validates, not one worth executing."""
    import numpy as np

    from tai_drake.planning.motion_plan import StepMotion
    from tai_drake.planning.plan import Plan, PlanStep

    start = scenario.initial()
    motion = StepMotion("lid", "r", np.array([0.0, 1.0]), np.zeros((2, 24)), 0.25, 0.75, np.eye(4),
                        {"reach": (0, 1)}, np.zeros((2, 3)), np.zeros((2, 3)), {})
    return Plan((PlanStep("lid", "table", start.pose("lid"), start, start, motion),), 0.0, 0.5, 0.02, True, False)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items):
    """The evaluations and the episodes are slow too: the fast lane's ``-m "not slow"`` replaces addopts'
    ``-m 'not evaluation and not episode'`` and must still leave them out."""
    for item in items:
        if item.get_closest_marker("evaluation") or item.get_closest_marker("episode"):
            item.add_marker(pytest.mark.slow)
