"""The anytime tree search on a kinematics-free point world (no Drake plant, no learned model).

Objects are points (poses that only translate), Psi is a hand-written intention ("A near target 1, B on top
of A"), goals are a few fixed clustered offsets relative to a template object, and feasibility is a fake
oracle. Optima are checked against brute-force enumeration of the same discrete options.
"""

from __future__ import annotations

import ast
import dataclasses
import itertools
import json
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.math import RigidTransform

from tai_drake.planning.plan import Plan, PlanStep, plans_close
from tai_drake.planning.problem import FeasibilityVerdict, GoalOption, StepRealization, TaskProblem
from tai_drake.planning.search import NodeKind, SearchConfig, TreeSearch, solve
from tai_drake.planning.time_cap import TimeCap
from tai_drake.state import BasePose, State

COST = 0.01
SIGMA = 0.1
ON_TOP = np.array([0.0, 0.0, 0.1])


def near(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.exp(-np.sum((a - b) ** 2) / (2 * SIGMA**2)))


def positions(state: State) -> dict[str, np.ndarray]:
    return {n: X.translation() for n, X in state.objects.items()}


Offsets = dict[tuple[str, str], list[tuple[tuple[float, float, float], float]]]
GoalOracle = Callable[[str, str, dict], "str | None"]
StepOracle = Callable[[PlanStep], "str | None"]


@dataclass(frozen=True)
class FakeTrajectory:
    """Stands in for a joint trajectory: a payload with to_dict()/from_dict()."""

    action: str
    template: str
    knots: tuple[float, ...]

    def to_dict(self) -> dict:
        return {"action": self.action, "template": self.template, "knots": list(self.knots)}

    @staticmethod
    def from_dict(d: dict) -> FakeTrajectory:
        return FakeTrajectory(d["action"], d["template"], tuple(d["knots"]))


@dataclass
class PointWorld:
    """A TaskProblem whose objects are points; records every oracle call to check laziness and caching."""

    start: dict[str, tuple[float, float, float]]
    movable: tuple[str, ...]
    template_map: dict[str, tuple[str, ...]]
    offsets: Offsets
    psi: Callable[[dict[str, np.ndarray]], float]
    goal_oracle: GoalOracle | None = None
    step_oracle: StepOracle | None = None
    jitter: float = 0.0
    action_cost: float = COST
    noop: str = "noop"
    complete_threshold: float = 0.95
    check_calls: Counter = field(default_factory=Counter)
    realize_calls: Counter = field(default_factory=Counter)
    _keep: list = field(default_factory=list)  # keeps id()-keyed objects alive

    def __post_init__(self):
        objects = {n: RigidTransform(np.asarray(p, float)) for n, p in self.start.items()}
        self.initial_state = State(objects, BasePose(0.5, -0.2, 0.3), 0.1)

    def actions(self, state):
        return self.movable

    def templates(self, action):
        return self.template_map[action]

    def sample_goals(self, state, action, template, rng):
        P = positions(state)
        out = []
        for offset, prob in self.offsets[(action, template)]:
            p = P[template] + np.asarray(offset)
            if self.jitter:
                p = p + rng.normal(0.0, self.jitter, 3)
            X = RigidTransform(p)
            out.append(GoalOption(state.with_object(action, X), prob, X))
        return out

    def refine_goal(self, parent_state, action, template, option):
        return option  # sampled goals are final (see LazyPointWorld)

    def is_complete(self, state) -> bool:
        return self.score(state) >= self.complete_threshold

    def score(self, state):
        return self.psi(positions(state))

    def check_goal(self, parent_state, action, template, child_state):
        self.check_calls[id(child_state)] += 1
        self._keep.append(child_state)
        reason = self.goal_oracle(action, template, positions(child_state)) if self.goal_oracle else None
        return FeasibilityVerdict(reason is None, reason or "", {"ik_calls": 2})

    def realize_step(self, context, step):
        self.realize_calls[(id(step.state_after), id(context))] += 1
        self._keep.append((step.state_after, context))
        reason = self.step_oracle(step) if self.step_oracle else None
        if reason is not None:
            return StepRealization(False, reason)
        traj = FakeTrajectory(step.action, step.template, tuple(step.goal_pose.translation()))
        return StepRealization(True, "", traj, end_context=("ended", step.action, step.template))


