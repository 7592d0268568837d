"""The base planner's search: a start-anchored (x, y, yaw) lattice, the yaw-invariant 2-D relaxation
(cells where the base's inscribed disc overlaps an upright obstacle collide at every yaw) whose grid
distances are an admissible heuristic, A* over the lattice with lazily checked vertices, and the path's
simplification (corners of straight runs, greedy shortcuts)."""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Box, Cylinder
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from tai_drake.planning.base_checker import BaseChecker
from tai_drake.planning.base_path import BaseMotionConfig
from tai_drake.poses import planar, wrap_angle
from tai_drake.state import BasePose
from tai_drake.world.planning_world import PlanningWorld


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


@dataclass
class LatticeSearch:
    """Book-keeping of one planning call (mutable on purpose: it is the planner's scratch space)."""

    checker: BaseChecker
    lattice: Lattice
    blocked: np.ndarray
    h_xy: np.ndarray  # (ni, nj) heuristic distance to the goal cell
    goal: BasePose
    config: BaseMotionConfig
    bad_edges: set = field(default_factory=set)
    expansions: int = 0


def lattice_moves(config: BaseMotionConfig, dyaw: float) -> list[tuple[int, int, int, float]]:
    r = config.xy_resolution
    out = [(di, dj, 0, r * math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj]
    return out + [(0, 0, 1, config.turn_weight * dyaw), (0, 0, -1, config.turn_weight * dyaw)]


def astar(s: LatticeSearch, start: tuple[int, int, int], goals: set, budget: int) -> tuple[list | None, str]:
    lat, cfg = s.lattice, s.config
    (i0, _), (j0, _) = lat.i_range, lat.j_range
    ni, nj = s.blocked.shape
    k_goal = lat.nearest(s.goal)[2]
    moves = lattice_moves(cfg, lat.dyaw)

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


def corners(nodes: list[tuple[int, int, int]], bins: int) -> list[tuple[int, int, int]]:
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


def shortcut(checker: BaseChecker, poses: list[BasePose]) -> list[BasePose]:
    """Greedy farthest-first: from each kept pose jump to the farthest later pose reachable in one
    densely-checked segment (consecutive poses are known to be connected)."""
    out, i = [poses[0]], 0
    while i < len(poses) - 1:
        j = next((j for j in range(len(poses) - 1, i + 1, -1) if checker.segment_free(poses[i], poses[j])),
                 i + 1)
        out.append(poses[j])
        i = j
    return out
