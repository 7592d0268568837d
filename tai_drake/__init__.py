"""tai_drake: teach-and-improvise mobile manipulation on a PR2, built on Drake.

Layers (data flows down this list, never up):
``poses`` and ``state`` -> ``world`` (Drake plant, IK, collisions) -> ``demos`` -> ``learning``
-> ``planning`` -> ``execution`` -> ``visualization`` -> CLIs (``run``, ``evaluate``, ``demos``) and the
Python API (``tai_drake.task``: ``load_task``, ``Task``, ``Episode``).

The API's names are importable from here (``tai_drake.load_task``) but loaded on first use, so
``import tai_drake`` stays cheap and does not import Drake.
"""

__version__ = "0.1.0"

_API = {"load_task": "tai_drake.task", "Task": "tai_drake.task", "Episode": "tai_drake.task",
        "show_progress": "tai_drake.task", "ScenarioError": "tai_drake.scenario"}
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        import importlib

        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'tai_drake' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_API))
