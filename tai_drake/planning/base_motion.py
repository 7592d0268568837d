"""Collision-free motion of the PR2's base between two poses, arms fixed, possibly carrying an object.

Between two learned actions the base has to get from where one ended to where the next begins: around
furniture, through a 0.95 m doorway (the base is 0.668 m square), with the cereal box in the hand. The
planner only moves (x, y, yaw); arms and torso stay as given and a carried object follows the tool frame.

How:
1. ``straight_line_clear``: the common short case, one densely checked segment (yaw interpolated).
2. A yaw-invariant 2-D relaxation: every (x, y) cell where the base's inscribed disc overlaps a vertical
   box/cylinder at base height collides at every yaw. Those cells are never checked, and a Dijkstra over
   the rest, from the goal, is an admissible obstacle-aware heuristic; if it cannot reach the start, there
   is no path at all (a closed door) and we fail in milliseconds, before any A* expansion.
3. A* on a start-anchored lattice: ``xy_resolution`` (5 cm) in x, y, ``yaw_bins`` (16) headings, 8-connected
   translations at fixed yaw plus in-place turns of one bin; cost = distance + ``turn_weight`` x |turn|.
   Vertices are checked lazily (when popped) and memoised; the edges of the found path are then checked
   densely, and a bad edge is removed and the search repeated (at most ``max_replans`` times).
4. Shortcutting: collinear lattice runs collapse to corners, then greedy farthest-first shortcuts, each
   checked densely (steps <= 2 cm and <= 3 deg).
5. Timing: each segment is a rest-to-rest minimum-jerk profile, s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,
   whose duration is the smallest meeting the speed (0.5 m/s, 1 rad/s) and acceleration limits. The poses
   and times alone thus determine the motion (``BasePath.sample`` needs nothing else).

Collision means any contact of the robot (self, scenery, objects; doors are just objects) or of the carried
object with anything but the robot deeper than ``object_tolerance``; the grasp itself is filtered with
``PlanningWorld.carrying``. The search is deterministic.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from tai_drake.planning.base_checker import BaseChecker
from tai_drake.planning.base_lattice import (
    Lattice,
    LatticeSearch,
    astar,
    base_footprint,
    blocked_cells,
    corners,
    grid_distances,
    shortcut,
)
from tai_drake.planning.base_path import (
    DEFAULT_BASE_MOTION,
    BaseMotionConfig,
    BasePath,
    min_jerk_times,
    path_length,
)
from tai_drake.state import BasePose, State
from tai_drake.world.kinematics import Carried
from tai_drake.world.planning_world import PlanningWorld


def _fail(reason: str, start: BasePose, checker: BaseChecker, t0: float, expansions: int = 0) -> BasePath:
    return BasePath([start], np.zeros(1), 0.0, False, reason, checker.checks, expansions,
                    time.perf_counter() - t0)


def _done(poses: list[BasePose], checker: BaseChecker, config: BaseMotionConfig, t0: float,
          expansions: int) -> BasePath:
    return BasePath(poses, min_jerk_times(poses, config), path_length(poses), True, "", checker.checks,
                    expansions, time.perf_counter() - t0)


def _within_carried_margin(world: PlanningWorld, state: State, start: BasePose, goal: BasePose,
                           q_robot: np.ndarray, carried: Carried | None, config: BaseMotionConfig) -> BaseMotionConfig:
    """``config`` with the carried object's clearance held to what the path's ends have."""
    if carried is not None and config.carried_clearance > 0.0:
        # a box just slid out of a shelf starts closer than the margin: the path may not come closer than
        # its ends do, and must keep the margin where it can
        with BaseChecker(world, state, q_robot, carried, config).active() as c:
            ends = [c.carried_clearance(pose) for pose in (start, goal)]
        config = replace(config, carried_clearance=max(0.0, min(config.carried_clearance, *ends) - 1e-3))
    return config


def _search_box(start: BasePose, goal: BasePose, config: BaseMotionConfig) -> Lattice:
    """The lattice over the start/goal bounding box grown by ``margin``, anchored at the start."""
    lo = np.minimum([start.x, start.y], [goal.x, goal.y]) - config.margin
    hi = np.maximum([start.x, start.y], [goal.x, goal.y]) + config.margin
    r = config.xy_resolution
    return Lattice(start, r, config.yaw_bins,
                   (math.floor((lo[0] - start.x) / r), math.ceil((hi[0] - start.x) / r)),
                   (math.floor((lo[1] - start.y) / r), math.ceil((hi[1] - start.y) / r)))


def _heuristic(world: PlanningWorld, lattice: Lattice, g_node: tuple[int, int, int], carried: Carried | None,
               config: BaseMotionConfig) -> tuple[np.ndarray, np.ndarray, str]:
    """The blocked cells, the heuristic distance to the goal cell, and why there is no passage ("" if any)."""
    ni, nj = lattice.shape
    (i0, _), (j0, _) = lattice.i_range, lattice.j_range
    r = config.xy_resolution
    if config.obstacle_aware:
        blocked = blocked_cells(world, lattice, base_footprint(world),
                                exclude=[carried.name] if carried else (), slack=config.disc_slack)
        blocked[0 - i0, 0 - j0] = False  # both ends are verified free by the real check above
        blocked[g_node[0] - i0, g_node[1] - j0] = False
        h_xy = grid_distances(blocked, (g_node[0] - i0, g_node[1] - j0), r)
        if not math.isfinite(h_xy[0 - i0, 0 - j0]):
            return blocked, h_xy, ("no passage: the base's inscribed disc cannot get from start to goal within "
                                   f"the search box ({ni} x {nj} cells of {r * 100:.0f} cm)")
    else:
        blocked = np.zeros((ni, nj), bool)
        X, Y = lattice.cell_centres()
        g_pose = lattice.pose(*g_node)
        h_xy = np.hypot(X - g_pose.x, Y - g_pose.y)
    return blocked, h_xy, ""


def _goal_nodes(checker: BaseChecker, lattice: Lattice, g_node: tuple[int, int, int], goal: BasePose,
                config: BaseMotionConfig) -> set:
    """Lattice nodes that connect to ``goal``: the nearest, else its neighbours (same or adjacent heading)."""
    goals = {g_node}
    goal_pose = lattice.pose(*g_node)
    if not (checker.free(goal_pose) and checker.segment_free(goal_pose, goal)):
        # the nearest lattice node does not connect: accept any neighbour (same or adjacent heading) that does
        goals = {(g_node[0] + a, g_node[1] + b, (g_node[2] + c) % config.yaw_bins)
                 for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)}
        goals = {n for n in goals if checker.free(lattice.pose(*n))
                 and checker.segment_free(lattice.pose(*n), goal)}
    return goals


def _checked_nodes(search: LatticeSearch, goals: set, config: BaseMotionConfig) -> tuple[list | None, str]:
    """A* until a path's edges all pass the dense check (a refuted edge is removed and A* asked again)."""
    checker, lattice = search.checker, search.lattice
    for _ in range(config.max_replans + 1):
        nodes, why = astar(search, (0, 0, 0), goals, config.max_expansions)
        if nodes is None:
            return None, f"no path: {why}"
        bad = next(((a, b) for a, b in zip(nodes, nodes[1:], strict=False)
                    if not checker.segment_free(lattice.pose(*a), lattice.pose(*b))), None)
        if bad is None:
            return nodes, ""
        search.bad_edges |= {bad, bad[::-1]}
    return None, f"no path: {config.max_replans} candidate paths refuted by dense edge checks"


