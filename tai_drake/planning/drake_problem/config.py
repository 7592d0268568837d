"""The knobs of the Drake task problem: what a scenario may set (``planner`` section of its YAML) and the
switches experiments turn. Every other setting is a constant of the one module that reads it (or of
``context`` when several parts share it)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class GoalConfig:
    """Sampling goals and sharpening them (``goals``)."""

    goal_samples: int = 30  # S: relative poses drawn per goal expansion
    # sampled goals are sharpened (Psi climbed, settled) when the search first selects one, not all at once
    lazy_goals: bool = True
    settle_range: float = 0.08  # m: a sampled goal is settled onto a support within this height of it


@dataclass(frozen=True)
class ProblemConfig:
    """The problem's knobs: the ones the scenario's ``planner`` section reaches (``improvise.problem_config``:
    ``action_cost``, ``ik``, ``goal_samples``, ``planner.goals``, ``planner.motion``), the experiments'
    switches (``tracking``, ``place_failure_radius``) and what a re-plan carries over from the plan it
    replaces (``first_strategies``). A knob is here because a user tunes it per task, an experiment compares
    its values or a re-plan sets it; a setting nobody varies is a constant where it is used."""

    action_cost: float = 0.02  # constant cost per action (Psi is in [0, 1])
    # complete plan: Psi(s_T) >= this x the demonstrations' own median Psi, and each moved object's part too
    complete_fraction: float = 0.5
    # learned: the skill's base and hand motion; stand: the base where IK reaches the grasp, the learned hand
    # motion; direct: that base, a joint-space move to a pre-grasp and a straight approach (reach only)
    strategies: tuple[str, ...] = ("learned", "stand", "direct")
    # (object, strategy) pairs: that object's steps try that strategy first. A re-plan names the strategies
    # that realised the disturbed plan's steps: what worked for an object a moment ago is the likeliest to work
    first_strategies: tuple[tuple[str, str], ...] = ()
    # (object, carry) pairs: that object's carry tries that one first (``carry.CARRIES``), for the same reason
    first_carries: tuple[tuple[str, str], ...] = ()
    ik: str = "closed_form"  # the IK solver behind every query (``Kinematics``: "closed_form" or "drake")
    # tool paths tracked waypoint by waypoint ("newton") or solved whole in closed form ("closed_form")
    tracking: str = "newton"
    speed_fraction: float = 0.5  # waypoints are timed so no joint exceeds this share of its URDF speed limit
    release_dwell: float = 0.5  # s the hand holds still after letting go, before the retreat
    # a place within this distance (m) of one found unreachable (and within ``goal_check``'s angle of it),
    # with every other object where it was, is unreachable too without asking IK again: a failing place
    # check tries every base seed, and near repeats of a failure are common. 0 turns it off.
    place_failure_radius: float = 0.02
    goals: GoalConfig = field(default_factory=GoalConfig)