def brute_force(world: PointWorld, depth: int) -> tuple[float, float, tuple]:
    """(objective, psi, steps) of the best sequence of at most ``depth`` feasible moves (oracles applied)."""
    rng = np.random.default_rng(0)  # unused: jitter is 0 in the worlds enumerated here
    best = (world.score(world.initial_state), world.score(world.initial_state), ())

    def rec(state: State, steps: tuple, d: int):
        nonlocal best
        if d == depth:
            return
        for a in world.actions(state):
            for t in world.templates(a):
                for opt in world.sample_goals(state, a, t, rng):
                    P = positions(opt.state)
                    if world.goal_oracle and world.goal_oracle(a, t, P):
                        continue
                    step = PlanStep(a, t, opt.goal_pose, state, opt.state)
                    if world.step_oracle and world.step_oracle(step):
                        continue
                    psi = world.score(opt.state)
                    obj = psi - world.action_cost * (len(steps) + 1)
                    if obj > best[0] + 1e-12:
                        best = (obj, psi, (*steps, (a, t)))
                    rec(opt.state, (*steps, (a, t)), d + 1)

    rec(world.initial_state, (), 0)
    return best


# ---------------------------------------------------------------------- worlds


def stack_world(**kw) -> PointWorld:
    """Put A on target T1, then B on top of A; the two terms weigh 1/2 each (optimum Psi = 1)."""
    base = dict(
        start={"A": (1.0, 1.0, 0.0), "B": (2.0, -1.0, 0.0), "T1": (0.0, 0.0, 0.0), "T2": (0.0, 1.5, 0.0)},
        movable=("A", "B"),
        template_map={"A": ("T1", "T2", "A"), "B": ("A", "T1", "B")},
        offsets={
            ("A", "T1"): [((0.0, 0.0, 0.0), 0.6), ((0.25, 0.0, 0.0), 0.4)],
            ("A", "T2"): [((0.0, 0.0, 0.0), 0.5), ((0.0, 0.3, 0.0), 0.5)],
            ("A", "A"): [((0.2, 0.0, 0.0), 1.0)],
            ("B", "A"): [((0.0, 0.0, 0.1), 0.7), ((0.15, 0.0, 0.0), 0.3)],
            ("B", "T1"): [((0.0, 0.2, 0.0), 1.0)],
            ("B", "B"): [((0.0, 0.2, 0.0), 1.0)],
        },
        psi=lambda P: 0.5 * near(P["A"], P["T1"]) + 0.5 * near(P["B"], P["A"] + ON_TOP),
    )
    return PointWorld(**(base | kw))


def reach_world(**kw) -> PointWorld:
    """Only A near T1 matters; two self-shifts of -0.5 reach T1 exactly too (a costlier detour); B is useless."""
    base = dict(
        start={"A": (1.0, 0.0, 0.0), "B": (0.0, 2.0, 0.0), "T1": (0.0, 0.0, 0.0)},
        movable=("A", "B"),
        template_map={"A": ("T1", "A"), "B": ("T1", "B")},
        offsets={
            ("A", "T1"): [((0.0, 0.0, 0.0), 1.0)],
            ("A", "A"): [((-0.5, 0.0, 0.0), 0.5), ((0.0, 0.3, 0.0), 0.5)],
            ("B", "T1"): [((0.5, 0.5, 0.0), 1.0)],
            ("B", "B"): [((0.0, -0.4, 0.0), 1.0)],
        },
        psi=lambda P: near(P["A"], P["T1"]),
    )
    return PointWorld(**(base | kw))


def two_targets_world(**kw) -> PointWorld:
    """A at T1 is worth 1, A at T2 is worth 0.9."""
    base = dict(
        start={"A": (1.0, 1.0, 0.0), "T1": (0.0, 0.0, 0.0), "T2": (2.0, 0.0, 0.0)},
        movable=("A",),
        template_map={"A": ("T1", "T2", "A")},
        offsets={
            ("A", "T1"): [((0.0, 0.0, 0.0), 0.8), ((0.0, 0.3, 0.0), 0.2)],
            ("A", "T2"): [((0.0, 0.0, 0.0), 0.8), ((0.0, 0.3, 0.0), 0.2)],
            ("A", "A"): [((0.0, 0.5, 0.0), 1.0)],
        },
        psi=lambda P: max(near(P["A"], P["T1"]), 0.9 * near(P["A"], P["T2"])),
    )
    return PointWorld(**(base | kw))


