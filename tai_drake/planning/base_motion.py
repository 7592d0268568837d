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

import heapq
import math
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.geometry import Box, Cylinder
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from tai_drake.poses import min_jerk, planar, wrap_angle
from tai_drake.state import BasePose, State
from tai_drake.world.kinematics import Carried
from tai_drake.world.planning_world import ROBOT, Contact, PlanningWorld

BASE_LINK = "pr2/base_link"
MIN_JERK_PEAK_SPEED = 1.875  # max ds/dtau of 10 tau^3 - 15 tau^4 + 6 tau^5
MIN_JERK_PEAK_ACCEL = 10.0 / math.sqrt(3.0)  # max d2s/dtau2 of the same


@dataclass(frozen=True)
class BaseMotionConfig:
    """Resolution, limits and costs of the base planner (defaults suit the PR2 in the shipped scenes)."""

    xy_resolution: float = 0.05  # m, lattice spacing (the doorway leaves ~14 cm each side)
    yaw_bins: int = 16  # headings, 22.5 deg apart, anchored at the start yaw
    turn_weight: float = 0.3  # m of path that one radian of in-place turn costs
    margin: float = 1.0  # m, the search box is the start/goal bounding box grown by this
    max_expansions: int = 20000  # A* gives up after this many expanded vertices (~2-4 s)
    max_replans: int = 10  # times a densely-refuted path edge may send A* back to search
    check_step: float = 0.02  # m, dense check spacing along segments
    check_angle: float = math.radians(3.0)  # rad, dense check spacing in yaw
    object_tolerance: float = 1e-3  # m, carried-object touches shallower than this are resting contact
    disc_slack: float = 0.005  # m, the 2-D relaxation shrinks the inscribed disc by this (numerics)
    obstacle_aware: bool = True  # 2-D relaxation heuristic (else Euclidean distance)
    try_straight: bool = True  # return the straight segment when it is free, skipping the search
    shortcut: bool = True
    max_speed: float = 0.5  # m/s
    max_yaw_rate: float = 1.0  # rad/s
    max_accel: float = 0.5  # m/s^2
    max_yaw_accel: float = 1.0  # rad/s^2
    # m a carried object keeps from the scene (0: not touching is enough): the arm lags the base in a turn,
    # and a box swept 2 mm past a cabinet's corner in the plan hit it in the simulator
    carried_clearance: float = 0.0  # (held to the clearance the path's ends have, if less)
    # m the base keeps from the scene and the objects, except within ``end_radius`` m of the path's ends
    # (where a grasp may need the base right by a table leg): the simulated base runs a few cm off its path
    # when it turns, and a plan that turned 2 cm from a doorway's jamb hit the wall with 5 kN
    base_clearance: float = 0.04
    end_radius: float = 0.3


@dataclass(frozen=True, eq=False)
class BasePath:
    """A timed, piecewise-linear base path (linear in x, y and shortest-way yaw between ``poses``)."""

    poses: list[BasePose]
    times: np.ndarray  # (len(poses),) s, the robot rests at every pose
    length: float  # m, translation length
    feasible: bool
    reason: str = ""
    checks: int = 0  # collision queries asked of the world (memoised repeats not counted)
    expansions: int = 0  # A* vertices expanded (0 when the straight line or the relaxation decided)
    seconds: float = 0.0  # planning wall time

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    def pose_at(self, t: float) -> BasePose:
        """Pose at time ``t`` (clamped), min-jerk along the current segment."""
        if not self.poses:
            raise ValueError("an infeasible path has no poses")
        if len(self.poses) == 1 or t <= self.times[0]:
            return self.poses[0]
        if t >= self.times[-1]:
            return self.poses[-1]
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        i = min(i, len(self.poses) - 2)
        span = self.times[i + 1] - self.times[i]
        tau = (t - self.times[i]) / span if span > 0 else 1.0
        return _lerp(self.poses[i], self.poses[i + 1], float(min_jerk(tau)))

    def sample(self, dt: float) -> list[BasePose]:
        """Poses every ``dt`` seconds from 0 to the end (the last pose always included)."""
        if not self.poses:
            return []
        ts = np.arange(0.0, self.duration, dt)
        return [self.pose_at(float(t)) for t in ts] + [self.poses[-1]]

    def densify(self, step: float = 0.02, angle_step: float = math.radians(3.0)) -> list[BasePose]:
        """Geometric resampling, spacing <= ``step`` and <= ``angle_step`` (for checking and display)."""
        if not self.poses:
            return []
        out = [self.poses[0]]
        for a, b in zip(self.poses, self.poses[1:], strict=False):
            n = _steps(a, b, step, angle_step)
            out.extend(_lerp(a, b, m / n) for m in range(1, n + 1))
        return out

    def to_dict(self) -> dict:
        return {
            "poses": [[p.x, p.y, p.yaw] for p in self.poses],
            "times": [float(t) for t in self.times],
            "length": self.length,
            "feasible": self.feasible,
            "reason": self.reason,
            "checks": self.checks,
            "expansions": self.expansions,
            "seconds": self.seconds,
        }

    @staticmethod
    def from_dict(d: dict) -> BasePath:
        return BasePath(
            poses=[BasePose(*map(float, p)) for p in d["poses"]],
            times=np.asarray(d["times"], float),
            length=float(d["length"]),
            feasible=bool(d["feasible"]),
            reason=str(d.get("reason", "")),
            checks=int(d.get("checks", 0)),
            expansions=int(d.get("expansions", 0)),
            seconds=float(d.get("seconds", 0.0)),
        )


