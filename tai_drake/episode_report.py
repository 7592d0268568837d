"""One episode's record: the result document (``run``'s result.json, the API's ``to_dict``), its summary as
the CLI prints it, and the HTML replay. The CLI and the Python API both build their output here.

``save_replay`` is the one place the episode's record calls into ``tai_drake.visualization``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from tai_drake.improvise import Outcome
    from tai_drake.learning.learned import LearnedTask
    from tai_drake.planning.plan import Plan
    from tai_drake.scenario import Scenario
    from tai_drake.world.planning_world import PlanningWorld


def search_line(planner, iterations: int, time_budget: float | None) -> str:
    """The line that starts the search: its budgets (``planner`` is the scenario's planner section)."""
    return (f"searching ({iterations} iterations, up to {planner.retrieve_attempts_max} retrieval attempts"
            + ("" if time_budget is None else f", capped at {time_budget:g} s") + ")")


def iteration_line(iteration: int, iterations: int, planner, best: float) -> str:
    return f"  iteration {iteration} (of up to {iterations * (1 + planner.regrow_rounds)}), best value {best:.3f}"


def simulated_line(t: float, t_end: float) -> str:
    return f"  simulated {t:.1f} of {t_end:.1f} s"


def plan_lines(plan: Plan, problem) -> list[str]:
    """The plan as the progress lines announce it: its size and intention match, then one line per step."""
    kind = "complete" if plan.complete else "partial" if plan.partial else "no improvement"
    match = problem.intention_match
    return [f"plan: {len(plan.steps)} steps, intention match {match(plan.psi_start):.2f} -> "
            f"{match(plan.psi_final):.2f} of the demonstrations' ({kind})",
            *(f"  {i}. move {s.action} relative to {s.template}" for i, s in enumerate(plan.steps, 1))]


def _execution_doc(execution) -> dict[str, Any] | None:
    if execution is None:
        return None
    return {"succeeded": bool(execution.succeeded), "diverged": bool(execution.diverged),
            "reason": execution.failure,
            "unplanned_contacts": [f"{c.robot_body} - {c.other}" for c in execution.contacts],
            "object_errors": {k: {"position_m": e.position, "angle_deg": e.angle_deg}
                              for k, e in execution.object_errors.items()},
            "knocked_over": list(execution.knocked_over), "wall_time_s": execution.wall_time,
            **execution.disturbance_record()}


def _pose_doc(X) -> dict[str, list[float]]:
    return {"xyz": X.translation().round(4).tolist(),
            "rpy_deg": np.degrees(X.rotation().ToRollPitchYaw().vector()).round(2).tolist()}


def _step_doc(s) -> dict[str, Any]:
    """The goal in the world and in the frame of the reference object where the step starts (the object's
    own start pose when it moves relative to itself): the offset a person reads from the plan."""
    return {"object": s.action, "reference": s.template, "goal_pose": _pose_doc(s.goal_pose),
            "goal_in_reference": _pose_doc(s.state_before.pose(s.template).inverse() @ s.goal_pose)}


def _intention_doc(problem, plan: Plan, psi_simulated: float | None) -> dict[str, Any]:
    match = problem.intention_match
    return {"start": match(plan.psi_start), "planned": match(plan.psi_final),
            "simulated": None if psi_simulated is None else match(psi_simulated),
            "complete_from": problem.config.complete_fraction,
            "reference_psi": problem.learned.task.reference_score()}


def result_document(scenario: Scenario, world: PlanningWorld, outcome: Outcome, *, seed: int,
                    time_budget: float | None, timings: dict[str, float], model_cached: bool,
                    plan_file: str | None = None, replayed_plan: str | None = None, html: str | None = None,
                    html_demonstrations: int = 0) -> dict[str, Any]:
    """The episode as plain JSON-ready data (the keys the README's result.json reference lists)."""
    plan, execution = outcome.plan, outcome.execution
    psi_sim = None if execution is None else outcome.problem.score(execution.final_state)
    return {
        "scenario": scenario.name,
        "scenario_file": str(scenario.source),
        "seed": seed,
        "feasible": bool(plan.feasible),
        "complete": bool(plan.complete),
        "partial": bool(plan.partial),
        "steps": [_step_doc(s) for s in plan.steps],
        "psi_start": plan.psi_start,
        "psi_final_planned": plan.psi_final,
        "psi_final_simulated": psi_sim,
        "intention_match": _intention_doc(outcome.problem, plan, psi_sim),
        "success_relations": outcome.success_relations,
        "execution": _execution_doc(execution),
        "closed_loop": None if outcome.closed_loop is None else outcome.closed_loop.record(),
        "search": plan.stats,
        "time_cap": None if time_budget is None or outcome.search is None else {
            "seconds": time_budget, "cut": outcome.time_cap_cut},
        "queries": outcome.queries(world),
        "profile": outcome.profile(world),
        "timings": timings,
        "model_cached": model_cached,
        "plan_file": plan_file,
        "replayed_plan": replayed_plan,  # the saved plan executed instead of a search (--plan), else None
        "html": html,
        "html_demonstrations": html_demonstrations,
    }


def plan_title(plan: Plan) -> str:
    """The plan in one line, for the replay's title."""
    kind = "complete plan" if plan.complete else "partial plan" if plan.partial else "no plan"
    return f"{kind}, " + (" then ".join(f"{s.action} to {s.template}" for s in plan.steps) or "no steps")


def save_replay(meshcat, scenario: Scenario, world: PlanningWorld, learned: LearnedTask, outcome: Outcome,
                path: str | Path, *, demonstrations: bool = False,
                progress: Callable[[str], None] | None = None) -> tuple[Path, int]:
    """The episode's self-contained HTML replay: the simulated execution Meshcat recorded or, without one, a
    kinematic playback of the plan; the plan's goals and paths drawn over it and, if asked, the task
    demonstrations, with a legend of the drawings. Returns the file written and how many demonstrations
    were drawn."""
    from tai_drake.visualization.plan_drawing import (
        DEMO_LEGEND,
        PLAN_LEGEND,
        draw_demonstrations,
        draw_plan,
        kinematic_playback,
        write_replay,
    )

    if outcome.execution is None:
        kinematic_playback(scenario, outcome.plan, meshcat, start=outcome.problem.initial_state,
                           q_start=outcome.problem.q_start)
    draw_plan(meshcat, world, outcome.plan, learned)
    drawn = 0
    if demonstrations:
        from tai_drake.demos.format import load_demonstration
        from tai_drake.learning.pipeline import learning_inputs

        files = learning_inputs(scenario).task_files
        drawn = draw_demonstrations(meshcat, {f.stem: load_demonstration(f)[0] for f in files})
    legend = PLAN_LEGEND + DEMO_LEGEND if demonstrations else PLAN_LEGEND
    if outcome.closed_loop is not None and outcome.execution is not None:
        from tai_drake.visualization.loop_drawing import LOOP_LEGEND, draw_closed_loop

        if draw_closed_loop(meshcat, world, outcome.closed_loop):
            legend += LOOP_LEGEND
    title = f"{scenario.name}: {plan_title(outcome.plan)}"
    return write_replay(meshcat, Path(path), legend, title=title, progress=progress), drawn


def summary_text(doc: dict) -> str:
    """The run's result document as the CLI prints it: plan steps, Psi, relations, timings."""
    lines = [f"{doc['scenario']} (seed {doc['seed']}): "
             + ("complete plan" if doc["complete"] else "partial plan" if doc["partial"] else "no plan")]
    for i, s in enumerate(doc["steps"], 1):
        offset = s["goal_in_reference"]
        xyz = ", ".join(f"{v:+.2f}" for v in offset["xyz"])
        where = (f"by ({xyz}) m from where it starts" if s["reference"] == s["object"]
                 else f"to ({xyz}) m in {s['reference']}'s frame")
        lines.append(f"  {i}. move {s['object']} relative to {s['reference']}: {where}, "
                     f"turned {offset['rpy_deg'][2]:+.0f} deg")
    sim = doc["psi_final_simulated"]
    cap = doc.get("time_cap")
    if cap and cap["cut"]:
        lines.append(f"  the {cap['seconds']:g} s time cap cut the {' and '.join(cap['cut'])}: "
                     "the plan is the best found by then")
    match = doc["intention_match"]
    lines.append(f"  intention match {match['planned']:.2f} of the demonstrations' (complete from "
                 f"{match['complete_from']:.2f}; start {match['start']:.2f}"
                 + (f", simulated {match['simulated']:.2f}" if match["simulated"] is not None else "") + ")")
    lines.append(f"  Psi start {doc['psi_start']:.3f}, planned final {doc['psi_final_planned']:.3f}"
                 + (f", simulated final {sim:.3f}" if sim is not None else ""))
    if doc["execution"] is not None:
        e = doc["execution"]
        lines.append("  execution: " + ("ok" if e["succeeded"] else f"failed ({e['reason']})"))
        loop = doc.get("closed_loop")
        if e["disturbances"]:
            lines.append(f"  disturbed ({'closed' if loop else 'open'} loop): "
                         + "; ".join(d["summary"] for d in e["disturbances"])
                         + (f"; grasps closed on nothing: {', '.join(e['missed_grasps'])}" if e["missed_grasps"] else ""))
        if loop:
            lines.append(f"  closed loop: {loop['summary']}")
    rel = doc["success_relations"]
    if rel:
        lines.append("  success relations: " + ", ".join(f"{k} {'yes' if v else 'no'}" for k, v in rel.items()))
    lines.append("  timings: " + ", ".join(f"{k[:-2]} {v:.1f} s" for k, v in doc["timings"].items()))
    stages = doc.get("profile", {}).get("stages", {})
    if stages:
        lines.append("  planning: " + ", ".join(f"{k} {v['s']:.1f} s ({v['n']})" for k, v in stages.items()))
    if doc["html"]:
        lines.append(f"  replay: {doc['html']}")
    return "\n".join(lines)