def run(world: PointWorld, seed: int = 0, iterations: int = 400, max_depth: int = 3, repeat_actions: bool = True):
    """The exact-semantics tests let an object move twice in a row (brute force enumerates that too)."""
    return solve(
        world,
        iterations=iterations,
        rng=np.random.default_rng(seed),
        config=SearchConfig(max_depth=max_depth, repeat_actions=repeat_actions),
    )


# ---------------------------------------------------------------------- tests


def test_point_world_offers_what_the_search_consumes():
    """Every member of the TaskProblem protocol is there, and answers as the stacking world says."""
    w = stack_world()
    members = set(TaskProblem.__annotations__) | {n for n, v in vars(TaskProblem).items()
                                                  if callable(v) and not n.startswith("_")}
    assert {m for m in members if not hasattr(w, m)} == set()
    s = w.initial_state
    assert w.actions(s) == ("A", "B") and w.templates("B") == ("A", "T1", "B")
    assert w.noop == "noop" and w.action_cost == COST
    assert w.score(s) < 1e-40 and not w.is_complete(s)  # both far from their targets at the start
    goals = w.sample_goals(s, "A", "T1", np.random.default_rng(0))
    assert [g.probability for g in goals] == pytest.approx([0.6, 0.4])


def test_finds_the_intention_optimum_and_stops_through_the_noop():
    world = stack_world()
    obj, psi, steps = brute_force(world, depth=3)
    assert steps == (("A", "T1"), ("B", "A")) and psi == pytest.approx(1.0)

    result = run(world)
    plan = result.plan
    assert plan.psi_final == pytest.approx(psi, abs=1e-6)
    assert plan.objective == pytest.approx(obj, abs=1e-6)
    assert plan.actions == steps  # exactly the two needed moves: the no-op stops it
    assert plan.feasible and plan.complete and not plan.partial
    assert plan.total_cost == pytest.approx(2 * COST)
    assert result.tree.root.value == pytest.approx(obj, abs=1e-9)
    # the steps chain: each starts where the previous ended, and payloads came from realize_step
    assert plan.steps[0].state_before is world.initial_state
    assert plan.steps[1].state_before is plan.steps[0].state_after
    assert all(isinstance(s.payload, FakeTrajectory) for s in plan.steps)
    np.testing.assert_allclose(plan.steps[1].goal_pose.translation(), ON_TOP)
    # the greedy descent stopped where the no-op is the best child (or at a leaf: stopping is its value)
    (last,) = [n for n in result.tree.nodes(NodeKind.ACTION) if n.state is plan.steps[-1].state_after]
    assert result.tree.path(last)[0].state is plan.steps[0].state_after
    if last.children:
        assert max(last.children, key=lambda c: c.value).kind is NodeKind.NOOP
    best = result.tree.best_branches(3)
    assert best[0].steps == steps and best[0].objective == pytest.approx(obj)


def test_prefers_the_shorter_plan_and_never_adds_useless_moves():
    world = reach_world()
    result = run(world, iterations=300)
    plan = result.plan
    assert plan.actions == (("A", "T1"),)
    assert plan.psi_final == pytest.approx(1.0) and plan.objective == pytest.approx(1.0 - COST)
    # the two-step detour with the same final Psi exists in the tree, and lost on cost alone
    detours = [
        n
        for n in result.tree.nodes(NodeKind.ACTION)
        if n.depth == 2 and n.psi == pytest.approx(1.0) and result.tree.path(n)[0].template == "A"
    ]
    assert detours, "the detour A(self) -> A(self) should have been generated"
    assert all(n.psi - 2 * COST < plan.objective for n in detours)
    assert brute_force(world, depth=3)[2] == (("A", "T1"),)


def test_default_never_moves_the_same_object_twice_in_a_row():
    """A second consecutive move of one object is dominated by moving it there directly (one action cost):
    by default the search does not expand it, so no branch of the tree repeats an action."""
    world = reach_world()
    result = run(world, iterations=300, repeat_actions=False)
    assert result.plan.actions == (("A", "T1"),)
    for n in result.tree.nodes(NodeKind.ACTION):
        acts = [m.action for m in result.tree.path(n) if m.kind == NodeKind.ACTION and m.action]
        assert all(a != b for a, b in itertools.pairwise(acts)), acts
    with_repeats = run(world, iterations=300, repeat_actions=True)
    assert sum(with_repeats.stats.nodes_by_kind.values()) > sum(result.stats.nodes_by_kind.values())