# ------------------------------------------------------------------------------ geometry helpers


def _dyaw(a: BasePose, b: BasePose) -> float:
    return float(wrap_angle(b.yaw - a.yaw))


def _lerp(a: BasePose, b: BasePose, s: float) -> BasePose:
    return BasePose(a.x + s * (b.x - a.x), a.y + s * (b.y - a.y), float(wrap_angle(a.yaw + s * _dyaw(a, b))))


def _steps(a: BasePose, b: BasePose, step: float, angle_step: float) -> int:
    d = math.hypot(b.x - a.x, b.y - a.y)
    return max(1, math.ceil(d / step - 1e-9), math.ceil(abs(_dyaw(a, b)) / angle_step - 1e-9))


def _bisection_order(n: int) -> list[int]:
    """1..n, the far end first, then midpoints coarse to fine: collisions surface after few checks."""
    order, seen = [n], {0, n}
    queue = [(0, n)]
    while queue:
        nxt = []
        for lo, hi in queue:
            if hi - lo < 2:
                continue
            mid = (lo + hi) // 2
            if mid not in seen:
                seen.add(mid)
                order.append(mid)
            nxt += [(lo, mid), (mid, hi)]
        queue = nxt
    order += [m for m in range(1, n) if m not in seen]
    return order


def path_length(poses: Sequence[BasePose]) -> float:
    """Driven distance of a base path (m), rotations not counted."""
    return float(sum(math.hypot(b.x - a.x, b.y - a.y) for a, b in zip(poses, poses[1:], strict=False)))


def min_jerk_times(poses: Sequence[BasePose], config: BaseMotionConfig = BaseMotionConfig()) -> np.ndarray:
    """Arrival time at each pose: per segment the shortest rest-to-rest min-jerk duration within limits."""
    times = [0.0]
    for a, b in zip(poses, poses[1:], strict=False):
        d, r = math.hypot(b.x - a.x, b.y - a.y), abs(_dyaw(a, b))
        T = max(MIN_JERK_PEAK_SPEED * d / config.max_speed, MIN_JERK_PEAK_SPEED * r / config.max_yaw_rate,
                math.sqrt(MIN_JERK_PEAK_ACCEL * d / config.max_accel),
                math.sqrt(MIN_JERK_PEAK_ACCEL * r / config.max_yaw_accel))
        times.append(times[-1] + T)
    return np.asarray(times)


# ------------------------------------------------------------------------------ collision checking


