"""What the command lines share: bad usage is one line on stderr and exit code 2, like every other bad input."""

from __future__ import annotations

import argparse
import math
import sys


class ArgumentParser(argparse.ArgumentParser):
    """argparse with its usage errors on one line ("error: --seed: invalid int value: 'x' (see --help)")."""

    def error(self, message: str):
        print(f"error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def fail(msg: str) -> int:
    """Report bad input on one line; the exit code for it."""
    print(f"error: {msg}", file=sys.stderr)
    return 2


def check_positive(value, option: str) -> None:
    """A numeric option, if given, is finite and > 0 (else a ScenarioError naming it)."""
    from tai_drake.scenario import ScenarioError

    if value is not None and (not math.isfinite(value) or value <= 0):
        raise ScenarioError("<command line>", option, f"must be positive, got {value}")


def check_seed(value, option: str = "--seed") -> None:
    """numpy's generators take seeds >= 0 only."""
    from tai_drake.scenario import ScenarioError

    if value is not None and value < 0:
        raise ScenarioError("<command line>", option, f"must be at least 0, got {value}")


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
