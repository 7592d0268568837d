"""Learning a task from a scenario's demonstrations, with a content-keyed model cache.

demonstration files -> segmentation -> (final states, action examples) -> task model (Psi, templates)
segmented actions -> adaptation to the PR2 (graph optimisation) -> motion models per action (skills)

The cache key is a hash of every demonstration file's bytes (and the learner's format version), so a model
is relearned exactly when a demonstration changes (or the scenario's world, or its ``learning`` section).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import importlib.util
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed
from pydrake.multibody.parsing import ModelDirectives

from tai_drake.demos.format import DemonstrationError, load_demonstration
from tai_drake.demos.segmentation import SegmentationError, segment_demonstration
from tai_drake.learning.adaptation import AdaptationConfig, adapt_action
from tai_drake.learning.articulation import Articulation
from tai_drake.learning.grasps import grasp_candidates
from tai_drake.learning.learned import ActionSkill, LearnedTask, base_in_object
from tai_drake.learning.motion import ActionMotionModel
from tai_drake.learning.task_model import TaskModel
from tai_drake.model_paths import cache_dir
from tai_drake.scenario import Scenario, ScenarioError, resolve_model_url
from tai_drake.world.planning_world import PlanningWorld

# 2: the code is fingerprinted without docstrings; 3: every module the learner imports, and the scenario's world
LEARNER_VERSION = "tai_drake.learner/3"

Progress = Callable[[str], None]


LEARNING_SEED = 0  # every model is learned with this seed: the cache key (the digest) does not hold one


def import_closure(roots: tuple[str, ...]) -> tuple[Path, ...]:
    """The files of every ``tai_drake`` module the ``roots`` import, directly or not, anywhere in their code
    (function-level imports too): what the learner's result can depend on, found from the import graph."""
    seen: dict[str, Path] = {}
    todo = list(roots)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            continue
        seen[name] = Path(spec.origin)
        for node in ast.walk(ast.parse(seen[name].read_text())):
            if isinstance(node, ast.Import):
                todo += [a.name for a in node.names if a.name.startswith("tai_drake")]
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("tai_drake"):
                todo.append(node.module)
                for a in node.names:  # ``from tai_drake.world import pr2``: a module of a package
                    sub = f"{node.module}.{a.name}"
                    if importlib.util.find_spec(node.module).submodule_search_locations is not None and \
                            importlib.util.find_spec(sub) is not None:
                        todo.append(sub)
    return tuple(seen[n] for n in sorted(seen))


def code_fingerprint(path: Path) -> bytes:
    """The module's syntax tree without docstrings: what the learner computes, not how it is explained, so
    editing a comment or a docstring keeps the cached and shipped models valid."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body
                and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree).encode()


@functools.cache
def _learner_fingerprints() -> tuple[bytes, ...]:
    """Once per process: parsing the learner's modules takes ~0.3 s, and its code cannot change meanwhile."""
    return tuple(code_fingerprint(path) for path in import_closure(("tai_drake.learning.pipeline",)))


@dataclass(frozen=True)
class LearningInputs:
    """The files a model is learned from; its digest names the cached model."""
    task_files: tuple[Path, ...]
    action_files: tuple[Path, ...]
    symmetric: tuple[str, ...] = ()  # objects symmetric about their z axis (the scenario says so)
    world: str = ""  # what the scenario says of the world the robot learns in (``world_key``)
    adaptation: str = ""  # the scenario's set ``learning.adaptation`` values (``adaptation_key``); "" when none

    def digest(self) -> str:
        h = hashlib.sha256(LEARNER_VERSION.encode())
        for fingerprint in _learner_fingerprints():  # a change to the learner's code invalidates models too
            h.update(fingerprint)
        for group in (self.task_files, self.action_files):
            h.update(b"|group|")
            for f in group:
                h.update(f.name.encode())
                h.update(f.read_bytes())
        if self.symmetric:
            h.update(b"|symmetric|" + ",".join(self.symmetric).encode())
        h.update(b"|world|" + self.world.encode())
        if self.adaptation:  # only when set: a scenario that sets nothing keeps its model's name
            h.update(b"|adaptation|" + self.adaptation.encode())
        return h.hexdigest()[:16]


