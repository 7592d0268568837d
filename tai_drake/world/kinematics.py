"""Inverse kinematics of the PR2's tool frame, with the base free or fixed, and trajectory tracking.

One seam, two solvers (``Kinematics(world, solver=...)``, the scenario's ``planner.ik``):

- ``closed_form`` (default): the arm's closed form (``closed_form_ik``) gives every solution at once; with the
  base free, the inverse-reachability table proposes where the base may stand. Candidates are taken cheapest
  first (the cost Drake's program would minimise) and the first one that passes the checks below wins.
- ``drake``: ``InverseKinematics`` programs solved by SNOPT from several seeds (``drake_ik``), the reference.

Whichever answers, a configuration is accepted only after forward kinematics on the plant puts the tool
within the stated tolerances, it is within the joint limits, and SceneGraph finds no collision: nothing is
taken on the closed form's word alone. ``track`` follows a dense tool path waypoint by waypoint, each taking the
solution nearest the previous one; where none is exact it falls back to damped Gauss-Newton steps.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation, Slerp

from tai_drake.poses import planar, rotation_distance, wrap_angle, yaw_of
from tai_drake.state import BasePose
from tai_drake.world.closed_form_ik import Candidates, ClosedFormIK
from tai_drake.world.contacts import Contact, Interrupted
from tai_drake.world.drake_ik import DrakeIK, hand_heading, newton, points_down
from tai_drake.world.failures import Failure, FailureKind, describe
from tai_drake.world.ik_results import ANGLE_TOL, POSITION_TOL, Carried, IkResult, TrackResult
from tai_drake.world.planning_world import PlanningWorld

__all__ = ["ANGLE_TOL", "POSITION_TOL", "SOLVERS", "Carried", "IkResult", "Interrupted", "Kinematics", "TrackResult"]

SOLVERS = ("closed_form", "drake")
TRACKERS = ("newton", "closed_form")  # waypoint to waypoint by Gauss-Newton, or the whole path in closed form
MAX_CHECKS = 64  # collision checks of one closed-form query before it reports the best candidate's collision
CLEARANCE_CHECKS = 8  # more candidates checked for one with the asked clearance after the first free one
# candidates this alike (rad of any arm joint, m and rad of the base) count as one when choosing which to check
_ARM_CELL, _BASE_CELL, _YAW_CELL = 0.1, 0.03, 0.1


class Kinematics:
    """IK and tracking for one arm of the PR2 in a ``PlanningWorld`` (the other arm stays where it is)."""

    max_joint_step = 0.25  # rad of arm joint between consecutive tracked waypoints before continuation
    continuation_steps = 8  # Cartesian substeps of a continuation

    def __init__(self, world: PlanningWorld, side: str | None = None, *, solver: str = "closed_form",
                 tracking: str = "newton"):
        if solver not in SOLVERS:
            raise ValueError(f"unknown IK solver {solver!r}; known: {', '.join(SOLVERS)}")
        if tracking not in TRACKERS or (tracking == "closed_form" and solver != "closed_form"):
            raise ValueError(f"unknown tracking {tracking!r} for solver {solver!r}; known: newton, and closed_form "
                             "with the closed-form solver")
        self.tracking = tracking
        self.world = world
        self.side = side or world.arm
        self.solver = solver
        plant = world.plant
        self.plant = plant
        self.tool = world.tool_frames[self.side]
        self.arm_indices = world.arm_indices[self.side]
        self.arm_velocity_indices = world.arm_velocity_indices(self.side)
        lo, hi = world.q_lower[self.arm_indices], world.q_upper[self.arm_indices]
        # continuous joints have infinite limits; keep Newton iterates in a sane window
        self.newton_lower = np.where(np.isfinite(lo), lo, -2 * np.pi)
        self.newton_upper = np.where(np.isfinite(hi), hi, 2 * np.pi)
        self.drake = DrakeIK(self)
        self.closed_form = ClosedFormIK(world, self.side) if solver == "closed_form" else None

    def set_interrupt(self, interrupt: Callable[[], bool] | None) -> None:
        """From now on ``solve``, ``reachable``, ``track`` and every geometry query of the world raise
        ``Interrupted`` whenever ``interrupt()`` is true (None: never): a caller's deadline ends a long
        realisation at its next query (``PlanningWorld.set_interrupt``)."""
        self.world.set_interrupt(interrupt)

    def _check_interrupt(self) -> None:
        self.world.check_interrupt()

    # ------------------------------------------------------------------------------ checks

    def pose_error(self, q: np.ndarray, X_WG: RigidTransform) -> tuple[float, float]:
        X = self.world.tool_pose(self.side, q)
        dp = float(np.linalg.norm(X.translation() - X_WG.translation()))
        da = float(rotation_distance(X.rotation().matrix(), X_WG.rotation().matrix()))
        return dp, da

    def collision_reason(self, q: np.ndarray, carried: Carried | None = None, ignore: Sequence[str] = ()) -> str:
        """Empty when the robot (and what it carries) touches nothing but ``ignore``; else who touches whom."""
        return describe(self.collision_failure(q, carried, ignore))

    def collision_failure(self, q: np.ndarray, carried: Carried | None = None, ignore: Sequence[str] = ()
                          ) -> Failure | None:
        """``collision_reason`` as a typed value: the deepest contact's two bodies and depth, or None."""
        c = self.deepest_collision(q, carried, ignore)
        return None if c is None else Failure.collision(c.a, c.b, c.depth)

    def deepest_collision(self, q: np.ndarray, carried: Carried | None = None, ignore: Sequence[str] = ()
                          ) -> Contact | None:
        """The deepest contact of the robot (and what it carries) with anything but ``ignore``, or None."""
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
        return max(bad, key=lambda c: c.depth) if bad else None

    def body_collision(self, failure: Failure | None) -> bool:
        """Does a collision involve a robot link outside the active arm's reaching chain?"""
        links = () if failure is None else failure.robot_links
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
        """Tool frame at ``X_WG``. ``base`` given: base fixed there (else free); ``torso`` given: fixed.

        Closed form: with the base fixed, the collision-free solution nearest the seed (preferring one whose body
        keeps ``min_distance``); with the base free, the candidates of the inverse-reachability table
        (``reachable``). ``restarts`` and ``rng`` steer Drake's multi-seed solve only (the closed form draws
        nothing)."""
        self._check_interrupt()
        if self.closed_form is None:
            return self.drake.solve(X_WG, base, torso, q_seed, collision_free, min_distance, carried,
                                    position_tol, angle_tol, restarts, rng)
        w = self.world
        seed = w.robot_positions() if q_seed is None else np.asarray(q_seed, float).copy()
        if base is not None:
            seed[w.base_indices] = base.as_array()
        elif q_seed is None:
            seed[w.base_indices] = self.base_seed(X_WG).as_array()
        lifts = self._lifts(seed[w.torso_index] if torso is None else torso, free=torso is None)
        if torso is not None:
            seed[w.torso_index] = torso
        if base is None:
            cands = self.closed_form.free_base(X_WG, lifts, seed)
            return self._first_acceptable(cands, X_WG, seed, collision_free, carried, position_tol, angle_tol,
                                          min_distance)
        cands = self.closed_form.fixed_base(X_WG, seed[w.base_indices], lifts, seed)
        return self._first_acceptable(cands, X_WG, seed, collision_free, carried, position_tol, angle_tol,
                                      min_distance)

    def reachable(self, X_WG: RigidTransform, *, carried: Carried | None = None,
                  rng: np.random.Generator | None = None, q_seed: np.ndarray | None = None,
                  yaw_offsets: Sequence[float] = (0.0, 0.5, -0.5),
                  back_offs: Sequence[float] = (0.0, 0.2), torso: float | None = None,
                  facing_from: np.ndarray | None = None, clearance: float = 0.005,
                  clearance_checks: int = CLEARANCE_CHECKS) -> IkResult:
        """Is there a collision-free base pose and arm configuration with the tool at ``X_WG``?

        The answer nearest (in the IK cost) the base that puts the nominal tool pose on the target, facing it
        from ``facing_from`` for a top grasp (``base_seed``). ``torso``: hold the torso lift there (else it is
        free). ``yaw_offsets`` and ``back_offs`` are the seeds of Drake's program (``drake_ik``), which needs
        several to find what the closed form enumerates.
        """
        self._check_interrupt()
        if self.closed_form is None:
            return self.drake.reachable(X_WG, carried, rng, q_seed, yaw_offsets, back_offs, torso, facing_from)
        w = self.world
        seed = (w.q_nominal if q_seed is None else q_seed).copy()
        seed[w.base_indices] = self.base_seed(X_WG, facing_from).as_array()
        if torso is not None:
            seed[w.torso_index] = torso
        lifts = self._lifts(seed[w.torso_index], free=torso is None)
        cands = self.closed_form.free_base(X_WG, lifts, seed)
        return self._first_acceptable(cands, X_WG, seed, True, carried, POSITION_TOL, ANGLE_TOL, clearance,
                                      clearance_checks)

    def _lifts(self, torso: float, *, free: bool) -> np.ndarray:
        """The torso lifts a closed-form query tries: the given one, and when the torso is free the usual
        working heights after it."""
        if not free:
            return np.array([torso])
        others = [t for t in (0.0, 0.1, 0.2, 0.31) if abs(t - torso) > 0.02]
        return np.array([torso] + others)

    def _first_acceptable(self, cands: Candidates, X_WG: RigidTransform, seed: np.ndarray, collision_free: bool,
                          carried: Carried | None, position_tol: float, angle_tol: float, clearance: float,
                          clearance_checks: int = CLEARANCE_CHECKS) -> IkResult:
        """The cheapest candidate that reaches the pose on the plant, within the limits and (if asked)
        collision free; at most ``MAX_CHECKS`` collision queries. Of the collision-free ones, the first whose
        body and upper arm keep ``clearance`` from everything (``_clearance``) among the next
        ``clearance_checks`` (a base 0.1 mm from a table is free, but the next motion's interpolated steps
        graze it), else the first.

        A candidate whose colliding link sits deep in something condemns the candidates that hold that link
        (its end points) within half the depth of where it was: they are not checked. Alike candidates are
        checked once. So the checks spread over the solution set instead of re-checking near-copies of a
        colliding configuration (a lid grasped at the table's edge: hundreds of cheap solutions put the
        forearm in the table, the free ones lie further down the list)."""
        w = self.world
        if not len(cands):
            return IkResult(False, seed, Failure(FailureKind.UNREACHABLE, detail="no arm configuration within the joint limits"))
        Q = _representatives(cands, self.arm_indices, w.base_indices)
        if not collision_free:
            for q in Q[:MAX_CHECKS]:
                dp, da = self.pose_error(q, X_WG)
                if dp <= position_tol and da <= angle_tol and self.in_limits(q):
                    return IkResult(True, q, None, dp, da)
            return IkResult(False, seed, Failure(FailureKind.UNREACHABLE, detail="the plant disagrees with the closed form"))
        points = None  # the candidates' keypoints, computed at the first deep collision (most queries have none)
        pruned = np.zeros(len(Q), bool)
        first_failure, checks, free = None, 0, None
        for i, q in enumerate(Q):
            if pruned[i]:
                continue
            if checks >= MAX_CHECKS or (free is not None and checks >= free[0] + clearance_checks):
                break
            dp, da = self.pose_error(q, X_WG)
            if dp > position_tol or da > angle_tol or not self.in_limits(q):
                continue  # the closed form and the plant disagree: never accepted
            checks += 1
            hit = self.deepest_collision(q, carried)
            if hit is None:
                if clearance <= 0.0 or self._clearance(q, carried, clearance) >= clearance:
                    return IkResult(True, q, None, dp, da)
                free = free or (checks, IkResult(True, q, None, dp, da))
                continue
            first_failure = first_failure or Failure.collision(hit.a, hit.b, hit.depth)
            if hit.depth > 0.005:
                if points is None:
                    points = self.closed_form.keypoints(Q)
                group = self.closed_form.keypoint_group(hit, carried)
                moved = np.linalg.norm(points[:, group] - points[i, group], axis=-1).max(axis=1)
                pruned |= moved < 0.5 * hit.depth
        if free is not None:
            return free[1]
        return IkResult(False, seed, first_failure or Failure(FailureKind.UNREACHABLE))

    def _clearance(self, q: np.ndarray, carried: Carried | None, cap: float) -> float:
        """The distance of the robot's body and upper arm (not the hand, which works where the task is) to
        everything but the robot at ``q``, capped at ``cap``."""
        w = self.world
        w.set_robot_positions(q)
        return w.body_clearance_of_arm(self.side, cap)

    def solve_in_base_box(self, X_WG: RigidTransform, q_seed: np.ndarray, torso: float, base_lo: np.ndarray,
                          base_hi: np.ndarray, base_ref: np.ndarray, carried: Carried | None, *,
                          min_distance: float = 0.005,
                          deviation: tuple[float, float, float, float] | None = None) -> np.ndarray | None:
        """Tool at ``X_WG`` with the base inside a box and pulled toward ``base_ref``, a minimum distance to the
        scene: Drake's program (``DrakeIK.solve_in_box``; the closed form cannot express the distance
        constraint). ``deviation`` = (position box, angle cone, their weights): the tool may leave the pose by
        that much. The answer is verified on the plant (pose within 1 mm / 1 deg, or within the deviation
        box; joint limits; no collision, the carried object placed); ``None`` if it fails."""
        q = self.drake.solve_in_box(X_WG, q_seed, torso, base_lo, base_hi, base_ref, carried, min_distance,
                                    deviation)
        dp, da = self.pose_error(q, X_WG)
        if deviation is not None:
            p_err = np.abs(self.world.tool_pose(self.side, q).translation() - X_WG.translation()).max()
            far = p_err > deviation[0] + 1e-3 or da > deviation[1] + np.deg2rad(1.0)
        else:
            far = dp > 1e-3 or da > np.deg2rad(1.0)
        if far or not self.in_limits(q) or self.collision_reason(q, carried):
            return None
        return q

    # ------------------------------------------------------------------------------ seeds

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
        elif points_down(R_WG) and facing_from is not None:
            d = X_WG.translation()[:2] - np.asarray(facing_from, float)[:2]
            yaw = float(np.arctan2(d[1], d[0])) if np.hypot(*d) > 1e-6 else yaw_of(X_WB)
        elif points_down(R_WG):
            yaw = hand_heading(R_WG)
        else:
            yaw = yaw_of(X_WG)
        # place the base so the ready tool point lands on the target with that heading
        X_flat = planar(0, 0, yaw)
        p = X_WG.translation() - X_flat.rotation().matrix() @ X_BG.translation()
        return BasePose(float(p[0]), float(p[1]), float(wrap_angle(yaw)))

    # ------------------------------------------------------------------------------ tracking

    def track(self, X_WG: Sequence[RigidTransform], bases: Sequence[BasePose], torso: float,
              q_start: np.ndarray, *, carried: Carried | None = None, check_collisions: bool = True,
              position_tol: float = 5e-3, angle_tol: float = np.deg2rad(3.0), fallback: bool = True,
              ignore_collisions_with: Sequence[str] = (), stop_at_failure: bool = True) -> TrackResult:
        """Follow a dense tool trajectory with the base at the given poses, each waypoint from the last.

        ``tracking="closed_form"``: the whole path is solved at once, with the least joint motion over it
        (``ClosedFormIK.path``); a waypoint whose solution the plant does not confirm, or that lies more than a
        joint step from the configuration before it, is tracked by Gauss-Newton instead (as every waypoint is
        with ``tracking="newton"``). ``stop_at_failure``: a trajectory is judged by its first infeasible
        waypoint, so by default the rest is not tracked (marked infeasible, "not reached") — failing
        candidates cost little.
        """
        self._check_interrupt()
        w = self.world
        q = np.asarray(q_start, float).copy()
        out = np.zeros((len(X_WG), len(q)))
        ok = np.zeros(len(X_WG), bool)
        failures: list[Failure | None] = []
        X_prev = self.world.tool_pose(self.side, q) if len(X_WG) else None
        planned = None
        if self.tracking == "closed_form" and len(X_WG) > 1:
            planned = self.closed_form.path(list(X_WG), np.array([b.as_array() for b in bases]), torso, q)
        for i, (X, b) in enumerate(zip(X_WG, bases, strict=True)):
            q_prev = q.copy()
            q[w.base_indices] = b.as_array()
            q[w.torso_index] = torso
            step = self._planned(planned, i, q, q_prev, X)
            if step is None:
                step = self._next_waypoint(q, q_prev, X_prev, X, b, torso, position_tol, angle_tol, fallback)
            q, dp, da = step
            X_prev = X
            failure = None
            if dp > position_tol or da > angle_tol:
                failure = Failure(FailureKind.UNREACHABLE, offset=(dp, da))
            elif not self.in_limits(q):
                failure = Failure(FailureKind.JOINT_LIMITS)
            elif check_collisions:
                failure = self.collision_failure(q, carried, ignore_collisions_with)
            out[i] = q
            ok[i] = failure is None
            failures.append(failure)
            if failure is not None and stop_at_failure:
                out[i + 1:] = q
                failures.extend([Failure(FailureKind.NOT_REACHED)] * (len(X_WG) - i - 1))
                break
        return TrackResult(out, ok, failures)

    def _planned(self, planned, i: int, q: np.ndarray, q_prev: np.ndarray, X: RigidTransform):
        """Waypoint ``i`` of a path solved whole, when it has a solution within a joint step of the one before
        and the plant confirms the pose; else None."""
        if planned is None or not planned[1][i]:
            return None
        arm = planned[0][i]
        if np.max(np.abs(arm - q_prev[self.arm_indices])) > self.max_joint_step:
            return None
        q = q.copy()
        q[self.arm_indices] = arm
        dp, da = self.pose_error(q, X)
        if dp > POSITION_TOL or da > ANGLE_TOL:
            return None
        return q, dp, da

    def _next_waypoint(self, q, q_prev, X_prev, X, b, torso, position_tol, angle_tol, fallback):
        """One tracked waypoint: damped Gauss-Newton from the previous one (the least joint motion to first
        order; a pose just out of reach is approached as closely as the tolerances allow); where it does not
        converge, the full ``solve`` from there; the wrist turned over or a continuation where it jumps."""
        q, converged = newton(self, q, X)
        dp, da = self.pose_error(q, X)
        flip_first = self.closed_form is not None  # the closed form's solve always answers: turn over first
        if flip_first and (dp > 1e-3 or da > np.deg2rad(0.5)) and abs(q[self.arm_indices[5]]) < 1e-4:
            q, dp, da = self._wrist_flipped(q_prev, X, b, torso, q, dp, da)
            converged = converged or (dp <= 1e-3 and da <= np.deg2rad(0.5))
        if (not converged or dp > position_tol or da > angle_tol) and fallback:
            res = self.solve(X, base=b, torso=torso, q_seed=q, collision_free=False, restarts=1)
            if res.success:
                q = res.q
                dp, da = res.position_error, res.angle_error
        if (dp > 1e-3 or da > np.deg2rad(0.5)) and abs(q[self.arm_indices[5]]) < 1e-4:  # stopped at flex 0
            q, dp, da = self._wrist_flipped(q_prev, X, b, torso, q, dp, da)
        if np.max(np.abs(q[self.arm_indices] - q_prev[self.arm_indices])) > self.max_joint_step:
            q, dp, da = self._continue(q_prev, X_prev, X, b, torso, q, dp, da)
        return q, dp, da

    def converge(self, q_seed: np.ndarray, X_WG: RigidTransform, iters: int = 20) -> tuple[np.ndarray, float, float]:
        """The configuration nearest ``q_seed`` (base and torso as in it) with the tool at ``X_WG``, and its
        position (m) and angle (rad) errors: the exact one when the closed form has one, else damped least
        squares from the seed. For in-between configurations of a path whose ends were solved (the wrist
        turning over), where a warm start from the previous waypoint would stop at the joint limit again."""
        q_seed = np.asarray(q_seed, float)
        w = self.world
        if self.closed_form is not None:
            qc = self.closed_form.nearest(X_WG, q_seed[w.base_indices], float(q_seed[w.torso_index]), q_seed,
                                          window=0.5, samples=21)
            if qc is not None:
                dp, da = self.pose_error(qc, X_WG)
                if dp <= POSITION_TOL and da <= ANGLE_TOL:
                    return qc, dp, da
        q, _ = newton(self, q_seed, X_WG, iters=iters)
        dp, da = self.pose_error(q, X_WG)
        return q, dp, da

    def _wrist_flipped(self, q_prev, X, base, torso, q, dp, da):
        """A waypoint lost at the wrist's straight stop (flex 0, where the forearm and wrist rolls align):
        the same hand pose has a second wrist solution, forearm roll + pi, flex mirrored, wrist roll - pi (or the
        other way round)
        (the PR2's wrist axes meet in a point). Tracking goes on from there when it reaches the pose; at
        flex ~0 the two rolls turning against each other keep the hand still while the wrist turns over."""
        seed = q_prev.copy()
        fr, wf, wr = self.arm_indices[4], self.arm_indices[5], self.arm_indices[6]
        turn = -np.pi if seed[fr] > 0 else np.pi  # toward 0: the rolls stay inside the iterates' window
        seed[fr] += turn
        seed[wf] = -seed[wf]
        seed[wr] -= turn
        seed[self.world.base_indices] = base.as_array()
        seed[self.world.torso_index] = torso
        q_flip, _ = newton(self, seed, X, iters=20)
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
            q, _ = newton(self, q, target, iters=20)
        dp, da = self.pose_error(q, X)
        if (dp <= max(dp_jump, 1e-3) + 1e-4 and da <= max(da_jump, np.deg2rad(0.5)) + 1e-4
                and np.max(np.abs(q[self.arm_indices] - q_prev[self.arm_indices]))
                < np.max(np.abs(q_jump[self.arm_indices] - q_prev[self.arm_indices]))):
            return q, dp, da
        return q_jump, dp_jump, da_jump


def _representatives(cands: Candidates, arm: np.ndarray, base: np.ndarray) -> np.ndarray:
    """The cheapest candidate of each cell of alike candidates, cheapest cells first: collision checks spread
    over the solution set instead of re-checking near-copies of a colliding configuration."""
    Q = cands.q
    key = np.concatenate([np.round(Q[:, arm] / _ARM_CELL), np.round(Q[:, base[:2]] / _BASE_CELL),
                          np.round(wrap_angle(Q[:, base[2:]]) / _YAW_CELL)], axis=1).astype(np.int64)
    # one integer per cell (a random-odd-multiplier hash: 1-D unique is ~10x faster than rows)
    mix = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9, 0xD6E8FEB86659FD93,
                    0xFF51AFD7ED558CCD, 0xC4CEB9FE1A85EC53, 0x2545F4914F6CDD1D, 0x9FB21C651E98DF25,
                    0xA0761D6478BD642F, 0xE7037ED1A0B428DB], dtype=np.uint64)[:key.shape[1]]
    with np.errstate(over="ignore"):
        h = (key.astype(np.uint64) * mix).sum(axis=1)
    _, first = np.unique(h, return_index=True)
    return Q[np.sort(first)]
