"""Do the learned skills produce usable robot motions? Learn each scenario, then realise every demonstrated goal.

Run: ``python benchmarks/bench_skills.py [task1_box_lid ...] [--no-cache] [--limit N]``.

Per scenario: the adapted feasible share of every demonstration (from the learner's progress lines), then for
every action and every demonstration of it a ``PlanStep`` from the scenario's initial state (the actions that
come before it in the teacher's order applied at their first demonstrated goal: the lid is off before the
small box goes in, the doors are open before the cereal moves) to the demonstrated goal re-expressed relative
to its reference object, realised by ``DrakeTaskProblem.realize_step``. Prints the share realised, the failure
reasons and the generated phase durations vs the demonstrated ones.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tai_drake.demos.format import load_demonstration  # noqa: E402
from tai_drake.demos.segmentation import segment_demonstration  # noqa: E402
from tai_drake.learning.pipeline import learn_or_load, learn_task  # noqa: E402
from tai_drake.planning.drake_problem import DrakeTaskProblem  # noqa: E402
from tai_drake.planning.plan import PlanStep  # noqa: E402
from tai_drake.poses import to_rigid_transform  # noqa: E402
from tai_drake.scenario import load_scenario  # noqa: E402
from tai_drake.state import State  # noqa: E402
from tai_drake.world.planning_world import PlanningWorld  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("task1_box_lid", "task2_cabinet_cereal", "task3_door_cabinet")
# actions whose goals the teacher defines relative to another object (the rest are relative to themselves)
_ORDER_HINT = ("room_door", "cabinet_door", "lid", "small_box", "cereal")


def demonstrated_goal(action, state: State, reference: str) -> np.ndarray:
    """The demo's final object pose, re-expressed relative to ``reference`` as it is in ``state``."""
    obj = action.object
    after = action.state_after.pose(obj).GetAsMatrix4()
    if reference == obj:
        rel = np.linalg.inv(action.state_before.pose(obj).GetAsMatrix4()) @ after
    else:
        rel = np.linalg.inv(action.state_before.pose(reference).GetAsMatrix4()) @ after
    return state.pose(reference).GetAsMatrix4() @ rel


def segmented_actions(scenario) -> list:
    files = sorted(set(scenario.demonstration_files("task")) | set(scenario.demonstration_files("actions")))
    return [a for f in files for a in segment_demonstration(load_demonstration(f)[0]).actions]


def realise_all(scenario, learned, world, limit: int | None) -> dict:
    refs = {a.object: a.reference for a in scenario.teacher.actions}
    actions = segmented_actions(scenario)
    by_obj: dict[str, list] = {}
    for a in actions:
        by_obj.setdefault(a.object, []).append(a)
    order = [o for o in _ORDER_HINT if o in learned.skills]
    state = scenario.initial()
    out = {}
    for obj in order:
        demos = by_obj.get(obj, [])[:limit]
        ref = refs.get(obj, obj)
        ref = obj if ref == "self" else ref
        ok, reasons, durations = 0, Counter(), []
        for a in demos:
            goal = to_rigid_transform(demonstrated_goal(a, state, ref))
            step = PlanStep(obj, ref, goal, state, state.with_object(obj, goal))
            problem = DrakeTaskProblem(learned, world, scenario.initial())
            t0 = time.perf_counter()
            res = problem.realize_step(None, step)
            dt = time.perf_counter() - t0
            if res.feasible:
                ok += 1
                seg = res.payload.segments
                tm = res.payload.times
                durations.append({k: float(tm[e - 1] - tm[max(s - 1, 0)]) for k, (s, e) in seg.items()})
            else:
                reasons[re.sub(r"waypoint \d+/\d+", "waypoint", res.reason.split(" (")[0])] += 1
            print(f"  {obj:13s} demo {len(durations) + sum(reasons.values()) - 1}: "
                  f"{'ok' if res.feasible else res.reason} ({dt:.1f} s)", flush=True)
        out[obj] = {"realised": ok, "total": len(demos), "reasons": dict(reasons), "durations": durations}
        if demos:  # later actions start from the state after this one (first demonstrated goal)
            state = state.with_object(obj, to_rigid_transform(demonstrated_goal(demos[0], state, ref)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenarios", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--no-cache", action="store_true")
    ap.add_argument("--limit", type=int, default=None, help="demonstrations per action to realise")
    args = ap.parse_args()
    for name in args.scenarios:
        scenario = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
        world = PlanningWorld(scenario)
        lines: list[str] = []
        t0 = time.perf_counter()
        if args.no_cache:
            learned = learn_task(scenario, world, rng=np.random.default_rng(0), progress=lines.append)
        else:
            learned, _ = learn_or_load(scenario, world, progress=lines.append)
        print(f"== {name}: learned in {time.perf_counter() - t0:.1f} s")
        for line in lines:
            if line.startswith("adapted"):
                print("  " + line)
        for obj, skill in learned.skills.items():
            print(f"  skill {obj}: share {skill.feasible_share:.3f}, approach_base {np.round(skill.approach_base, 3)}, "
                  f"demo durations {[round(p.duration_, 2) for p in skill.motion.phases.values()]}")
        res = realise_all(scenario, learned, world, args.limit)
        for obj, r in res.items():
            d = r["durations"]
            mean = {k: round(float(np.mean([x[k] for x in d])), 2) for k in d[0]} if d else {}
            print(f"  {obj:13s} realised {r['realised']}/{r['total']}  reasons {r['reasons']}  durations {mean}")


if __name__ == "__main__":
    main()