def learning_inputs(scenario: Scenario) -> LearningInputs:
    """The scenario's demonstration files, checked to exist (a missing glob names its field)."""
    task = tuple(scenario.demonstration_files("task"))
    actions = tuple(scenario.demonstration_files("actions"))
    if not task:
        raise ScenarioError(scenario.source, "demonstrations.task",
                            f"no demonstration files match {scenario.demonstrations.task}")
    if not actions:
        raise ScenarioError(scenario.source, "demonstrations.actions",
                            f"no demonstration files match {scenario.demonstrations.actions}")
    return LearningInputs(task, actions, tuple(sorted(o.name for o in scenario.objects if o.symmetry == "z")),
                          world_key(scenario), adaptation_key(scenario))


def _adaptation_values(scenario: Scenario) -> dict:
    """The ``learning.adaptation`` values the scenario sets (null: the learner's default)."""
    return {k: v for k, v in dataclasses.asdict(scenario.learning.adaptation).items() if v is not None}


def adaptation_key(scenario: Scenario) -> str:
    """The set ``learning.adaptation`` values as sorted JSON, "" when none is set."""
    values = _adaptation_values(scenario)
    return json.dumps(values, sort_keys=True) if values else ""


def adaptation_config(scenario: Scenario) -> AdaptationConfig:
    """The adaptation's configuration: its defaults with the scenario's ``learning.adaptation`` values."""
    return dataclasses.replace(AdaptationConfig(), **_adaptation_values(scenario))


def world_key(scenario: Scenario) -> str:
    """The scenario's world as the learner meets it, as text: the model directives, the task objects (names,
    model files, fixed, hinge, symmetry) with the bytes of every model file they load, the initial state (it
    completes action demonstrations recorded without some objects) and the arm that learns. Moving furniture
    or renaming an object makes another model."""
    files = [d.add_model.file for d in scenario.directives if d.add_model is not None]
    files += [o.model for o in scenario.objects]
    models = {}
    for url in files:
        try:
            path = resolve_model_url(url, scenario.directory)
            models[url] = hashlib.sha256(path.read_bytes()).hexdigest()
        except (OSError, FileNotFoundError):
            models[url] = "missing"  # the world's own loading reports it, naming the field
    doc = {"directives": yaml_dump_typed(ModelDirectives(directives=scenario.directives)),
           "objects": [dataclasses.asdict(o) for o in scenario.objects],
           "initial_state": dataclasses.asdict(scenario.initial_state),
           "arm": scenario.planner.arm, "models": models}
    return json.dumps(doc, sort_keys=True, default=str)


def _segment_files(files, progress: Progress | None, scenario: Scenario):
    out = []
    for f in files:
        try:
            demo, _report = load_demonstration(f)
        except DemonstrationError as e:
            where = ": ".join(x for x in (f"frame {e.frame}" if e.frame is not None else "", e.field) if x)
            raise ScenarioError(f, where, e.problem) from None
        unknown = [n for n in demo.object_names if n not in scenario.object_names]
        if unknown:
            raise ScenarioError(f, "objects", f"{', '.join(unknown)} not among the objects of scenario "
                                f"{scenario.name!r} ({', '.join(scenario.object_names)})")
        try:
            out.append(segment_demonstration(demo))
        except SegmentationError as e:
            raise ScenarioError(f, "", f"cannot be segmented into actions ({e})") from None
        if progress:
            progress(f"segmented {f.name}: {len(out[-1].actions)} actions")
    return out


def check_demonstrations(scenario: Scenario) -> int:
    """Read, validate and segment every demonstration file the scenario names, as learning would, without
    learning; returns how many there are. Raises ScenarioError naming the first bad file."""
    inputs = learning_inputs(scenario)
    files = dict.fromkeys(inputs.task_files + inputs.action_files)
    _segment_files(list(files), None, scenario)
    return len(files)