class BaseChecker:
    """Collision queries for base poses with the arms fixed; memoised; restores the world when closed."""

    def __init__(self, world: PlanningWorld, state: State, q_robot: np.ndarray, carried: Carried | None,
                 config: BaseMotionConfig):
        self.world = world
        self.carried = carried
        self.config = config
        self.q = np.asarray(q_robot, float).copy()
        self.checks = 0
        self._memo: dict[tuple[int, int, int], bool] = {}
        self.state = state
        self._saved = (world.current_state(), world.robot_positions())
        self.ends: tuple[BasePose, ...] = ()  # the path's ends, where the base need only not touch

    @contextmanager
    def active(self) -> Iterator[BaseChecker]:
        """While open: the grasp is filtered; afterwards the world's state and robot are as before."""
        w = self.world
        try:
            w.set_state(self.state, robot_base=False)
            if self.carried is None:
                yield self
            else:
                with w.carrying(self.carried.name):
                    yield self
        finally:
            state, q = self._saved
            w.set_state(state, robot_base=False)
            w.set_robot_positions(q)

    def place(self, pose: BasePose) -> None:
        """The robot (and what it carries) at ``pose`` in the world, as the checks see it."""
        w = self.world
        self.q[w.base_indices] = (pose.x, pose.y, pose.yaw)
        w.set_robot_positions(self.q)
        if self.carried is not None:
            w.set_object_pose(self.carried.name, w.tool_pose() @ self.carried.X_GO)

    def carried_clearance(self, pose: BasePose) -> float:
        """The carried object's distance to the scene at ``pose``, capped at the configured margin."""
        self.place(pose)
        return self.world.object_clearance(self.carried.name, self.config.carried_clearance)[0]

    def collision(self, pose: BasePose) -> str:
        """Empty when free, else the deepest offending pair (uncached: for messages)."""
        self.place(pose)
        self.checks += 1
        bad = self._offending(pose)
        if not bad:
            return ""
        c = max(bad, key=lambda c: c.depth)
        return f"{c.a} - {c.b} ({c.depth * 1000:.1f} mm)"

    def _offending(self, pose: BasePose) -> list:
        name = self.carried.name if self.carried is not None else None
        bad = self.world.robot_contacts(ignore_depth=0.0)
        if name is not None:
            bad += self.world.object_contacts([name], tolerance=self.config.object_tolerance)
        margin = self.config.carried_clearance
        if not bad and name is not None and margin > 0.0:
            d, what = self.world.object_clearance(name, margin)
            if what:
                bad = [Contact(name, what, margin - d, "object", "object")]
        base_margin = self.config.base_clearance
        if not bad and base_margin > 0.0 and all(math.hypot(pose.x - e.x, pose.y - e.y) > self.config.end_radius
                                                 for e in self.ends):
            d, what = self.world.body_clearance(BASE_LINK, base_margin)
            if what:
                bad = [Contact(BASE_LINK, what, base_margin - d, ROBOT, "scene")]
        return bad

    def free(self, pose: BasePose) -> bool:
        key = (round(pose.x * 1e4), round(pose.y * 1e4), round(float(wrap_angle(pose.yaw)) * 1e4))
        hit = self._memo.get(key)
        if hit is None:
            self.place(pose)
            self.checks += 1
            hit = not self._offending(pose)
            self._memo[key] = hit
        return hit

    def segment_free(self, a: BasePose, b: BasePose) -> bool:
        """Every dense sample after ``a`` up to ``b`` is free (``a`` is assumed checked)."""
        n = _steps(a, b, self.config.check_step, self.config.check_angle)
        return all(self.free(_lerp(a, b, m / n)) for m in _bisection_order(n))


def straight_line_clear(world: PlanningWorld, state: State, a: BasePose, b: BasePose, q_robot: np.ndarray,
                        carried: Carried | None = None, config: BaseMotionConfig = BaseMotionConfig()) -> bool:
    """Is the straight segment a -> b (yaw interpolated the short way) free, both ends included?"""
    checker = BaseChecker(world, state, q_robot, carried, config)
    checker.ends = (a, b)
    with checker.active():
        return checker.free(a) and checker.segment_free(a, b)


# ------------------------------------------------------------------------------ lattice and relaxation


@dataclass(frozen=True)
class Lattice:
    """Start-anchored grid: node (i, j, k) is (start.x + i res, start.y + j res, start.yaw + k 2pi/K)."""

    origin: BasePose
    res: float
    bins: int
    i_range: tuple[int, int]  # inclusive
    j_range: tuple[int, int]

    @property
    def dyaw(self) -> float:
        return 2.0 * math.pi / self.bins

    def pose(self, i: int, j: int, k: int) -> BasePose:
        o = self.origin
        return BasePose(o.x + i * self.res, o.y + j * self.res, float(wrap_angle(o.yaw + k * self.dyaw)))

    def nearest(self, p: BasePose) -> tuple[int, int, int]:
        o = self.origin
        return (round((p.x - o.x) / self.res), round((p.y - o.y) / self.res),
                round(float(wrap_angle(p.yaw - o.yaw)) / self.dyaw) % self.bins)

    @property
    def shape(self) -> tuple[int, int]:
        return self.i_range[1] - self.i_range[0] + 1, self.j_range[1] - self.j_range[0] + 1

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        i = np.arange(self.i_range[0], self.i_range[1] + 1)
        j = np.arange(self.j_range[0], self.j_range[1] + 1)
        X, Y = np.meshgrid(self.origin.x + i * self.res, self.origin.y + j * self.res, indexing="ij")
        return X, Y