def test_start_already_optimal_gives_the_empty_complete_plan():
    world = reach_world(start={"A": (0.0, 0.0, 0.0), "B": (0.0, 2.0, 0.0), "T1": (0.0, 0.0, 0.0)})
    plan = run(world, iterations=50).plan
    assert plan.steps == () and plan.psi_final == pytest.approx(1.0)
    assert plan.feasible and plan.complete and not plan.partial and plan.objective == pytest.approx(1.0)


def test_realize_failure_prunes_the_first_choice_and_returns_the_alternative():
    blocked = "arm collides with the T1 shelf"
    world = two_targets_world(step_oracle=lambda s: blocked if s.template == "T1" else None)
    obj, psi, steps = brute_force(world, depth=3)
    assert steps == (("A", "T2"),)

    result = run(world, iterations=200)
    plan = result.plan
    assert plan.actions == steps
    assert plan.psi_final == pytest.approx(psi, abs=1e-6) and plan.psi_final == pytest.approx(0.9)
    pruned = [p for p in result.tree.pruned() if p.stage == "realize_step"]
    assert pruned and all(p.reason == blocked and p.node.template == "T1" for p in pruned)
    assert all(p.node.value == -math.inf for p in pruned)
    assert result.stats.retrievals == len(pruned) + 1
    assert result.stats.pruned_by_reason[f"realize_step: {blocked}"] == len(pruned)
    assert result.plan.stats["retrievals"] == result.stats.retrievals


@pytest.mark.parametrize("hard_budget,found", [(None, True), (60, True), (1, False)])
def test_retrieval_past_its_budget_goes_on_until_something_improves(hard_budget, found):
    """The retrieval budget (one attempt) is spent by the first failed realisation; with nothing better
    than the start in hand, retrieval goes on to the feasible alternative unless the hard limit is spent
    too (then: the empty plan)."""

    def oracle(step):
        return "arm collides with the T1 shelf" if step.template == "T1" else None

    world = two_targets_world(step_oracle=oracle)
    result = solve(world, iterations=200, rng=np.random.default_rng(0),
                   config=SearchConfig(max_depth=3, repeat_actions=True, retrieve_attempts=1,
                                       retrieve_attempts_max=hard_budget))
    if found:  # (the feasible A-on-T2 may come as the proven prefix of a path failing later at T1)
        assert result.plan.actions == (("A", "T2"),) and result.plan.psi_final == pytest.approx(0.9)
        assert result.stats.retrievals >= 2  # it went on past the budget
    else:
        assert result.plan.steps == () and result.stats.retrievals == 1
        assert result.stats.stop_reason.endswith("+retrieve_attempts")


@pytest.mark.parametrize("hard_budget", [None, 60, 1])
def test_retrieval_past_its_budget_goes_on_while_its_best_prefix_is_partial(hard_budget):
    """Past its budget, retrieval stops early only with a prefix that completes the task (Algorithm 1
    retrieves until a feasible plan is found). Here the best path's second step (B on A) fails once, after
    the budget (one attempt) is spent, leaving the proven prefix "A on T1" (Psi 0.5, partial); a second
    B-on-A goal 0.1 mm away realises. Only a spent hard limit returns the partial prefix."""
    world = stack_world()
    world.offsets[("B", "A")] = [((0.0, 0.0, 0.1), 0.6), ((0.0, 0.0, 0.1001), 0.3), ((0.15, 0.0, 0.0), 0.1)]

    def oracle(step):
        if step.action == "B" and step.goal_pose.translation()[2] == pytest.approx(0.1, abs=1e-6):
            return "carried B grazes T1"
        return None

    world.step_oracle = oracle
    result = solve(world, iterations=300, rng=np.random.default_rng(0),
                   config=SearchConfig(max_depth=3, retrieve_attempts=1, retrieve_attempts_max=hard_budget))
    failed = [p for p in result.tree.pruned() if p.stage == "realize_step"]
    assert failed and all(p.node.action == "B" for p in failed)
    if hard_budget == 1:
        assert result.plan.actions == (("A", "T1"),) and not result.plan.complete
        assert result.plan.psi_final == pytest.approx(0.5, abs=0.01)
        assert result.stats.stop_reason.endswith("+retrieve_attempts")
    else:
        assert result.plan.actions == (("A", "T1"), ("B", "A")) and result.plan.complete
        assert result.plan.steps[-1].goal_pose.translation()[2] == pytest.approx(0.1001, abs=1e-9)
        assert result.plan.psi_final == pytest.approx(1.0, abs=1e-4)
        assert result.stats.retrievals == len(failed) + 1
        assert not result.stats.stop_reason.endswith("+retrieve_attempts")


