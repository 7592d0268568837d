"""What the command lines share: bad usage is one line on stderr and exit code 2, like every other bad input."""

from __future__ import annotations

import argparse
import sys


class ArgumentParser(argparse.ArgumentParser):
    """argparse with its usage errors on one line ("error: --seed: invalid int value: 'x' (see --help)")."""

    def error(self, message: str):
        print(f"error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def build_world(scenario):
    """The scenario's planning world, or a ScenarioError when Drake refuses its models and directives (a
    weld to a frame no model has, a malformed model file): the scenario is the input at fault."""
    from tai_drake.scenario import ScenarioError
    from tai_drake.world.planning_world import PlanningWorld

    try:
        return PlanningWorld(scenario)
    except RuntimeError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ScenarioError(scenario.source, "directives", f"Drake cannot build the world: {first}") from None