@dataclass(frozen=True)
class Footprint:
    """The yaw-invariant core of the base: a disc of ``radius`` around the base origin, ``z_range`` tall."""

    radius: float
    z_range: tuple[float, float]


def base_footprint(world: PlanningWorld) -> Footprint:
    """The inscribed disc of the base link's largest box (0.334 m for the PR2), from the world's geometry."""
    inspector = world.scene_graph.model_inspector()
    query = world.scene_graph.get_query_output_port().Eval(world.sg_context)
    q = world.robot_positions()
    X_WB = planar(*q[world.base_indices])
    best = None
    for gid in world.robot_geometries():
        shape = inspector.GetShape(gid)
        if world.geometry_owner(gid) != "pr2/base_link" or not isinstance(shape, Box):
            continue
        X_BG = X_WB.inverse() @ query.GetPoseInWorld(gid)
        p = X_BG.translation()
        r = min(0.5 * shape.width() - abs(p[0]), 0.5 * shape.depth() - abs(p[1]))
        if abs(X_BG.rotation().matrix()[2, 2]) < 1 - 1e-9:
            continue
        if best is None or r > best.radius:
            best = Footprint(r, (p[2] - 0.5 * shape.height(), p[2] + 0.5 * shape.height()))
    if best is None:
        raise ValueError("the robot has no upright box on pr2/base_link to derive a base footprint from")
    return best


def blocked_cells(world: PlanningWorld, lattice: Lattice, footprint: Footprint, exclude: Sequence[str] = (),
                  slack: float = 0.005) -> np.ndarray:
    """``(ni, nj)`` bool: cells where the footprint disc overlaps an upright box or cylinder at base height,
    so that the base collides there at every yaw. Other shapes are ignored (the test stays a lower bound)."""
    inspector = world.scene_graph.model_inspector()
    query = world.scene_graph.get_query_output_port().Eval(world.sg_context)
    X, Y = lattice.cell_centres()
    dist = np.full(X.shape, np.inf)
    z_lo, z_hi = footprint.z_range
    skip = set(exclude)
    for gid in world.non_robot_geometries():
        if world.geometry_owner(gid) in skip:
            continue
        shape = inspector.GetShape(gid)
        X_WG = query.GetPoseInWorld(gid)
        R = X_WG.rotation().matrix()
        if abs(R[2, 2]) < 1 - 1e-6:
            continue
        c = X_WG.translation()
        if isinstance(shape, Box):
            h = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        elif isinstance(shape, Cylinder):
            h = np.array([shape.radius(), shape.radius(), 0.5 * shape.length()])
        else:
            continue
        if c[2] + h[2] <= z_lo + 1e-3 or c[2] - h[2] >= z_hi - 1e-3:
            continue
        dx, dy = X - c[0], Y - c[1]
        if isinstance(shape, Box):
            u = np.abs(R[0, 0] * dx + R[1, 0] * dy) - h[0]  # in the box's frame
            v = np.abs(R[0, 1] * dx + R[1, 1] * dy) - h[1]
            d = np.hypot(np.maximum(u, 0), np.maximum(v, 0)) + np.minimum(np.maximum(u, v), 0)
        else:
            d = np.hypot(dx, dy) - h[0]
        dist = np.minimum(dist, d)
    return dist < footprint.radius - slack


def grid_distances(blocked: np.ndarray, goal: tuple[int, int], res: float) -> np.ndarray:
    """8-connected shortest distance (m) from ``goal`` over free cells; inf where unreachable."""
    ni, nj = blocked.shape
    idx = np.arange(ni * nj).reshape(ni, nj)
    rows, cols, w = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = idx[max(0, -di):ni - max(0, di), max(0, -dj):nj - max(0, dj)]
        b = idx[max(0, di):ni + min(0, di) or None, max(0, dj):nj + min(0, dj) or None]
        ok = ~blocked.ravel()[a.ravel()] & ~blocked.ravel()[b.ravel()]
        rows.append(a.ravel()[ok])
        cols.append(b.ravel()[ok])
        w.append(np.full(ok.sum(), res * math.hypot(di, dj)))
    graph = coo_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(ni * nj,) * 2)
    d = dijkstra(graph.tocsr(), directed=False, indices=int(idx[goal]))
    return d.reshape(ni, nj)


# ------------------------------------------------------------------------------ the planner


