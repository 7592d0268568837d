"""Inverse kinematics of the PR2's tool frame, with the base free or fixed, and fast trajectory tracking.

Three ways in, from cheapest to dearest:
- ``track``: a dense tool trajectory with known base poses; each waypoint is a few damped Gauss-Newton steps
  on Drake's Jacobian, warm-started from the previous waypoint (tens of microseconds per step), with a full
  IK solve as fall-back when Newton does not converge.
- ``solve``: one ``pydrake.multibody.inverse_kinematics.InverseKinematics`` program (SNOPT), base fixed or free,
  joint limits respected, first without and, if the answer collides, with a minimum-distance constraint.
- ``reachable``: ``solve`` with the base free and seeds placed behind the target, for "can the robot grasp this".
Every answer is verified by forward kinematics and collision queries on the world; a pose counts as
reached only within the stated tolerances.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import SnoptSolver, Solve, SolverOptions
from scipy.spatial.transform import Rotation, Slerp

from tai_drake.poses import planar, rotation_distance, wrap_angle, yaw_of
from tai_drake.state import BasePose
from tai_drake.world import pr2
from tai_drake.world.planning_world import PlanningWorld

POSITION_TOL = 1e-3  # m: "reached" means within 1 mm ...
ANGLE_TOL = np.deg2rad(1.0)  # ... and 1 degree
BASE_REACH = 1.3  # m: base-free IK keeps the base within this horizontal distance of the target


@dataclass(frozen=True)
class Carried:
    """An object held in the gripper: its pose follows the tool frame, ``X_WO = X_WG X_GO``."""

    name: str
    X_GO: RigidTransform


@dataclass(frozen=True)
class IkResult:
    """An IK answer: the joint positions, or why none was found, with the residual errors and the solve time."""
    success: bool
    q: np.ndarray  # robot-instance position vector
    reason: str = ""
    position_error: float = np.inf
    angle_error: float = np.inf
    solve_time: float = 0.0

    def base(self, world: PlanningWorld) -> BasePose:
        return BasePose.from_array(self.q[world.base_indices])


@dataclass
class TrackResult:
    """Joint path of a tracked tool trajectory with a verdict per waypoint."""

    q: np.ndarray  # (N, n_robot)
    feasible: np.ndarray  # (N,) bool
    reasons: list[str] = field(default_factory=list)

    @property
    def all_feasible(self) -> bool:
        return bool(np.all(self.feasible))

    @property
    def first_failure(self) -> int:
        bad = np.flatnonzero(~self.feasible)
        return int(bad[0]) if len(bad) else -1


class Kinematics:
    """IK and tracking for one arm of the PR2 in a ``PlanningWorld`` (the other arm stays where it is)."""

    max_joint_step = 0.25  # rad of arm joint between consecutive tracked waypoints before continuation
    continuation_steps = 8  # Cartesian substeps of a continuation

    def __init__(self, world: PlanningWorld, side: str | None = None):
        self.world = world
        self.side = side or world.arm
        plant = world.plant
        self.plant = plant
        self.tool = world.tool_frames[self.side]
        off = world._robot_offset
        self._arm = world.arm_indices[self.side]
        self._arm_full_q = off + self._arm
        self._arm_full_v = np.array([plant.GetJointByName(j, world.robot).velocity_start()
                                     for j in pr2.arm_joints(self.side)])
        self._lo = world.q_lower[self._arm]
        self._hi = world.q_upper[self._arm]
        # continuous joints have infinite limits; keep Newton iterates in a sane window
        self._lo = np.where(np.isfinite(self._lo), self._lo, -2 * np.pi)
        self._hi = np.where(np.isfinite(self._hi), self._hi, 2 * np.pi)
        self._snopt = SnoptSolver()
        self._non_robot_geoms = GeometrySet(
            [g for gs in world._geoms_of_object.values() for g in gs]
            + [g for g, k in world._kind.items() if k == "scene"])

    # ------------------------------------------------------------------------------ checks

    def pose_error(self, q: np.ndarray, X_WG: RigidTransform) -> tuple[float, float]:
        X = self.world.tool_pose(self.side, q)
        dp = float(np.linalg.norm(X.translation() - X_WG.translation()))
        da = float(rotation_distance(X.rotation().matrix(), X_WG.rotation().matrix()))
        return dp, da

    def collision_reason(self, q: np.ndarray, carried: Carried | None = None, ignore: Sequence[str] = ()) -> str:
        """Empty when the robot (and what it carries) touches nothing but ``ignore``; else who touches whom."""
        w = self.world
        skip = set(ignore)
        w.set_robot_positions(q)
        if carried is not None:
            w.set_object_pose(carried.name, self.tool.CalcPoseInWorld(w.plant_context) @ carried.X_GO)
            with w.carrying(carried.name, self.side):
                bad = w.robot_contacts(ignore_objects=ignore) + [
                    c for c in w.object_contacts([carried.name], tolerance=2e-3) if not ({c.a, c.b} & skip)]
        else:
            bad = w.robot_contacts(ignore_objects=ignore)
        if not bad:
            return ""
        c = max(bad, key=lambda c: c.depth)
        return f"collision {c.a} - {c.b} ({c.depth * 1000:.1f} mm)"

    def _body_collision(self, reason: str) -> bool:
        """Does a collision reason name a robot link outside the active arm's reaching chain?"""
        links = [part.split("/", 1)[1] for part in reason.replace(" - ", " ").split() if part.startswith("pr2/")]
        arm = (f"{self.side}_upper", f"{self.side}_elbow", f"{self.side}_forearm", f"{self.side}_wrist",
               f"{self.side}_gripper")
        return any(not link.startswith(arm) for link in links)

    def in_limits(self, q: np.ndarray) -> bool:
        w = self.world
        return bool(np.all(q >= w.q_lower - 1e-6) and np.all(q <= w.q_upper + 1e-6))

    # ------------------------------------------------------------------------------ full IK

    def solve(self, X_WG: RigidTransform, *, base: BasePose | None = None, torso: float | None = None,
              q_seed: np.ndarray | None = None, collision_free: bool = True, min_distance: float = 0.005,
              carried: Carried | None = None, position_tol: float = POSITION_TOL,
              angle_tol: float = ANGLE_TOL, restarts: int = 2, rng: np.random.Generator | None = None
              ) -> IkResult:
        """Tool frame at ``X_WG``. ``base`` given: base fixed there (else free); ``torso`` given: fixed."""
        t0 = time.perf_counter()
        try:
            return self._solve(X_WG, t0, base, torso, q_seed, collision_free, min_distance, carried,
                               position_tol, angle_tol, restarts, rng)
        finally:
            self.world.counts.ik_s += time.perf_counter() - t0

    def _solve(self, X_WG, t0, base, torso, q_seed, collision_free, min_distance, carried, position_tol,
               angle_tol, restarts, rng) -> IkResult:
        w = self.world
        q0 = w.robot_positions() if q_seed is None else np.asarray(q_seed, float).copy()
        if base is not None:
            q0[w.base_indices] = base.as_array()
        elif q_seed is None:
            q0[w.base_indices] = self.base_seed(X_WG).as_array()
        if torso is not None:
            q0[w.torso_index] = torso
        seeds = [q0]
        if base is not None:
            rolled = self._rolled_seed(X_WG, base, q0, position_tol)
            if rolled is not None:
                seeds.insert(0, rolled)
        rng = rng or np.random.default_rng(0)
        for _ in range(restarts):
            q = q0.copy()
            q[self._arm] = np.clip(q0[self._arm] + rng.normal(0, 0.5, len(self._arm)), self._lo, self._hi)
            if base is None:
                q[w.base_indices] += rng.normal(0, [0.1, 0.1, 0.3])
            seeds.append(q)
        last = "no solution"
        back_offs = 0
        for attempt, seed in enumerate(seeds):
            # cheap first: Gauss-Newton on the arm alone from this seed
            qn, converged = self._newton(seed, X_WG, iters=20)
            w.counts.ik += 1
            if converged and self.in_limits(qn):
                dp, da = self.pose_error(qn, X_WG)
                if dp <= position_tol and da <= angle_tol:
                    reason = self.collision_reason(qn, carried) if collision_free else ""
                    if not reason:
                        return IkResult(True, qn, "", dp, da, time.perf_counter() - t0)
                    if base is None and back_offs < 3 and self._body_collision(reason):
                        # the base (or the other arm) touches furniture: step back along the heading
                        back_offs += 1
                        q_back = qn.copy()
                        yaw = q_back[w.base_indices[2]]
                        q_back[w.base_indices[:2]] -= 0.12 * np.array([np.cos(yaw), np.sin(yaw)])
                        seeds.append(q_back)
            for with_distance in ((False, True) if collision_free else (False,)):
                if with_distance and attempt > 0:
                    continue  # the distance-constrained solve is dear; once is enough
                q, ok = self._solve_program(X_WG, seed, base is not None, torso, with_distance, min_distance,
                                            carried)
                w.counts.ik += 1
                if not ok:
                    last = "IK did not converge"
                    continue
                dp, da = self.pose_error(q, X_WG)
                if dp > position_tol or da > angle_tol:
                    last = f"IK off target by {dp * 1000:.1f} mm / {np.degrees(da):.1f} deg"
                    continue
                if not self.in_limits(q):
                    last = "joint limits"
                    continue
                if collision_free:
                    reason = self.collision_reason(q, carried)
                    if reason:
                        last = reason
                        seed = q
                        continue
                return IkResult(True, q, "", dp, da, time.perf_counter() - t0)
        return IkResult(False, q0, last, solve_time=time.perf_counter() - t0)

    def _solve_program(self, X_WG, seed, base_fixed, torso, with_distance, min_distance, carried):
        w = self.world
        plant = self.plant
        q_full = plant.GetPositions(w.plant_context).copy()
        off = w._robot_offset
        n = len(seed)
        q_full[off:off + n] = seed
        plant.SetPositions(w.plant_context, q_full)
        ik = InverseKinematics(plant, w.plant_context, with_joint_limits=True)
        qv = ik.q()
        prog = ik.get_mutable_prog()
        free = np.zeros(plant.num_positions(), bool)
        free[self._arm_full_q] = True
        if not base_fixed:
            free[off + w.base_indices] = True
        if torso is None:
            free[off + w.torso_index] = True
        fixed = np.flatnonzero(~free)
        prog.AddBoundingBoxConstraint(q_full[fixed], q_full[fixed], qv[fixed])
        if not base_fixed:
            p = X_WG.translation()
            bx = off + w.base_indices
            prog.AddBoundingBoxConstraint([p[0] - BASE_REACH, p[1] - BASE_REACH, -1e3],
                                          [p[0] + BASE_REACH, p[1] + BASE_REACH, 1e3], qv[bx])
        ik.AddPositionConstraint(self.tool, np.zeros(3), plant.world_frame(),
                                 X_WG.translation() - 2e-4, X_WG.translation() + 2e-4)
        ik.AddOrientationConstraint(self.tool, RigidTransform().rotation(), plant.world_frame(),
                                    X_WG.rotation(), np.deg2rad(0.2))
        weights = np.zeros(plant.num_positions())
        weights[self._arm_full_q] = 1.0
        weights[off + w.base_indices] = 0.5
        prog.AddQuadraticErrorCost(np.diag(weights[free]) * 0.1, q_full[free], qv[free])
        handle = None
        if with_distance:
            # resting objects touch their supports: only robot-vs-world distances matter here
            manager = w.scene_graph.collision_filter_manager(w.sg_context)
            decl = CollisionFilterDeclaration().ExcludeWithin(self._non_robot_geoms)
            if carried is not None:
                decl.ExcludeBetween(GeometrySet(w._geoms_of_object[carried.name]), GeometrySet(w._robot_geoms))
            handle = manager.ApplyTransient(decl)
            ik.AddMinimumDistanceLowerBoundConstraint(min_distance, influence_distance_offset=0.03)
        try:
            if self._snopt.available():
                options = SolverOptions()
                # distance-constrained solves either converge quickly or not at all: cap their effort
                options.SetOption(self._snopt.id(), "Major iterations limit", 120 if with_distance else 300)
                result = self._snopt.Solve(prog, q_full, options)
            else:
                result = Solve(prog, q_full)
        finally:
            if handle is not None:
                w.scene_graph.collision_filter_manager(w.sg_context).RemoveDeclaration(handle)
        q = result.GetSolution(qv)[off:off + n]
        w.set_robot_positions(q)
        return q, result.is_success()

    # ------------------------------------------------------------------------------ seeds, reachability

    def base_seed(self, X_WG: RigidTransform, facing_from: np.ndarray | None = None) -> BasePose:
        """Base pose that puts the nominal (ready) tool pose onto the target, projected to the floor.

        A tool pointing down (a top grasp) leaves the heading free: the wrist roll turns the hand to any
        heading about the vertical. The base then faces the target from ``facing_from`` (x, y: where the
        robot is) when given, else along the tool's z axis; the heading of an x axis pointing down is
        numerical noise and sent the base round to the far side of a table.
        """
        w = self.world
        q = w.q_nominal.copy()
        q[w.base_indices] = 0.0
        X_BG = w.tool_pose(self.side, q)
        X_WB = X_WG @ X_BG.inverse()
        R_WG = X_WG.rotation().matrix()
        if abs(X_WB.rotation().matrix()[2, 2]) > 0.3:  # keep the heading of the approach, on the ground
            yaw = yaw_of(X_WB)
        elif _points_down(R_WG) and facing_from is not None:
            d = X_WG.translation()[:2] - np.asarray(facing_from, float)[:2]
            yaw = float(np.arctan2(d[1], d[0])) if np.hypot(*d) > 1e-6 else yaw_of(X_WB)
        elif _points_down(R_WG):
            yaw = _hand_heading(R_WG)
        else:
            yaw = yaw_of(X_WG)
        # place the base so the ready tool point lands on the target with that heading
        X_flat = planar(0, 0, yaw)
        p = X_WG.translation() - X_flat.rotation().matrix() @ X_BG.translation()
        return BasePose(float(p[0]), float(p[1]), float(wrap_angle(yaw)))

    def reachable(self, X_WG: RigidTransform, *, carried: Carried | None = None,
                  rng: np.random.Generator | None = None, q_seed: np.ndarray | None = None,
                  yaw_offsets: Sequence[float] = (0.0, 0.5, -0.5),
                  back_offs: Sequence[float] = (0.0, 0.2), torso: float | None = None,
                  facing_from: np.ndarray | None = None) -> IkResult:
        """Is there a collision-free base pose and arm configuration with the tool at ``X_WG``?

        Seeds: the base that puts the nominal tool pose on the target, turned by ``yaw_offsets`` and backed
        off along its heading by ``back_offs`` (a seed inside furniture rarely converges out of it).
        ``torso``: hold the torso lift there (else it is free). ``facing_from``: see ``base_seed``.
        """
        w = self.world
        last = IkResult(False, w.robot_positions(), "unreachable")
        b = self.base_seed(X_WG, facing_from)
        X_c = self._unturned(X_WG, b.yaw)
        if X_c is not None:
            # a top grasp turned about the vertical: reach it unturned (the hand's z axis along the heading),
            # then, base fixed there, turn the hand with the wrist roll (``solve`` seeds that)
            for back in back_offs:
                seed = (w.q_nominal if q_seed is None else q_seed).copy()
                seed[w.base_indices] = [b.x - back * np.cos(b.yaw), b.y - back * np.sin(b.yaw), b.yaw]
                res = self.solve(X_c, q_seed=seed, carried=carried, rng=rng, restarts=1, torso=torso)
                if res.success:
                    res = self.solve(X_WG, base=res.base(w), torso=float(res.q[w.torso_index]), q_seed=res.q,
                                     carried=carried, rng=rng, restarts=1)
                    if res.success:
                        return res
                last = res
        for back in back_offs:
            for dyaw in yaw_offsets:
                seed = (w.q_nominal if q_seed is None else q_seed).copy()
                yaw = b.yaw + dyaw
                seed[w.base_indices] = [b.x - back * np.cos(yaw), b.y - back * np.sin(yaw), yaw]
                res = self.solve(X_WG, q_seed=seed, carried=carried, rng=rng, restarts=1, torso=torso)
                if res.success:
                    return res
                last = res
        return last

    def _rolled_seed(self, X_WG: RigidTransform, base: BasePose, q0: np.ndarray, position_tol: float
                     ) -> np.ndarray | None:
        """For a top grasp turned about the vertical away from the base's heading, a seed with the hand
        reached unturned and then turned by the wrist roll (a local solver does not find a half turn of
        the wrist by itself). None when the grasp is not a top grasp or hardly turned."""
        X_c = self._unturned(X_WG, base.yaw)
        if X_c is None:
            return None
        turn = float(wrap_angle(_hand_heading(X_WG.rotation().matrix()) - _hand_heading(X_c.rotation().matrix())))
        wrist = self.world.arm_indices[self.side][6]
        q, converged = self._newton(q0, X_c, iters=30)
        self.world.counts.ik += 1
        if not converged or self.pose_error(q, X_c)[0] > position_tol:
            q, converged = self._solve_program(X_c, q0, True, float(q0[self.world.torso_index]), False, 0.0, None)
            self.world.counts.ik += 1
            if not converged or self.pose_error(q, X_c)[0] > position_tol:
                return None
        for roll in (-turn, turn):
            q_r = q.copy()
            q_r[wrist] += roll
            dp, da = self.pose_error(q_r, X_WG)
            if dp < 1e-3 and da < 1e-2:
                return q_r
        return None

    @staticmethod
    def _unturned(X_WG: RigidTransform, yaw: float, min_turn: float = np.deg2rad(20.0)) -> RigidTransform | None:
        """A top grasp (tool x axis down) turned about its approach axis so that the hand's z axis points
        along ``yaw``, the way the arm reaches down straight ahead; None for other grasps or when the
        grasp is within ``min_turn`` of that already."""
        R = X_WG.rotation().matrix()
        if not _points_down(R):
            return None
        turn = float(wrap_angle(_hand_heading(R) - yaw))
        if abs(turn) <= min_turn:
            return None
        for sign in (1.0, -1.0):
            X_c = RigidTransform(X_WG.rotation() @ RotationMatrix.MakeXRotation(sign * turn), X_WG.translation())
            if abs(wrap_angle(_hand_heading(X_c.rotation().matrix()) - yaw)) < 1e-3:
                return X_c
        return None

    # ------------------------------------------------------------------------------ tracking

    def track(self, X_WG: Sequence[RigidTransform], bases: Sequence[BasePose], torso: float,
              q_start: np.ndarray, *, carried: Carried | None = None, check_collisions: bool = True,
              position_tol: float = 5e-3, angle_tol: float = np.deg2rad(3.0), fallback: bool = True,
              ignore_collisions_with: Sequence[str] = (), stop_at_failure: bool = True) -> TrackResult:
        """Follow a dense tool trajectory with the base at the given poses, warm-starting each waypoint.

        ``stop_at_failure``: a trajectory is judged by its first infeasible waypoint, so by default the
        rest is not tracked (marked infeasible, "not reached") — failing candidates cost little.
        """
        w = self.world
        q = np.asarray(q_start, float).copy()
        out = np.zeros((len(X_WG), len(q)))
        ok = np.zeros(len(X_WG), bool)
        reasons: list[str] = []
        X_prev = self.world.tool_pose(self.side, q) if len(X_WG) else None
        for i, (X, b) in enumerate(zip(X_WG, bases, strict=True)):
            q_prev = q.copy()
            q[w.base_indices] = b.as_array()
            q[w.torso_index] = torso
            q, converged = self._newton(q, X)
            w.counts.ik += 1
            dp, da = self.pose_error(q, X)
            if (not converged or dp > position_tol or da > angle_tol) and fallback:
                res = self.solve(X, base=b, torso=torso, q_seed=q, collision_free=False, restarts=1)
                if res.success:
                    q = res.q
                    dp, da = res.position_error, res.angle_error
            if (dp > 1e-3 or da > np.deg2rad(0.5)) and abs(q[self._arm[5]]) < 1e-4:  # stopped at flex 0
                q, dp, da = self._wrist_flipped(q_prev, X, b, torso, q, dp, da)
            if np.max(np.abs(q[self._arm] - q_prev[self._arm])) > self.max_joint_step:
                q, dp, da = self._continue(q_prev, X_prev, X, b, torso, q, dp, da)
            X_prev = X
            reason = ""
            if dp > position_tol or da > angle_tol:
                reason = f"unreachable ({dp * 1000:.0f} mm, {np.degrees(da):.0f} deg off)"
            elif not self.in_limits(q):
                reason = "joint limits"
            elif check_collisions:
                reason = self.collision_reason(q, carried, ignore_collisions_with)
            out[i] = q
            ok[i] = not reason
            reasons.append(reason)
            if reason and stop_at_failure:
                out[i + 1:] = q
                reasons.extend(["not reached"] * (len(X_WG) - i - 1))
                break
        return TrackResult(out, ok, reasons)

    def converge(self, q_seed: np.ndarray, X_WG: RigidTransform, iters: int = 20) -> tuple[np.ndarray, float, float]:
        """Damped least-squares on the arm from ``q_seed`` (base and torso as in it) toward ``X_WG``: the
        configuration, and its position (m) and angle (rad) errors. For in-between configurations of a path
        whose ends were solved (the wrist turning over), where a warm start from the previous waypoint would
        stop at the joint limit again."""
        q, _ = self._newton(np.asarray(q_seed, float), X_WG, iters=iters)
        self.world.counts.ik += 1
        dp, da = self.pose_error(q, X_WG)
        return q, dp, da

    def _wrist_flipped(self, q_prev, X, base, torso, q, dp, da):
        """A waypoint lost at the wrist's straight stop (flex 0, where the forearm and wrist rolls align):
        the same hand pose has a second wrist solution, forearm roll + pi, flex mirrored, wrist roll - pi (or the
        other way round)
        (the PR2's wrist axes meet in a point). Tracking goes on from there when it reaches the pose; at
        flex ~0 the two rolls turning against each other keep the hand still while the wrist turns over."""
        seed = q_prev.copy()
        fr, wf, wr = self._arm[4], self._arm[5], self._arm[6]
        turn = -np.pi if seed[fr] > 0 else np.pi  # toward 0: the rolls stay inside the iterates' window
        seed[fr] += turn
        seed[wf] = -seed[wf]
        seed[wr] -= turn
        seed[self.world.base_indices] = base.as_array()
        seed[self.world.torso_index] = torso
        q_flip, _ = self._newton(seed, X, iters=20)
        self.world.counts.ik += 1
        dp_f, da_f = self.pose_error(q_flip, X)
        if dp_f < dp and da_f <= max(da, np.deg2rad(3.0)) and self.in_limits(q_flip):
            return q_flip, dp_f, da_f
        return q, dp, da

    def _continue(self, q_prev, X_prev, X, base, torso, q_jump, dp_jump, da_jump):
        """A waypoint whose solution jumped (an IK branch switch, or the wrist passing its singularity):
        walk to it from the previous configuration in small Cartesian steps instead, and keep the
        continuous solution when it reaches the pose. A jump left in the path would be executed as a
        fast joint-space swing that takes the gripper off its path (with a door in hand: against the hinge)."""
        n = self.continuation_steps
        q = q_prev.copy()
        q[self.world.base_indices] = base.as_array()
        q[self.world.torso_index] = torso
        p0, p1 = X_prev.translation(), X.translation()
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([X_prev.rotation().matrix(),
                                                                 X.rotation().matrix()])))
        for s in np.linspace(0.0, 1.0, n + 1)[1:]:
            target = RigidTransform(RotationMatrix(slerp([s]).as_matrix()[0]), (1 - s) * p0 + s * p1)
            q, _ = self._newton(q, target, iters=20)
            self.world.counts.ik += 1
        dp, da = self.pose_error(q, X)
        if (dp <= max(dp_jump, 1e-3) + 1e-4 and da <= max(da_jump, np.deg2rad(0.5)) + 1e-4
                and np.max(np.abs(q[self._arm] - q_prev[self._arm]))
                < np.max(np.abs(q_jump[self._arm] - q_prev[self._arm]))):
            return q, dp, da
        return q_jump, dp_jump, da_jump

    def _newton(self, q: np.ndarray, X_WG: RigidTransform, iters: int = 12, damping: float = 1e-3
                ) -> tuple[np.ndarray, bool]:
        """Damped least-squares steps on the arm joints toward the tool pose; joint limits by clipping."""
        w = self.world
        plant = self.plant
        q = q.copy()
        for _ in range(iters):
            w.set_robot_positions(q)
            X = self.tool.CalcPoseInWorld(w.plant_context)
            dp = X_WG.translation() - X.translation()
            R_err = X_WG.rotation().matrix() @ X.rotation().matrix().T
            dw = _rotvec(R_err)
            if np.linalg.norm(dp) < 2e-4 and np.linalg.norm(dw) < 2e-3:
                return q, True
            J = plant.CalcJacobianSpatialVelocity(
                w.plant_context, JacobianWrtVariable.kV, self.tool, np.zeros(3),
                plant.world_frame(), plant.world_frame())[:, self._arm_full_v]
            err = np.concatenate([dw, dp])
            JJt = J @ J.T + damping * np.eye(6)
            dq = J.T @ np.linalg.solve(JJt, err)
            step = np.max(np.abs(dq))
            if step > 0.4:
                dq *= 0.4 / step
            q[self._arm] = np.clip(q[self._arm] + dq, self._lo, self._hi)
        w.set_robot_positions(q)
        X = self.tool.CalcPoseInWorld(w.plant_context)
        return q, bool(np.linalg.norm(X_WG.translation() - X.translation()) < 1e-3)


def _rotvec(R: np.ndarray) -> np.ndarray:
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    if angle < 1e-9:
        return np.zeros(3)
    axis = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = np.linalg.norm(axis)
    if s < 1e-9:  # angle ~ pi
        return Rotation.from_matrix(R).as_rotvec()
    return axis / s * angle


def _points_down(R_WG: np.ndarray) -> bool:
    """A top grasp: the tool's approach (x) axis within ~45 deg of vertical."""
    return bool(abs(R_WG[2, 0]) > 0.7)


def _hand_heading(R_WG: np.ndarray) -> float:
    """Heading of the tool's z axis on the ground: where a hand reaching down straight ahead points it."""
    return float(np.arctan2(R_WG[1, 2], R_WG[0, 2]))
