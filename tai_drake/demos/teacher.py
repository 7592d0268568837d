"""The simulated human teacher: demonstrations as a markerless tracking pipeline would record them.

A person (not the robot) walks to each object, reaches with a minimum-jerk hand profile, grasps it with a
*human* hand pose (palm down over a handle, palm on the side of a box, wrapped round a door handle), moves
it (lift, carry with a small arc in height, lower; a door along its hinge arc), releases, retracts and moves
on. The intention has real ambiguity: a goal mode is drawn at random per action and jittered, start states
and action orders vary. Poses are then corrupted like a real tracker's (white and low-frequency noise,
short dropouts). The generator also returns its ground truth (phase times) for tests only; the segmenter
never sees it.

Hand frame (documented in ``scenarios/demos/README.md``): origin at the palm centre, +z out of the palm
(toward what is grasped), +x along the fingers. Torso frame: at chest height, upright, +x = facing direction.
Every random choice comes from the ``numpy.random.Generator`` passed in.

This module puts demonstrations together and writes them; the parts: ``teacher_settings`` (the settings),
``teacher_scene`` (what the person knows of the scene, start states and goals), ``human_grasp`` (hand poses
on objects), ``human_motion`` (the motion of one action) and ``tracker_noise`` (the tracker's noise).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from tai_drake.demos.format import HAND, TORSO, Demonstration, write_demonstration, write_json_atomic
from tai_drake.demos.human_motion import Timeline, demonstrate_action, draw_person, start_torso
from tai_drake.demos.teacher_scene import sample_goal, sample_start_state, scene_knowledge
from tai_drake.demos.teacher_settings import DEFAULT_SETTINGS, GenerationError, TeacherSettings
from tai_drake.demos.tracker_noise import observe
from tai_drake.scenario import Scenario, TeacherActionSpec
from tai_drake.state import State
from tai_drake.success import check_relations


@dataclass(frozen=True)
class ActionTruth:
    """When one demonstrated action's phases begin and end (s): reach, manipulate = [grasp, release], release."""

    object: str
    reach_start: float
    grasp: float
    release: float
    retreat_end: float
    mode: int = 0  # which of the teacher's goal modes was drawn

    def to_dict(self) -> dict:
        return {"object": self.object, "reach_start": round(self.reach_start, 6), "grasp": round(self.grasp, 6),
                "release": round(self.release, 6), "retreat_end": round(self.retreat_end, 6), "mode": self.mode}


@dataclass(frozen=True, eq=False)
class GeneratedDemo:
    """A demonstration, the frames written as null (tracker dropouts), and the generator's ground truth."""

    demonstration: Demonstration
    dropped: dict[str, np.ndarray]
    truth: tuple[ActionTruth, ...]
    start_state: State
    final_state: State
    clean_hand: np.ndarray  # (F, 4, 4) noise-free hand poses (tests: hinge circle)
    kind: str = "task"

    def truth_dict(self) -> dict:
        names = self.start_state.names
        return {"kind": self.kind, "actions": [a.to_dict() for a in self.truth],
                "start_state": {n: _pose_list(self.start_state.pose(n)) for n in names},
                "final_state": {n: _pose_list(self.final_state.pose(n)) for n in names}}


def _pose_list(X: RigidTransform) -> list[float]:
    p, q = X.translation(), RotationMatrix(X.rotation()).ToQuaternion()
    return [round(float(v), 6) for v in (*p, q.w(), q.x(), q.y(), q.z())]


def _apply_offscreen(scenario: Scenario, world, state: State, actions: Sequence[TeacherActionSpec],
                     rng: np.random.Generator, s: TeacherSettings) -> State:
    """Actions done before recording starts (an action demonstration needs its predecessors' effects)."""
    for a in actions:
        X, _ = sample_goal(scenario, world, state, a, rng, s)
        state = state.with_object(a.object, X)
    return state