def test_an_incomplete_plan_grows_the_tree_again_and_retrieves_again():
    """Algorithm 1 repeats until a feasible plan is found: five iterations leave the stack world's best
    plan partial (Psi 0.54); one more round of five on the same tree finds the complete one (Psi 1). A
    complete plan never regrows."""
    partial = solve(stack_world(), iterations=5, rng=np.random.default_rng(0),
                    config=SearchConfig(max_depth=3, regrow_rounds=0)).plan
    assert not partial.complete and partial.psi_final == pytest.approx(0.541, abs=1e-3)
    result = solve(stack_world(), iterations=5, rng=np.random.default_rng(0),
                   config=SearchConfig(max_depth=3, regrow_rounds=3))
    assert result.plan.complete and result.plan.psi_final == pytest.approx(1.0, abs=1e-4)
    assert result.stats.regrows == 1 and result.stats.iterations == 10 and result.stats.retrievals == 2
    assert result.plan.stats["regrows"] == 1 and "+regrow:" in result.plan.stats["stop_reason"]
    done = solve(stack_world(), iterations=300, rng=np.random.default_rng(0),
                 config=SearchConfig(max_depth=3, regrow_rounds=3))
    assert done.plan.complete and done.stats.regrows == 0


def test_an_exhausted_tree_samples_fresh_goals_when_it_regrows():
    """Goals are sampled once per node; when the checks prune every one (here: the first three A goals
    checked, all of the first step's), the tree is exhausted and the plan empty. A regrow round draws new
    goals from the same distributions for the exhausted goal nodes, and the search finds A near T1."""

    def world():
        rejected = []

        def oracle(action, template, P):
            if len(rejected) < 3:
                rejected.append(template)
                return "goal in collision"
            return None

        return reach_world(movable=("A",), jitter=0.01, goal_oracle=oracle)

    stuck = solve(world(), iterations=50, rng=np.random.default_rng(0), config=SearchConfig(max_depth=3))
    assert stuck.plan.steps == () and stuck.tree.root.solved
    assert stuck.stats.pruned_by_reason == {"check_goal: goal in collision": 3}
    result = solve(world(), iterations=50, rng=np.random.default_rng(0),
                   config=SearchConfig(max_depth=3, regrow_rounds=1))
    assert result.stats.regrows == 1 and result.plan.actions == (("A", "T1"),)
    assert result.plan.psi_final == pytest.approx(1.0, abs=0.05) and result.plan.complete
    goals = [n for n in result.tree.nodes(NodeKind.GOAL) if n.template == "T1"]
    assert len(goals) == 1 and len(goals[0].children) == 2  # the pruned goal and the fresh one
    assert sum(c.pruned is not None for c in goals[0].children) == 1


def test_retrieval_checks_the_whole_path_before_realising_any_step():
    """A path whose last goal fails its lazy check realises none of its steps (realisation is the dear part)."""
    world = stack_world(goal_oracle=lambda action, template, P: "B cannot go there" if action == "B" else None)
    search = TreeSearch(world, rng=np.random.default_rng(0), config=SearchConfig(max_depth=3, repeat_actions=True))
    search.run(6)
    two_step = [n for n in search.tree.nodes(NodeKind.ACTION)
                if n.action == "B" and not n.checked and n.previous is not None and n.previous.depth == 1]
    assert two_step
    last = two_step[0]
    calls = sum(world.realize_calls.values())
    steps, failed = search.realize_path((last.previous, last))
    assert failed is last and steps == [] and last.value == -math.inf and last.checked
    assert sum(world.realize_calls.values()) == calls  # the first step was not realised for nothing


