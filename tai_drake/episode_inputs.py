"""What an episode starts from, checked before any planning: the start state, or a saved plan to execute
again. Shared by ``run`` (and its ``--check``) and the Python API (``tai_drake.task``)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from tai_drake.scenario import Scenario, ScenarioError
from tai_drake.state import State
from tai_drake.text_input import not_utf8

if TYPE_CHECKING:
    from tai_drake.planning.plan import Plan
    from tai_drake.world.planning_world import PlanningWorld


def check_start_state(world: PlanningWorld, state: State, source: str) -> None:
    """A start state the robot can begin from: no object penetrates another, every movable object rests on
    something, the robot is collision-free; else a ScenarioError naming ``source``."""
    from tai_drake.world.kinematics import Kinematics

    world.set_robot_positions(world.robot_q(state.base, state.torso))
    world.set_state(state)
    bad = [f"{c.a} touches {c.b} ({c.depth * 1000:.1f} mm)" for c in world.contacts()]
    bad += [f"{n} is not supported" for n in world.movable if not world.is_supported(n)]
    if Kinematics(world).collision_reason(world.robot_positions()):
        bad.append("the robot collides in its start pose")
    if bad:
        raise ScenarioError(source, "initial_state", "start state is not valid: " + "; ".join(bad))


def load_saved_plan(path: str | Path, scenario: Scenario, option: str = "--plan") -> Plan:
    """A plan file with its joint trajectories, for this scenario's objects, or a ScenarioError naming it
    (``option``: how the caller names the file's field when the file as a whole is at fault)."""
    import json

    from tai_drake.planning.motion_plan import StepMotion
    from tai_drake.planning.plan import Plan, PlanFormatError

    try:
        plan = Plan.load(path, payload_loader=StepMotion.from_dict)
    except FileNotFoundError:
        raise ScenarioError(path, option, "plan file not found") from None
    except PlanFormatError as e:
        raise ScenarioError(path, e.field, e.problem) from None
    except UnicodeDecodeError as e:
        raise ScenarioError(path, option, f"{not_utf8(e)}: not a plan file") from None
    except (OSError, ValueError, KeyError, TypeError, IndexError, RecursionError) as e:
        what = f"not JSON: {e.msg}, line {e.lineno}" if isinstance(e, json.JSONDecodeError) else (
            f"{type(e).__name__}: {e}")
        raise ScenarioError(path, option, f"not a readable plan file ({what})") from None
    if not plan.steps:
        raise ScenarioError(path, "steps", "the plan has no steps to execute")
    expected, got = set(scenario.initial().names), set(plan.steps[0].state_before.names)
    if got != expected:
        raise ScenarioError(path, "steps[0].state_before.objects",
                            f"objects {sorted(got)} are not the scenario's {sorted(expected)}")
    if any(s.payload is None for s in plan.steps):
        raise ScenarioError(path, "steps[].payload", "a step has no joint trajectory (a plan from the search "
                            "alone, before realisation, cannot be executed)")
    return plan