def plan_base_path(world: PlanningWorld, state: State, start: BasePose, goal: BasePose, q_robot: np.ndarray, *,
                   carried: Carried | None = None, rng: np.random.Generator | None = None,
                   config: BaseMotionConfig = DEFAULT_BASE_MOTION) -> BasePath:
    """A collision-free, timed base path from ``start`` to ``goal`` with arms and torso as in ``q_robot``.

    Objects (doors too) are where ``state`` puts them; ``carried`` follows the tool frame. The planner is
    deterministic (``rng`` is accepted for interface symmetry and unused). The world is restored on return.
    """
    del rng
    t0 = time.perf_counter()
    config = _within_carried_margin(world, state, start, goal, q_robot, carried, config)
    checker = BaseChecker(world, state, q_robot, carried, config)
    checker.ends = (start, goal)
    with checker.active():
        for label, pose in (("start", start), ("goal", goal)):
            why = checker.collision(pose)
            if why:
                return _fail(f"{label} in collision: {why}", start, checker, t0)
        if config.try_straight and checker.segment_free(start, goal):
            return _done([start, goal], checker, config, t0, 0)
        lattice = _search_box(start, goal, config)
        g_node = lattice.nearest(goal)
        blocked, h_xy, why = _heuristic(world, lattice, g_node, carried, config)
        if why:
            return _fail(why, start, checker, t0)
        search = LatticeSearch(checker, lattice, blocked, h_xy, goal, config)
        goals = _goal_nodes(checker, lattice, g_node, goal, config)
        if not goals:
            return _fail("goal unreachable from the lattice around it", start, checker, t0)
        nodes, why = _checked_nodes(search, goals, config)
        if nodes is None:
            return _fail(why, start, checker, t0, search.expansions)
        poses = [lattice.pose(*n) for n in corners(nodes, config.yaw_bins)]
        poses[0] = start
        if poses[-1] != goal:
            poses.append(goal)
        if config.shortcut:
            poses = shortcut(checker, poses)
        return _done(poses, checker, config, t0, search.expansions)
