"""``python -m tai_drake.run SCENARIO.yaml``: the main job.

Loads and validates the scenario, builds the Drake planning world and checks the start state
(robot and objects collision free, objects supported). Learning, planning and simulation stages
are added by their own modules as they land; the command line stays the same.
"""

from __future__ import annotations

import argparse
import sys

from tai_drake.scenario import ScenarioError, load_initial_state, load_scenario


def build_arg_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m tai_drake.run", description=__doc__.splitlines()[0])
    p.add_argument("scenario", help="scenario YAML file (see scenarios/)")
    p.add_argument("--initial-state", metavar="FILE.yaml", help="start state overriding the scenario's initial_state")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's planner.seed)")
    p.add_argument("--quiet", action="store_true")
    return p




def main(argv: list[str] | None = None) -> int:
    parser = build_arg_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse already printed its one-line message; bad usage is exit code 2
        return int(e.code or 0)
    try:
        scenario = load_scenario(args.scenario)
        from tai_drake.world.planning_world import PlanningWorld

        world = PlanningWorld(scenario)
        state = scenario.initial()
        if args.initial_state:
            state = load_initial_state(args.initial_state, scenario)
        world.set_state(state)
    except ScenarioError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    problems = [f"{c.a} touches {c.b} ({c.depth * 1000:.1f} mm)" for c in world.contacts()]
    problems += [f"{n} is not supported" for n in world.movable if not world.is_supported(n)]
    if not args.quiet:
        print(world.summary())
        print("start state: " + ("collision free, objects supported" if not problems else "; ".join(problems)))
    return 0 if not problems else 1


if __name__ == "__main__":
    sys.exit(main())
