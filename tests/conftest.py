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
    import numpy as np

    from tai_drake.learning.pipeline import learn_or_load

    cache: dict = {}

    def get(task: str):
        if task not in cache:
            cache[task] = learn_or_load(scenarios[task], worlds[task], rng=np.random.default_rng(0))[0]
        return cache[task]

    return get