def test_partial_solution_when_the_second_action_is_always_infeasible():
    heavy = "B is too heavy to lift"
    world = stack_world(step_oracle=lambda s: heavy if s.action == "B" else None)
    obj, psi, steps = brute_force(world, depth=3)
    assert steps == (("A", "T1"),)

    result = run(world)
    plan = result.plan
    assert plan.actions == steps
    assert plan.psi_final == pytest.approx(psi, abs=1e-6)
    assert plan.feasible and plan.partial and not plan.complete
    assert plan.psi_final < world.complete_threshold
    # realizations are cached: no step was ever realized twice from the same context
    assert max(world.realize_calls.values()) == 1
    assert result.stats.realize_cache_hits >= 1
    assert result.stats.realize_step_calls == sum(world.realize_calls.values())


def test_lazy_goal_check_prunes_leaves_that_are_never_expanded():
    collide = "A collides with T1"

    def oracle(action, template, P):
        return collide if np.linalg.norm(P["A"] - P["T1"]) < 0.05 else None

    world = two_targets_world(goal_oracle=oracle)
    result = run(world, iterations=200)
    tree = result.tree
    pruned = [p for p in tree.pruned() if p.stage == "check_goal"]
    assert pruned and all(p.reason == collide for p in pruned)
    for p in pruned:
        assert p.node.value == -math.inf and p.node.children == [] and not p.node.expanded
    # check_goal ran once per checked node, never on the root, never twice
    assert max(world.check_calls.values()) == 1
    assert id(world.initial_state) not in world.check_calls
    assert result.stats.check_goal_calls == len(world.check_calls)
    assert result.stats.check_counts["ik_calls"] == 2 * result.stats.check_goal_calls
    assert result.stats.pruned_by_reason[f"check_goal: {collide}"] == len(pruned)
    # every expanded non-root node passed its check first
    assert all(n.checked for n in tree.nodes(NodeKind.ACTION) if n.expanded)
    assert result.plan.actions == (("A", "T2"),)
    assert result.plan.psi_final == pytest.approx(brute_force(world, depth=3)[1], abs=1e-6)


def test_nothing_feasible_returns_the_empty_plan():
    world = stack_world(step_oracle=lambda s: "no arm")
    plan = run(world, iterations=100).plan
    assert plan.steps == () and plan.feasible and not plan.complete and not plan.partial
    assert plan.psi_final == plan.psi_start == pytest.approx(world.score(world.initial_state))


def test_same_seed_same_plan_and_tree():
    def go(seed):
        world = stack_world(jitter=0.01)
        res = run(world, seed=seed, iterations=250)
        values = [(n.kind, n.value, n.visits, n.depth) for n in res.tree.nodes()]
        return res, values

    (a, va), (b, vb) = go(3), go(3)
    assert a.plan.actions == b.plan.actions
    assert a.plan.psi_final == b.plan.psi_final and a.plan.objective == b.plan.objective
    for sa, sb in zip(a.plan.steps, b.plan.steps, strict=True):
        np.testing.assert_array_equal(sa.goal_pose.GetAsMatrix4(), sb.goal_pose.GetAsMatrix4())
    assert va == vb
    assert a.stats.nodes_by_kind == b.stats.nodes_by_kind


def test_json_round_trip(tmp_path: Path):
    plan = run(stack_world()).plan
    path = plan.save(tmp_path / "plans" / "plan.json")
    assert path.exists() and not list(path.parent.glob("*.tmp"))

    back = Plan.load(path, payload_loader=FakeTrajectory.from_dict)
    assert plans_close(plan, back)
    assert back.actions == plan.actions and back.partial == plan.partial
    assert back.objective == pytest.approx(plan.objective)
    assert [s.payload for s in back.steps] == [s.payload for s in plan.steps]
    s0, t0 = plan.steps[0].state_before, back.steps[0].state_before
    assert t0.base == s0.base and t0.torso == s0.torso and t0.names == s0.names
    for n in s0.names:
        np.testing.assert_allclose(t0.pose(n).GetAsMatrix4(), s0.pose(n).GetAsMatrix4(), atol=1e-12)

    raw = Plan.load(path)  # default: payloads stay dicts
    assert raw.steps[0].payload == plan.steps[0].payload.to_dict()

    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something else"}')
    with pytest.raises(ValueError):
        Plan.load(bad)


