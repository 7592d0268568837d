"""tai_drake: teach-and-improvise mobile manipulation on a PR2, built on Drake.

Layers (data flows down this list, never up):
``poses`` and ``state`` -> ``world`` (Drake plant, IK, collisions) -> ``demos`` -> ``learning``
-> ``planning`` -> ``execution`` -> ``visualization`` -> CLIs (``run``, ``evaluate``, ``demos``).
"""

__version__ = "0.1.0"