def learn_task(scenario: Scenario, world: PlanningWorld, *, rng: np.random.Generator,
               progress: Progress | None = None) -> LearnedTask:
    """Learn Psi, templates and the action skills from the scenario's demonstrations."""
    t0 = time.perf_counter()
    inputs = learning_inputs(scenario)
    task_demos = _segment_files(inputs.task_files, progress, scenario)
    action_demos = task_demos if inputs.action_files == inputs.task_files else _segment_files(
        inputs.action_files, progress, scenario)
    examples = [a for d in action_demos for a in d.actions]
    task = TaskModel(symmetric=inputs.symmetric).fit([d.final_state for d in task_demos], examples,
                           initial_states=[d.initial_state for d in task_demos], rng=rng)
    t_task = time.perf_counter() - t0
    skills: dict[str, ActionSkill] = {}
    adaptation_report: dict[str, dict] = {}
    config = adaptation_config(scenario)
    for obj in task.actions:
        demos = [a for a in examples if a.object == obj]
        if not demos:
            continue
        adapted = []
        candidates = grasp_candidates(world, obj)
        chosen = None  # every demonstration of an action shares the robot grasp its first one chose
        for k, a in enumerate(demos, 1):
            if progress:
                progress(f"adapting the demonstrations of {obj} to the PR2 ({k} of {len(demos)})")
            res = adapt_action(world, a, config=config, candidates=candidates if chosen is None else [chosen])
            if chosen is None:
                chosen = min(candidates, key=lambda c: float(np.abs(c.X_OG.GetAsMatrix4() - res.X_OG).max())
                             if hasattr(c.X_OG, "GetAsMatrix4") else float(np.abs(np.asarray(c.X_OG) - res.X_OG).max()))
            adapted.append(res)
            if progress:
                progress(f"adapted {obj}: {res.feasible_share:.0%} of nodes feasible ({res.solve_time:.1f} s)")
        if progress:
            progress(f"fitting the motion models of {obj} (GMM per phase)")
        starts = np.stack([a.state_before.pose(obj).GetAsMatrix4() for a in demos])
        goals = np.stack([a.state_after.pose(obj).GetAsMatrix4() for a in demos])
        articulated = Articulation.fit([a.phases["manipulate"].object for a in demos])
        if progress and articulated is not None:
            progress(f"{obj} turns about a learned axis (fixed-point residual {1e3 * articulated.residual:.1f} mm)")
        motion = ActionMotionModel().fit([r.phases for r in adapted], starts, goals, adapted[0].X_OG, rng=rng,
                                         articulation=articulated)
        approach = np.mean([base_in_object(r.phases["reach"].base[0], s) for r, s in zip(adapted, starts,
                                                                                           strict=True)], axis=0)
        share = float(np.mean([r.feasible_share for r in adapted]))
        torso = float(np.median([r.torso for r in adapted]))
        skills[obj] = ActionSkill(obj, motion, approach, share, len(demos), torso)
        adaptation_report[obj] = {"demonstrations": len(demos), "feasible_share": share,
                                  "shares": [float(r.feasible_share) for r in adapted],
                                  "solve_time_s": float(sum(r.solve_time for r in adapted))}
    report = {"task_demonstrations": len(task_demos), "action_demonstrations": len(examples),
              "time_task_model_s": t_task, "time_total_s": time.perf_counter() - t0,
              "adaptation": adaptation_report, "digest": inputs.digest()}
    return LearnedTask(task, skills, report)


def shipped_models_dir(scenario: Scenario) -> Path:
    """Learned models that ship beside the scenarios (``scenarios/models/``), used like cache entries."""
    return scenario.directory / "models"


def model_file_name(scenario: Scenario) -> str:
    """The file a scenario's model is kept in, in the user cache and among the shipped models:
    ``<scenario>-<digest of its learning inputs>.json``."""
    return f"{scenario.name}-{learning_inputs(scenario).digest()}.json"


def _shipped_models(scenario: Scenario) -> list[Path]:
    """The shipped models of ``scenario``, whatever their digests."""
    return sorted(shipped_models_dir(scenario).glob(f"{scenario.name}-*.json"))