def test_stops_on_solved_root_time_cap_and_reports_progress():
    calls = []
    world = reach_world()
    res = solve(
        world,
        iterations=10_000,
        rng=np.random.default_rng(1),
        config=SearchConfig(max_depth=1),
        progress=lambda i, v: calls.append((i, v)),
    )
    assert res.stats.stop_reason == "solved" and res.tree.root.solved
    assert len(calls) == res.stats.iterations < 10_000
    assert [i for i, _ in calls] == list(range(1, len(calls) + 1))
    assert all(n.depth <= 1 for n in res.tree.nodes())

    res = solve(world, iterations=10_000, time_cap=TimeCap(1e-9), rng=np.random.default_rng(1))
    assert res.stats.stop_reason.startswith("time_cap") and res.stats.iterations == 0
    assert res.plan.steps == () and res.stats.time_cap_cut[0] == "search"
    assert res.plan.stats["time_cap_cut"] == res.stats.time_cap_cut


def test_a_time_cap_in_retrieval_returns_the_best_prefix_proven_so_far():
    """The stack world's second step fails its first realisation; a cap that runs out during it ends the
    retrieval with the proven first step (a partial plan), not the complete plan a later attempt finds,
    and the node the cut realisation was on is not pruned (the cap, not the step, ended it)."""
    world = stack_world()
    world.offsets[("B", "A")] = [((0.0, 0.0, 0.1), 0.6), ((0.0, 0.0, 0.1001), 0.3), ((0.15, 0.0, 0.0), 0.1)]
    now = [0.0]
    cap = TimeCap(10.0, clock=lambda: now[0])

    def oracle(step):
        if step.action == "B":
            now[0] = 11.0  # the cap runs out while B is being realised
            return "carried B grazes T1"
        return None

    world.step_oracle = oracle
    result = solve(world, iterations=300, rng=np.random.default_rng(0), config=SearchConfig(max_depth=3),
                   time_cap=cap)
    assert result.plan.actions == (("A", "T1"),) and not result.plan.complete
    assert result.stats.retrievals == 1 and "retrieval" in result.stats.time_cap_cut
    assert not [p for p in result.tree.pruned() if p.stage == "realize_step"]


def test_iteration_budgets_give_the_same_plan_whatever_the_speed():
    """Without a cap the plan is a function of the seed: a world whose realisations are slow (5 ms each)
    gives byte-for-byte the plan file of a fast one."""
    def slow(step):
        time.sleep(0.005)
        return None

    fast = solve(stack_world(), iterations=60, rng=np.random.default_rng(4), config=SearchConfig(max_depth=3))
    world = stack_world()
    world.step_oracle = slow
    slowed = solve(world, iterations=60, rng=np.random.default_rng(4), config=SearchConfig(max_depth=3))
    assert json.dumps(fast.plan.to_dict(), sort_keys=True) == json.dumps(slowed.plan.to_dict(), sort_keys=True)


def test_temperature_schedule_goes_from_uniform_to_greedy():
    cfg = SearchConfig()
    taus = [cfg.temperature(n) for n in (0, 10, 100, 1000, 10**6)]
    assert taus[0] == cfg.tau0 and all(a > b for a, b in itertools.pairwise(taus[:-1]))
    assert taus[-1] == cfg.tau_min


def test_incremental_use_and_stats():
    world = stack_world()
    search = TreeSearch(world, rng=np.random.default_rng(0), config=SearchConfig(max_depth=3, repeat_actions=True))
    search.run(20)
    first = search.retrieve()
    search.run(300)
    second = search.retrieve()
    assert second.objective >= first.objective - 1e-12
    st = search.stats
    assert st.iterations == 320
    assert sum(st.nodes_by_kind.values()) == len(search.tree)
    assert st.nodes_by_kind["noop"] == sum(1 for n in search.tree.nodes(NodeKind.ACTION) if n.expanded)
    assert set(st.time_s) == {"select", "expand", "refine", "check", "retrieve"}
    assert st.time_s["refine"] == 0.0 and st.refined_goals == 0  # this world's goals come final
    # the plan's stats are taken after the retrieval is booked (they once missed it), and hold no timings:
    # those vary from run to run, and a plan file must not
    assert 1 == first.stats["retrievals"] < second.stats["retrievals"] == st.retrievals
    assert "time_s" not in first.stats and st.time_s["retrieve"] > 0.0
    assert "root" in search.tree.format(max_depth=1)
    with pytest.raises(TypeError):
        TreeSearch(world, rng=np.random)  # the global RNG is refused