def generate_demonstration(scenario: Scenario, rng: np.random.Generator, *, world=None, kind: str = "task",
                           action: str | None = None, settings: TeacherSettings = DEFAULT_SETTINGS,
                           source: str = "simulated teacher") -> GeneratedDemo:
    """One demonstration: the whole task (``kind="task"``) or one action (``kind="action"``, ``action`` = object).

    Redraws until the final state satisfies the scenario's success relations (the ones on the demonstrated
    objects for an action demonstration).
    """
    from tai_drake.world.planning_world import PlanningWorld

    world = world or PlanningWorld(scenario)
    teacher = scenario.teacher
    by_name = {a.object: a for a in teacher.actions}
    if not by_name:
        raise GenerationError(f"{scenario.source}: the scenario has no teacher.actions")
    if kind == "action" and action not in by_name:
        raise GenerationError(f"{scenario.source}: no teacher action on {action!r} (actions: {', '.join(by_name)})")
    if kind not in ("task", "action"):
        raise GenerationError(f"unknown demonstration kind {kind!r}")
    scene = scene_knowledge(world, scenario)
    for _attempt in range(settings.max_demo_attempts):
        orders = teacher.orders or [[a.object for a in teacher.actions]]
        order = list(orders[int(rng.integers(len(orders)))])
        start = sample_start_state(scenario, world, rng)
        state = start
        if kind == "action":
            k = order.index(action) if action in order else 0
            state = _apply_offscreen(scenario, world, state, [by_name[o] for o in order[:k]], rng, settings)
            start = state
            order = [action]
        person = draw_person(rng, settings)
        torso0 = start_torso(scenario, rng, person.height)
        current = {n: state.pose(n).GetAsMatrix4() for n in state.names}
        current[TORSO] = torso0
        current[HAND] = torso0 @ person.X_rest
        first = dict(current)
        tl = Timeline(dict(current))
        tl.add(rng.uniform(0.6, 1.2))
        truth = []
        for name in order:
            spec = by_name[name]
            X_goal, mode = sample_goal(scenario, world, state, spec, rng, settings)
            times = demonstrate_action(tl, scenario, scene, state, spec, X_goal, person, rng, settings)
            truth.append(ActionTruth(name, *times, mode=mode))
            state = state.with_object(name, X_goal)
            tl.add(rng.uniform(0.5, 1.1))
        relations = scenario.success if kind == "task" else [r for r in scenario.success if r.object in order]
        ok = check_relations(relations, state, start, scene.bounds)
        if not all(ok.values()):
            continue
        times, streams = tl.sample(first, settings.frame_rate)
        demo, dropped = observe(scenario, times, streams, rng, settings, source)
        return GeneratedDemo(demo, dropped, tuple(truth), start, state, streams[HAND].copy(), kind)
    raise GenerationError(f"{scenario.source}: the teacher's final states keep failing the success relations "
                          f"({', '.join(k for k, v in ok.items() if not v)}); check teacher.actions against success")


# ------------------------------------------------------------------------------ sets of files


def demo_file_names(scenario: Scenario, kind: str | None, count: int) -> list[tuple[str, str, str | None, int]]:
    """(file stem, kind, action, stream id) of every file a ``generate`` call writes, in order."""
    kinds = [kind] if kind else (["task", "actions"] if scenario.teacher.separate_actions else ["task"])
    out = []
    for k in kinds:
        if k == "task":
            out += [(f"task_{i:03d}", "task", None, 0) for i in range(count)]
        elif k == "actions":
            for j, a in enumerate(scenario.teacher.actions):
                out += [(f"action_{a.object}_{i:03d}", "action", a.object, j + 1) for i in range(count)]
        else:
            raise GenerationError(f"unknown --kind {k!r} (task or actions)")
    return out


def generate_set(scenario: Scenario, out_dir: str | Path, *, count: int, seed: int, kind: str | None = None,
                 settings: TeacherSettings = DEFAULT_SETTINGS, world=None,
                 only: Sequence[str] | None = None) -> list[Path]:
    """Generate and write demonstrations (and ``truth/<stem>.truth.json`` sidecars); returns the files written.

    Demo ``i`` of stream ``j`` (0 = task, 1 + k = action k) uses ``default_rng([seed, j, i])``, so any one
    file can be regenerated on its own.
    """
    if count < 1:
        raise GenerationError("--count must be at least 1")
    if kind == "actions" and not scenario.teacher.separate_actions:
        raise GenerationError(f"{scenario.source}: teacher.separate_actions is false; only task demonstrations")
    from tai_drake.world.planning_world import PlanningWorld

    world = world or PlanningWorld(scenario)
    out_dir = Path(out_dir)
    written = []
    for stem, k, action, stream in demo_file_names(scenario, kind, count):
        if only is not None and stem not in only:
            continue
        i = int(stem.rsplit("_", 1)[1])
        rng = np.random.default_rng([seed, stream, i])
        gen = generate_demonstration(scenario, rng, world=world, kind=k, action=action, settings=settings,
                                     source=f"simulated teacher seed {seed} stream {stream} index {i}")
        path = out_dir / f"{stem}.json"
        write_demonstration(path, gen.demonstration, gen.dropped)
        write_json_atomic(out_dir / "truth" / f"{stem}.truth.json", gen.truth_dict())
        written.append(path)
    return written


