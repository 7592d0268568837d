"""Closed-form IK candidates in a planning world: robot position vectors that put the tool on a world pose.

``arm_ik`` solves the arm in its torso frame; this module places that frame in the world (base and torso lift
given, or proposed by the inverse-reachability table when the base is free) and returns every solution as a
full robot position vector, ordered by a cost to a seed configuration (the quadratic cost Drake's IK program
minimises in ``drake_ik``). Nothing here checks collisions: ``Kinematics`` verifies the candidates it accepts on
the real model, in this order.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from scipy.linalg import solveh_banded

from tai_drake.poses import invert, wrap_angle
from tai_drake.world import pr2
from tai_drake.world.arm_ik import ArmChain, ArmModelMismatch, nearest_turn
from tai_drake.world.planning_world import PlanningWorld
from tai_drake.world.reachability import InverseReachability, load_or_build

# The order candidates are tried in: the cost Drake's program minimises from the seed (``drake_ik``: per rad^2
# of arm joint 1, per m^2 / rad^2 of base offset 0.5, the torso free of cost), and, with the base free,
# candidates standing near the seed (within ``LOCAL_BASE`` m and ``LOCAL_YAW`` rad) before all others: a local
# program finds a solution near its seed when there is one, and the planner relies on bases near the ones it
# proposes (in front of the object, facing it) rather than on the cheapest anywhere round it.
ARM_WEIGHTS = np.ones(7)
BASE_WEIGHT = 0.5
LOCAL_BASE, LOCAL_YAW = 0.5, 0.8
FAR_PENALTY = 100.0
PAN_SAMPLES = 48  # shoulder-pan values of a fixed-base solve (~0.06 rad apart) ...
LOCAL_PANS = np.linspace(-0.3, 0.3, 61)  # ... and these offsets (rad) from the seed's pan (0 among them)


@dataclass
class Candidates:
    """Robot position vectors (rows, cheapest first) reaching one tool pose, and their costs to the seed."""

    q: np.ndarray  # (L, n_robot)
    cost: np.ndarray  # (L,)

    def __len__(self) -> int:
        return len(self.q)


class ClosedFormIK:
    """Closed-form arm IK for one side of the PR2 in a planning world."""

    def __init__(self, world: PlanningWorld, side: str, *, table: InverseReachability | None = None):
        self.world = world
        self.side = side
        self.chain = ArmChain.from_plant(world.plant, world.robot, side)
        self.arm = world.arm_indices[side]
        self.continuous = ~np.isfinite(self.chain.lower)
        self._table = table
        self.X_WO = self._base_origin()

    def _base_origin(self) -> np.ndarray:
        """Pose of the frame the base joints move in (``base_origin``), checked against the plant's own
        kinematics of the torso at a few base poses and lifts."""
        w = self.world
        plant = w.plant
        saved = w.robot_positions()
        try:
            q = saved.copy()
            q[w.base_indices] = 0.0
            w.set_robot_positions(q)
            origin = plant.GetFrameByName(pr2.BASE_FRAME, w.robot).CalcPoseInWorld(w.plant_context).GetAsMatrix4()
            torso = plant.GetFrameByName("torso_lift_link", w.robot)
            rng = np.random.default_rng(0)
            for _ in range(3):
                b = rng.uniform([-2.0, -2.0, -np.pi], [2.0, 2.0, np.pi])
                lift = float(rng.uniform(0.0, 0.31))
                q[w.base_indices], q[w.torso_index] = b, lift
                w.set_robot_positions(q)
                X_plant = torso.CalcPoseInWorld(w.plant_context).GetAsMatrix4()
                X_mine = _planar(b[None], origin)[0] @ self.chain.torso_in_footprint(np.array([lift]))[0]
                if np.abs(X_plant - X_mine).max() > 1e-9:
                    raise ArmModelMismatch("the base joints do not move the footprint in the plane of base_origin")
        finally:
            w.set_robot_positions(saved)
        return origin

    @property
    def table(self) -> InverseReachability:
        if self._table is None:
            self._table = load_or_build(self.chain)
        return self._table

    # ------------------------------------------------------------------------------------ queries

    def torso_frames(self, bases: np.ndarray, lifts: np.ndarray) -> np.ndarray:
        """(K, 4, 4) world poses of the torso-lift frame for base poses (K, 3) and lifts (K,)."""
        return _planar(np.asarray(bases, float).reshape(-1, 3), self.X_WO) @ self.chain.torso_in_footprint(lifts)

    def candidates(self, X_WG: RigidTransform, bases: np.ndarray, lifts: np.ndarray, pans: np.ndarray,
                   seed: np.ndarray, *, base_weight: float = BASE_WEIGHT, arm_weights: np.ndarray = ARM_WEIGHTS,
                   local_first: bool = False) -> Candidates:
        """Every solution for the tool at ``X_WG`` from base poses ``bases`` (K, 3) with lifts (K,), at the
        shoulder-pan values ``pans`` ((M,) or (K, M)), as robot vectors based on ``seed``, cheapest first."""
        w = self.world
        t0 = time.perf_counter()
        bases = np.asarray(bases, float).reshape(-1, 3)
        lifts = np.broadcast_to(np.asarray(lifts, float), (len(bases),))
        T = X_WG.GetAsMatrix4() if isinstance(X_WG, RigidTransform) else np.asarray(X_WG, float)
        X_TG = invert(self.torso_frames(bases, lifts)) @ T
        q_arm, valid = self.chain.solve(X_TG, pans)
        k = np.nonzero(valid)[0]
        arm = nearest_turn(q_arm[valid], seed[self.arm], self.continuous)
        Q = np.repeat(np.asarray(seed, float)[None], len(arm), axis=0)
        Q[:, w.base_indices] = bases[k]
        Q[:, w.torso_index] = lifts[k]
        Q[:, self.arm] = arm
        d_base = bases[k] - seed[w.base_indices]
        d_base[:, 2] = wrap_angle(d_base[:, 2])
        cost = np.sum(arm_weights * (arm - seed[self.arm]) ** 2, axis=1) + base_weight * np.sum(d_base ** 2, axis=1)
        if local_first:
            far = (np.hypot(d_base[:, 0], d_base[:, 1]) > LOCAL_BASE) | (np.abs(d_base[:, 2]) > LOCAL_YAW)
            cost = cost + FAR_PENALTY * far
        order = np.argsort(cost, kind="stable")
        self._book(t0)
        return Candidates(Q[order], cost[order])

    def fixed_base(self, X_WG: RigidTransform, base: np.ndarray, lifts: np.ndarray, seed: np.ndarray
                   ) -> Candidates:
        """Solutions with the base at ``base`` (3,), for each lift of ``lifts``, over the whole pan range and
        finely round the seed's own pan (``LOCAL_PANS``): the cheapest is then the nearest solution to the
        seed to a few mrad, as a local program would find it from there."""
        lo, hi = self.chain.lower[0], self.chain.upper[0]
        pans = np.concatenate([self.chain.pan_grid(PAN_SAMPLES), np.clip(seed[self.arm[0]] + LOCAL_PANS, lo, hi)])
        lifts = np.asarray(lifts, float)
        return self.candidates(X_WG, np.repeat(np.asarray(base, float)[None], len(lifts), axis=0), lifts, pans, seed)

    def free_base(self, X_WG: RigidTransform, lifts: np.ndarray, seed: np.ndarray, *, max_bases: int = 300
                  ) -> Candidates:
        """Solutions with the base anywhere the inverse-reachability table proposes for ``X_WG`` (the
        ``max_bases`` proposals nearest the seed's base), for each lift of ``lifts``."""
        w = self.world
        t0 = time.perf_counter()
        lifts = np.atleast_1d(np.asarray(lifts, float))
        torso_z = self.chain.torso_in_footprint(lifts)[:, 2, 3]
        T = X_WG.GetAsMatrix4() if isinstance(X_WG, RigidTransform) else np.asarray(X_WG, float)
        # the table's proposals in the base joints' plane are the base joint values themselves
        props = self.table.propose(invert(self.X_WO) @ T, torso_z, lifts)
        self._book(t0, query=False)  # the table's time; the candidates' query counts itself
        if not len(props):
            return Candidates(np.zeros((0, len(seed))), np.zeros(0))
        bases = props.bases
        d = bases - seed[w.base_indices]
        d[:, 2] = wrap_angle(d[:, 2])
        keep = np.argsort(np.sum(d * d, axis=1), kind="stable")[:max_bases]
        pans = props.pans[keep, None] + np.array([-0.1, 0.0, 0.1])[None]
        return self.candidates(X_WG, bases[keep], props.lifts[keep], pans, seed, local_first=True)

    def keypoints(self, Q: np.ndarray) -> np.ndarray:
        """(L, 6, 3) world points of robot vectors ``Q``: the arm's shoulder, elbow, wrist centre and tool point,
        the base's centre on the floor and a point 0.4 m ahead of it at the torso lift's height."""
        w = self.world
        bases, lifts = Q[:, w.base_indices], Q[:, w.torso_index]
        T = self.torso_frames(bases, lifts)
        P = self.chain.points_in_torso(Q[:, self.arm])
        arm = np.einsum("kij,kpj->kpi", T[:, :3, :3], P) + T[:, None, :3, 3]
        centre = np.stack([bases[:, 0], bases[:, 1], np.zeros(len(Q))], axis=1)
        ahead = centre + np.stack([0.4 * np.cos(bases[:, 2]), 0.4 * np.sin(bases[:, 2]), lifts], axis=1)
        return np.concatenate([arm, centre[:, None], ahead[:, None]], axis=1)

    def keypoint_group(self, contact, carried=None) -> list[int]:
        """Which ``keypoints`` place the robot part of a contact: the upper arm's ends, the forearm's, the
        hand's (a carried object too), or the base's for any other link (base, torso, head, the other arm)."""
        names = (contact.a, contact.b)  # in this order: the group must not depend on hashing
        links = [n.split("/", 1)[1] for n in names if n.startswith("pr2/")]
        if carried is not None and carried.name in names:
            return [2, 3]
        side = self.side
        if not links:
            return [4, 5]
        link = links[0]
        if link.startswith((f"{side}_shoulder", f"{side}_upper_arm")):
            return [0, 1, 4]
        if link.startswith((f"{side}_elbow", f"{side}_forearm")):
            return [1, 2]
        if link.startswith((f"{side}_wrist", f"{side}_gripper")):
            return [2, 3]
        return [4, 5]

    def path(self, X_WG: list[RigidTransform], bases: np.ndarray, lift: float, q_start: np.ndarray, *,
             pan_samples: int = 64, iterations: int = 8) -> tuple[np.ndarray, np.ndarray]:
        """Arm joints along a whole tool path (base poses (N, 3), one torso lift) from ``q_start``: the least
        joint motion over the path, branch by branch consistent.

        Every waypoint is solved over a grid of shoulder-pan values (and the start's pan) in one batch; dynamic
        programming over (pan, upper-arm-roll branch) picks the sequence with the least summed squared joint
        steps (the rolls' steps the short way round), so the branch changes only where it must. Then the pans
        leave the grid: damped Gauss-Newton on the same sum over all the pans at once (its normal equations
        are tridiagonal: a step couples only neighbours), each step accepted only if it lowers the sum with
        every waypoint still solved. Returns (N, 7) joints, whole turns of the rolls taken to follow on from
        ``q_start``, and which waypoints are solved: the prefix up to the first one without a solution."""
        t0 = time.perf_counter()
        N = len(X_WG)
        T = np.stack([X.GetAsMatrix4() for X in X_WG])
        X_TG = invert(self.torso_frames(np.asarray(bases, float).reshape(-1, 3), np.full(N, lift))) @ T
        start = np.asarray(q_start, float)[self.arm]
        lo, hi = self.chain.lower[0], self.chain.upper[0]
        grid = np.sort(np.append(self.chain.pan_grid(pan_samples), np.clip(start[0], lo, hi)))
        out = np.full((N, 7), np.nan)
        ok = np.zeros(N, bool)
        q, valid = self.chain.solve(X_TG, grid)  # (N, M, 2, 7)
        has = valid.reshape(N, -1).any(axis=1)
        reach = N if has.all() else int(np.argmin(has))  # the waypoints before the first without a solution
        if reach == 0:
            return self._booked(out, ok, t0)
        best = self._least_motion(q[:reach].reshape(reach, -1, 7), valid[:reach].reshape(reach, -1), start)
        pans = grid[best // 2]
        qbest = q[:reach].reshape(reach, -1, 7)[np.arange(reach), best]
        qbest = self._polish(X_TG[:reach], pans, best % 2, qbest, start, iterations)
        prev = start
        for i in range(reach):
            prev = out[i] = nearest_turn(qbest[i], prev, self.continuous)
        ok[:reach] = True
        return self._booked(out, ok, t0)

    def _polish(self, X_TG: np.ndarray, pans: np.ndarray, branch: np.ndarray, q: np.ndarray, start: np.ndarray,
                iterations: int) -> np.ndarray:
        """Levenberg-Marquardt over the waypoints' pans (branches held) on the summed squared joint steps."""
        lo, hi = self.chain.lower[0], self.chain.upper[0]
        R = len(pans)
        rows = np.arange(R)
        eps = 1e-6
        damping = 1e-3

        def steps(qq):
            return self._wrapped(qq - np.vstack([start[None], qq[:-1]]))

        r = steps(q)
        cost = float(np.sum(r * r))
        for _ in range(iterations):
            sign = np.where(pans + eps > hi, -1.0, 1.0)
            qs, vs = self.chain.solve(X_TG, np.stack([pans, pans + sign * eps], axis=1))
            J = self._wrapped(qs[rows, 1, branch] - q) / (sign * eps)[:, None]  # (R, 7): d q_i / d pan_i
            J = np.where(vs[rows, 1, branch][:, None], J, 0.0)
            jj = np.sum(J * J, axis=1)
            diag = np.append(2.0 * jj[:-1], jj[-1])  # steps i and i+1 both hold pan i (the last only its own)
            off = -np.sum(J[:-1] * J[1:], axis=1)
            g = np.sum(J * r, axis=1)
            g[:-1] -= np.sum(J[:-1] * r[1:], axis=1)
            improved = False
            for _ in range(6):
                band = np.zeros((2, R))
                band[0, 1:] = off
                band[1] = diag * (1.0 + damping) + 1e-12
                delta = solveh_banded(band, -g)
                trial = np.clip(pans + delta, lo, hi)
                qt, vt = self.chain.solve(X_TG, trial[:, None])
                qt, vt = qt[rows, 0, branch], vt[rows, 0, branch]
                if vt.all():
                    rt = steps(qt)
                    ct = float(np.sum(rt * rt))
                    if ct < cost:
                        pans, q, r, cost, improved = trial, qt, rt, ct, True
                        damping = max(damping * 0.3, 1e-9)
                        break
                damping *= 10.0
            if not improved or np.max(np.abs(delta)) < 1e-9:
                break
        return q

    def _wrapped(self, d: np.ndarray) -> np.ndarray:
        """Joint differences with the continuous rolls' taken the short way round."""
        d = np.array(d, float, copy=True)
        d[..., self.continuous] = wrap_angle(d[..., self.continuous])
        return d

    def _least_motion(self, q: np.ndarray, valid: np.ndarray, start: np.ndarray) -> np.ndarray:
        """Dynamic programming over waypoints' candidate configurations (q (R, S, 7), valid (R, S)): the index
        per waypoint of the sequence from ``start`` with the least summed squared joint steps."""
        R, S = valid.shape
        cost = np.where(valid[0], self._sq_steps(start[None], q[0]), np.inf)
        back = np.zeros((R, S), int)
        for i in range(1, R):
            total = cost[:, None] + self._sq_steps(q[i - 1][:, None], q[i][None])  # (S_prev, S)
            back[i] = np.argmin(total, axis=0)
            cost = np.where(valid[i], total[back[i], np.arange(S)], np.inf)
        states = np.zeros(R, int)
        states[-1] = int(np.argmin(cost))
        for i in range(R - 1, 0, -1):
            states[i - 1] = back[i, states[i]]
        return states

    def _sq_steps(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Summed squared joint differences (last axis the 7 joints), the continuous rolls' the short way round."""
        d = self._wrapped(np.asarray(b) - np.asarray(a))
        return np.nan_to_num(np.sum(d * d, axis=-1), nan=np.inf)

    def _booked(self, out: np.ndarray, ok: np.ndarray, t0: float) -> tuple[np.ndarray, np.ndarray]:
        self._book(t0)
        return out, ok

    def _book(self, t0: float, *, query: bool = True) -> None:
        """The world's closed-form IK count (one per query) and time since ``t0``."""
        self.world.counts.ik_closed_form += int(query)
        self.world.counts.ik_closed_form_s += time.perf_counter() - t0

    def nearest(self, X_WG: RigidTransform, base: np.ndarray, lift: float, q_prev: np.ndarray, *,
                window: float = 0.25, samples: int = 11) -> np.ndarray | None:
        """The solution nearest ``q_prev`` (arm joints, sum of squares) with the base and lift given: pan values
        within ``window`` of ``q_prev``'s, the best refined by a parabola through its neighbours. None when no
        solution lies in the window."""
        pan0 = float(q_prev[self.arm[0]])
        lo, hi = self.chain.lower[0], self.chain.upper[0]
        pans = np.clip(pan0 + np.linspace(-window, window, samples), lo, hi)
        seed = np.asarray(q_prev, float).copy()
        seed[self.world.base_indices] = base
        seed[self.world.torso_index] = lift
        c = self.candidates(X_WG, base[None], np.array([lift]), pans, seed, base_weight=0.0,
                                arm_weights=1.0)
        if not len(c):
            return None
        best, best_cost = c.q[0], c.cost[0]
        h = 2.0 * window / (samples - 1)
        p = float(best[self.arm[0]])
        probe = self.candidates(X_WG, base[None], np.array([lift]), np.clip([p - h, p + h], lo, hi), seed,
                                base_weight=0.0, arm_weights=1.0)
        near = [(float(q[self.arm[0]]), cost) for q, cost in zip(probe.q, probe.cost, strict=True)
                if np.abs(q[self.arm] - best[self.arm]).max() < 4.0 * h + 0.05]
        left = min((cst for pan, cst in near if pan < p - 1e-12), default=None)
        right = min((cst for pan, cst in near if pan > p + 1e-12), default=None)
        if left is not None and right is not None:
            curv = left - 2.0 * best_cost + right
            if curv > 1e-12:
                p_star = float(np.clip(p + 0.5 * h * (left - right) / curv, p - h, p + h))
                fine = self.candidates(X_WG, base[None], np.array([lift]), np.array([p_star]), seed,
                                       base_weight=0.0, arm_weights=1.0)
                if len(fine) and fine.cost[0] < best_cost:
                    best = fine.q[0]
        return best


def _planar(bases: np.ndarray, X_WO: np.ndarray) -> np.ndarray:
    """(K, 4, 4) footprint poses in the world for planar base poses (x, y, yaw) in the ``X_WO`` plane."""
    K = len(bases)
    c, s = np.cos(bases[:, 2]), np.sin(bases[:, 2])
    X = np.repeat(np.eye(4)[None], K, axis=0)
    X[:, 0, 0], X[:, 0, 1], X[:, 1, 0], X[:, 1, 1] = c, -s, s, c
    X[:, 0, 3], X[:, 1, 3] = bases[:, 0], bases[:, 1]
    return X_WO[None] @ X