@dataclass
class _Search:
    """Book-keeping of one planning call (mutable on purpose: it is the planner's scratch space)."""

    checker: BaseChecker
    lattice: Lattice
    blocked: np.ndarray
    h_xy: np.ndarray  # (ni, nj) heuristic distance to the goal cell
    goal: BasePose
    config: BaseMotionConfig
    bad_edges: set = field(default_factory=set)
    expansions: int = 0


def _moves(config: BaseMotionConfig, dyaw: float) -> list[tuple[int, int, int, float]]:
    r = config.xy_resolution
    out = [(di, dj, 0, r * math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj]
    return out + [(0, 0, 1, config.turn_weight * dyaw), (0, 0, -1, config.turn_weight * dyaw)]


def _astar(s: _Search, start: tuple[int, int, int], goals: set, budget: int) -> tuple[list | None, str]:
    lat, cfg = s.lattice, s.config
    (i0, _), (j0, _) = lat.i_range, lat.j_range
    ni, nj = s.blocked.shape
    k_goal = lat.nearest(s.goal)[2]
    moves = _moves(cfg, lat.dyaw)

    def h(node):
        dk = abs(node[2] - k_goal) % lat.bins
        return s.h_xy[node[0] - i0, node[1] - j0] + cfg.turn_weight * lat.dyaw * min(dk, lat.bins - dk)

    g = {start: 0.0}
    parent = {start: None}
    closed: set = set()
    heap = [(h(start), 0.0, 0, start)]
    count = 1
    while heap:
        _, neg_g, _, node = heapq.heappop(heap)
        if node in closed:
            continue
        closed.add(node)
        if node != start and not s.checker.free(lat.pose(*node)):
            continue
        if node in goals:
            out = []
            while node is not None:
                out.append(node)
                node = parent[node]
            return out[::-1], ""
        s.expansions += 1
        if s.expansions > budget:
            return None, f"gave up after {cfg.max_expansions} expansions"
        gn = -neg_g
        for di, dj, dk, cost in moves:
            nb = (node[0] + di, node[1] + dj, (node[2] + dk) % lat.bins)
            ci, cj = nb[0] - i0, nb[1] - j0
            if not (0 <= ci < ni and 0 <= cj < nj) or nb in closed or s.blocked[ci, cj]:
                continue
            if (node, nb) in s.bad_edges:
                continue
            ng = gn + cost
            if ng < g.get(nb, math.inf) and math.isfinite(s.h_xy[ci, cj]):
                g[nb] = ng
                parent[nb] = node
                heapq.heappush(heap, (ng + h(nb), -ng, count, nb))
                count += 1
    return None, "the search space is exhausted"


def _corners(nodes: list[tuple[int, int, int]], bins: int) -> list[tuple[int, int, int]]:
    """Drop lattice nodes in the middle of straight runs (same move before and after)."""
    if len(nodes) <= 2:
        return list(nodes)

    def move(a, b):
        return b[0] - a[0], b[1] - a[1], (b[2] - a[2]) % bins

    out = [nodes[0]]
    for a, b, c in zip(nodes, nodes[1:], nodes[2:], strict=False):
        if move(a, b) != move(b, c):
            out.append(b)
    out.append(nodes[-1])
    return out


def _shortcut(checker: BaseChecker, poses: list[BasePose]) -> list[BasePose]:
    """Greedy farthest-first: from each kept pose jump to the farthest later pose reachable in one
    densely-checked segment (consecutive poses are known to be connected)."""
    out, i = [poses[0]], 0
    while i < len(poses) - 1:
        j = next((j for j in range(len(poses) - 1, i + 1, -1) if checker.segment_free(poses[i], poses[j])),
                 i + 1)
        out.append(poses[j])
        i = j
    return out


def _fail(reason: str, start: BasePose, checker: BaseChecker, t0: float, expansions: int = 0) -> BasePath:
    return BasePath([start], np.zeros(1), 0.0, False, reason, checker.checks, expansions,
                    time.perf_counter() - t0)


def _done(poses: list[BasePose], checker: BaseChecker, config: BaseMotionConfig, t0: float,
          expansions: int) -> BasePath:
    return BasePath(poses, min_jerk_times(poses, config), path_length(poses), True, "", checker.checks,
                    expansions, time.perf_counter() - t0)


def plan_base_path(world: PlanningWorld, state: State, start: BasePose, goal: BasePose, q_robot: np.ndarray, *,
                   carried: Carried | None = None, rng: np.random.Generator | None = None,
                   config: BaseMotionConfig = BaseMotionConfig()) -> BasePath:
    """A collision-free, timed base path from ``start`` to ``goal`` with arms and torso as in ``q_robot``.

    Objects (doors too) are where ``state`` puts them; ``carried`` follows the tool frame. The planner is
    deterministic (``rng`` is accepted for interface symmetry and unused). The world is restored on return.
    """
    del rng
    t0 = time.perf_counter()
    if carried is not None and config.carried_clearance > 0.0:
        # a box just slid out of a shelf starts closer than the margin: the path may not come closer than
        # its ends do, and must keep the margin where it can
        with BaseChecker(world, state, q_robot, carried, config).active() as c:
            ends = [c.carried_clearance(pose) for pose in (start, goal)]
        config = replace(config, carried_clearance=max(0.0, min(config.carried_clearance, *ends) - 1e-3))
    checker = BaseChecker(world, state, q_robot, carried, config)
    checker.ends = (start, goal)
    with checker.active():
        for label, pose in (("start", start), ("goal", goal)):
            why = checker.collision(pose)
            if why:
                return _fail(f"{label} in collision: {why}", start, checker, t0)
        if config.try_straight and checker.segment_free(start, goal):
            return _done([start, goal], checker, config, t0, 0)

        lo = np.minimum([start.x, start.y], [goal.x, goal.y]) - config.margin
        hi = np.maximum([start.x, start.y], [goal.x, goal.y]) + config.margin
        r = config.xy_resolution
        lattice = Lattice(start, r, config.yaw_bins,
                           (math.floor((lo[0] - start.x) / r), math.ceil((hi[0] - start.x) / r)),
                           (math.floor((lo[1] - start.y) / r), math.ceil((hi[1] - start.y) / r)))
        ni, nj = lattice.shape
        (i0, _), (j0, _) = lattice.i_range, lattice.j_range
        g_node = lattice.nearest(goal)
        if config.obstacle_aware:
            blocked = blocked_cells(world, lattice, base_footprint(world),
                                    exclude=[carried.name] if carried else (), slack=config.disc_slack)
            blocked[0 - i0, 0 - j0] = False  # both ends are verified free by the real check above
            blocked[g_node[0] - i0, g_node[1] - j0] = False
            h_xy = grid_distances(blocked, (g_node[0] - i0, g_node[1] - j0), r)
            if not math.isfinite(h_xy[0 - i0, 0 - j0]):
                return _fail("no passage: the base's inscribed disc cannot get from start to goal within the "
                             f"search box ({ni} x {nj} cells of {r * 100:.0f} cm)", start, checker, t0)
        else:
            blocked = np.zeros((ni, nj), bool)
            X, Y = lattice.cell_centres()
            g_pose = lattice.pose(*g_node)
            h_xy = np.hypot(X - g_pose.x, Y - g_pose.y)

        search = _Search(checker, lattice, blocked, h_xy, goal, config)
        goals = {g_node}
        goal_pose = lattice.pose(*g_node)
        if not (checker.free(goal_pose) and checker.segment_free(goal_pose, goal)):
            # the nearest lattice node does not connect: accept any neighbour (same or adjacent heading) that does
            goals = {(g_node[0] + a, g_node[1] + b, (g_node[2] + c) % config.yaw_bins)
                     for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)}
            goals = {n for n in goals if checker.free(lattice.pose(*n))
                     and checker.segment_free(lattice.pose(*n), goal)}
            if not goals:
                return _fail("goal unreachable from the lattice around it", start, checker, t0)
        nodes = None
        for _ in range(config.max_replans + 1):
            nodes, why = _astar(search, (0, 0, 0), goals, config.max_expansions)
            if nodes is None:
                return _fail(f"no path: {why}", start, checker, t0, search.expansions)
            bad = next(((a, b) for a, b in zip(nodes, nodes[1:], strict=False)
                        if not checker.segment_free(lattice.pose(*a), lattice.pose(*b))), None)
            if bad is None:
                break
            search.bad_edges |= {bad, bad[::-1]}
        else:
            return _fail(f"no path: {config.max_replans} candidate paths refuted by dense edge checks", start,
                         checker, t0, search.expansions)

        poses = [lattice.pose(*n) for n in _corners(nodes, config.yaw_bins)]
        poses[0] = start
        if poses[-1] != goal:
            poses.append(goal)
        if config.shortcut:
            poses = _shortcut(checker, poses)
        return _done(poses, checker, config, t0, search.expansions)