def test_search_module_imports_no_drake_and_no_learning():
    import tai_drake.planning.search as search_package

    names = set()
    for module in Path(search_package.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(module.read_text())):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                names.add(node.module or "")
    assert not any(n.startswith(("pydrake", "tai_drake.learning", "tai_drake.world")) for n in names)


GRID = st.sampled_from([-0.2, -0.1, 0.0, 0.1, 0.2])
OFFSET = st.tuples(GRID, GRID, st.sampled_from([0.0, 0.1]))
OPTIONS = st.lists(st.tuples(OFFSET, st.floats(0.1, 1.0)), min_size=1, max_size=2)
PAIRS = [("A", "T1"), ("A", "A"), ("B", "A"), ("B", "B")]


@settings(max_examples=25, deadline=None)
@given(
    offsets=st.fixed_dictionaries({pair: OPTIONS for pair in PAIRS}),
    blocked=st.sets(st.sampled_from(PAIRS), max_size=2),
    seed=st.integers(0, 2**16),
)
def test_exhausted_tree_matches_brute_force(offsets, blocked, seed):
    """With the whole depth-2 tree expanded (root solved), retrieval returns the exact feasible optimum."""
    world = stack_world(
        start={"A": (0.3, 0.2, 0.0), "B": (0.1, -0.2, 0.0), "T1": (0.0, 0.0, 0.0)},
        template_map={"A": ("T1", "A"), "B": ("A", "B")},
        offsets=offsets,
        step_oracle=lambda s: "blocked" if (s.action, s.template) in blocked else None,
    )
    res = solve(world, iterations=10_000, rng=np.random.default_rng(seed),
                config=SearchConfig(max_depth=2, repeat_actions=True))
    assert res.stats.stop_reason == "solved"
    obj, psi, _ = brute_force(world, depth=2)
    assert res.plan.objective == pytest.approx(obj, abs=1e-9)
    assert res.plan.feasible and not set(res.plan.actions) & blocked


@dataclass
class LazyPointWorld(PointWorld):
    """Goals come 4 cm too high, to be sharpened when the search first selects them (``refine_goal``)."""

    refine_calls: int = 0
    error: float = 0.04

    def sample_goals(self, state, action, template, rng):
        out = []
        for option in super().sample_goals(state, action, template, rng):
            X = RigidTransform(option.goal_pose.translation() + [0.0, 0.0, self.error])
            out.append(GoalOption(state.with_object(action, X), option.probability, X, pending=option.goal_pose))
        return out

    def refine_goal(self, parent_state, action, template, option):
        self.refine_calls += 1
        X = option.pending
        return GoalOption(parent_state.with_object(action, X), option.probability, X)


def test_lazy_goals_are_sharpened_when_first_selected_and_always_before_their_check():
    """A goal left ``pending`` by the problem is refined once, when the search first selects it (or retrieval
    recommends it), never before: most sampled goals are never refined. Every lazy check and every realised
    step sees the sharpened state, and the plan is the one the same world with final goals gives."""
    seen = []

    def oracle(action, template, P):
        seen.append(P[action][2])
        return None

    def check_heights(step):
        seen.append(step.goal_pose.translation()[2])
        return None

    lazy = stack_world()
    lazy = LazyPointWorld(**{f.name: getattr(lazy, f.name) for f in dataclasses.fields(PointWorld)
                             if f.init and f.name not in ("check_calls", "realize_calls", "_keep")})
    lazy.goal_oracle, lazy.step_oracle = oracle, check_heights
    search = TreeSearch(lazy, rng=np.random.default_rng(0), config=SearchConfig(max_depth=3, repeat_actions=True))
    search.run(200)
    plan = search.retrieve()
    created = sum(1 for n in search.tree.nodes(NodeKind.ACTION) if n.parent is not None)
    assert 0 < lazy.refine_calls == search.stats.refined_goals < created / 2
    assert all(n.pending is None for n in search.tree.nodes(NodeKind.ACTION) if n.checked)
    # sharpened goals stand on the floor (z 0) or on A (z 0.1); never one 4 cm too high
    assert seen and all(min(abs(z), abs(z - 0.1)) < 1e-9 for z in seen), sorted(set(np.round(seen, 4)))
    eager = stack_world()
    same = TreeSearch(eager, rng=np.random.default_rng(0), config=SearchConfig(max_depth=3, repeat_actions=True))
    same.run(200)
    assert plan.objective == pytest.approx(same.retrieve().objective, abs=1e-12)