def learn_or_load(scenario: Scenario, world: PlanningWorld, *, progress: Progress | None = None,
                  cache: bool = True) -> tuple[LearnedTask, bool]:
    """The learned task for a scenario, from the cache when the demonstrations are unchanged.

    Looked up by the digest of the demonstration files and of the learner's code: first in the user cache,
    then among the models shipped in ``scenarios/models/``; a digest that matches neither is relearned.
    Learning always draws from ``default_rng(LEARNING_SEED)``, as the shipped models were learned: the digest
    names the model, so it must not depend on which run (or which planning seed) happened to learn it first.
    """
    name = model_file_name(scenario)
    path = cache_dir() / name
    if cache:
        for candidate in (path, shipped_models_dir(scenario) / name):
            if candidate.is_file():
                try:
                    return LearnedTask.load(candidate), True
                except (ValueError, KeyError, OSError):
                    pass  # a stale or corrupt entry is relearned, never trusted
    learned = learn_task(scenario, world, rng=np.random.default_rng(LEARNING_SEED), progress=progress)
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        learned.save(path)
    return learned, False


def ship(paths: list[str], log: Callable[[str], None] = print) -> list[Path]:
    """Relearn each scenario from scratch and write its model among the shipped ones
    (``scenarios/models/<name>-<digest>.json``), replacing that scenario's stale ones."""
    from tai_drake.scenario import load_scenario

    written = []
    for p in paths:
        scenario = load_scenario(p)
        t = time.perf_counter()
        learned = learn_task(scenario, PlanningWorld(scenario), rng=np.random.default_rng(LEARNING_SEED))
        out = shipped_models_dir(scenario) / model_file_name(scenario)
        learned.save(out)
        for stale in _shipped_models(scenario):
            if stale != out:
                stale.unlink()
        shares = {k: [round(x, 3) for x in v["shares"]] for k, v in learned.report["adaptation"].items()}
        log(f"{scenario.name}: learned in {time.perf_counter() - t:.1f} s -> {out} (shares {shares})")
        written.append(out)
    return written


def rekey(paths: list[str], log: Callable[[str], None] = print) -> list[Path]:
    """Keep each scenario's shipped model as it is, named (and recording) the learner's current digest.

    For a change to the learner's modules shown to leave what it computes unchanged (relearn before and
    after the change on one machine; the two agree apart from timings): relearning here instead could move
    the adaptation's last bits (a nonconvex program, SNOPT and the BLAS differ from machine to machine) and
    with them every plan. A scenario without exactly one shipped model is refused."""
    from tai_drake.scenario import load_scenario

    written = []
    for p in paths:
        scenario = load_scenario(p)
        found = _shipped_models(scenario)
        if len(found) != 1:
            raise ScenarioError(scenario.source, "", f"{len(found)} shipped models of {scenario.name} in "
                                f"{shipped_models_dir(scenario)}; re-keying needs exactly one (relearn instead)")
        out = shipped_models_dir(scenario) / model_file_name(scenario)
        learned = LearnedTask.load(found[0])
        learned.report["digest"] = learning_inputs(scenario).digest()
        learned.save(out)
        if found[0] != out:
            found[0].unlink()
        log(f"{scenario.name}: {found[0].name} -> {out.name} (content kept)")
        written.append(out)
    return written


def main(argv: list[str] | None = None) -> int:
    """``python -m tai_drake.learning.pipeline SCENARIO.yaml ...``: regenerate the shipped models."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m tai_drake.learning.pipeline",
                                 description="Relearn scenarios from their demonstrations and ship the models "
                                             "(scenarios/models/).")
    ap.add_argument("scenarios", nargs="+", help="scenario YAML files")
    ap.add_argument("--rekey", action="store_true",
                    help="do not relearn: keep each shipped model, named for the learner's current digest (for "
                         "a code change shown not to change what the learner computes)")
    args = ap.parse_args(argv)
    try:
        (rekey if args.rekey else ship)(args.scenarios)
    except ScenarioError as e:
        print(f"error: {e}", flush=True)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
