"""Drake's ``InverseKinematics`` (SNOPT) for the PR2's tool frame: the reference solver and the fall-back.

The closed form (``closed_form_ik``) answers the queries it can express; this module answers every query
with a nonlinear program instead, from several seeds: the planner's ``ik: drake`` option, and the programs
with costs and constraints the closed form cannot express (the adaptation's chained step with the base
confined to a box and a minimum-distance constraint). ``newton`` is the damped least-squares step the
tracking uses where a waypoint has no exact solution.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import SnoptSolver, Solve, SolverOptions
from scipy.linalg import lapack
from scipy.spatial.transform import Rotation

from tai_drake.poses import wrap_angle
from tai_drake.state import BasePose
from tai_drake.world.failures import Failure, FailureKind
from tai_drake.world.ik_results import ANGLE_TOL, POSITION_TOL, Carried, IkResult

if TYPE_CHECKING:
    from tai_drake.world.kinematics import Kinematics

BASE_REACH = 1.3  # m: base-free IK keeps the base within this horizontal distance of the target


class DrakeIK:
    """Multi-seed ``InverseKinematics`` programs for one arm (the checks are the ``Kinematics``' own)."""

    def __init__(self, kin: Kinematics):
        self.kin = kin
        self.world = kin.world
        self._snopt = SnoptSolver()

    # ------------------------------------------------------------------------------------- solve

    def solve(self, X_WG, base, torso, q_seed, collision_free, min_distance, carried, position_tol, angle_tol,
              restarts, rng) -> IkResult:
        kin, w = self.kin, self.world
        t0 = time.perf_counter()
        q0 = w.robot_positions() if q_seed is None else np.asarray(q_seed, float).copy()
        if base is not None:
            q0[w.base_indices] = base.as_array()
        elif q_seed is None:
            q0[w.base_indices] = kin.base_seed(X_WG).as_array()
        if torso is not None:
            q0[w.torso_index] = torso
        seeds = [q0]
        if base is not None:
            rolled = self._rolled_seed(X_WG, base, q0, position_tol)
            if rolled is not None:
                seeds.insert(0, rolled)
        rng = rng or np.random.default_rng(0)
        arm = kin.arm_indices
        for _ in range(restarts):
            q = q0.copy()
            q[arm] = np.clip(q0[arm] + rng.normal(0, 0.5, len(arm)), kin.newton_lower, kin.newton_upper)
            if base is None:
                q[w.base_indices] += rng.normal(0, [0.1, 0.1, 0.3])
            seeds.append(q)
        last = Failure(FailureKind.NO_SOLUTION)
        back_offs = 0
        for attempt, seed in enumerate(seeds):
            # cheap first: Gauss-Newton on the arm alone from this seed
            qn, converged = newton(kin, seed, X_WG, iters=20)
            if converged and kin.in_limits(qn):
                dp, da = kin.pose_error(qn, X_WG)
                if dp <= position_tol and da <= angle_tol:
                    hit = kin.collision_failure(qn, carried) if collision_free else None
                    if hit is None:
                        return IkResult(True, qn, None, dp, da, time.perf_counter() - t0)
                    if base is None and back_offs < 3 and kin.body_collision(hit):
                        # the base (or the other arm) touches furniture: step back along the heading
                        back_offs += 1
                        q_back = qn.copy()
                        yaw = q_back[w.base_indices[2]]
                        q_back[w.base_indices[:2]] -= 0.12 * np.array([np.cos(yaw), np.sin(yaw)])
                        seeds.append(q_back)
            for with_distance in ((False, True) if collision_free else (False,)):
                if with_distance and attempt > 0:
                    continue  # the distance-constrained solve is dear; once is enough
                q, ok = self.solve_program(X_WG, seed, base is not None, torso, with_distance, min_distance,
                                           carried)
                if not ok:
                    last = Failure(FailureKind.NOT_CONVERGED)
                    continue
                dp, da = kin.pose_error(q, X_WG)
                if dp > position_tol or da > angle_tol:
                    last = Failure(FailureKind.OFF_TARGET, offset=(dp, da))
                    continue
                if not kin.in_limits(q):
                    last = Failure(FailureKind.JOINT_LIMITS)
                    continue
                if collision_free:
                    hit = kin.collision_failure(q, carried)
                    if hit is not None:
                        last = hit
                        seed = q
                        continue
                return IkResult(True, q, None, dp, da, time.perf_counter() - t0)
        return IkResult(False, q0, last, solve_time=time.perf_counter() - t0)

    def solve_program(self, X_WG, seed, base_fixed, torso, with_distance, min_distance, carried):
        """One ``InverseKinematics`` program from ``seed``: the tool at ``X_WG`` (0.2 mm, 0.2 deg), the arm
        (and the base unless ``base_fixed``, the torso unless given) free, the quadratic cost to the seed."""
        kin, w = self.kin, self.world
        t0 = time.perf_counter()
        plant = w.plant
        ik, qv, q_full, sl = _program(w, seed)
        prog = ik.get_mutable_prog()
        free = np.zeros(plant.num_positions(), bool)
        free[sl.start + kin.arm_indices] = True
        if not base_fixed:
            free[sl.start + w.base_indices] = True
        if torso is None:
            free[sl.start + w.torso_index] = True
        fixed = np.flatnonzero(~free)
        prog.AddBoundingBoxConstraint(q_full[fixed], q_full[fixed], qv[fixed])
        if not base_fixed:
            p = X_WG.translation()
            prog.AddBoundingBoxConstraint([p[0] - BASE_REACH, p[1] - BASE_REACH, -1e3],
                                          [p[0] + BASE_REACH, p[1] + BASE_REACH, 1e3], qv[sl.start + w.base_indices])
        ik.AddPositionConstraint(kin.tool, np.zeros(3), plant.world_frame(),
                                 X_WG.translation() - 2e-4, X_WG.translation() + 2e-4)
        ik.AddOrientationConstraint(kin.tool, RigidTransform().rotation(), plant.world_frame(),
                                    X_WG.rotation(), np.deg2rad(0.2))
        weights = np.zeros(plant.num_positions())
        weights[sl.start + kin.arm_indices] = 1.0
        weights[sl.start + w.base_indices] = 0.5
        prog.AddQuadraticErrorCost(np.diag(weights[free]) * 0.1, q_full[free], qv[free])
        try:
            handle = self._distance_filter(carried) if with_distance else None
            if with_distance:
                ik.AddMinimumDistanceLowerBoundConstraint(min_distance, influence_distance_offset=0.03)
            result = self._solve(prog, q_full, 120 if with_distance else 300)
        finally:
            if with_distance:
                w.scene_graph.collision_filter_manager(w.sg_context).RemoveDeclaration(handle)
        q = result.GetSolution(qv)[sl]
        w.set_robot_positions(q)
        w.counts.ik_drake += 1
        w.counts.ik_drake_s += time.perf_counter() - t0
        return q, result.is_success()

    def solve_in_box(self, X_WG: RigidTransform, q_seed: np.ndarray, torso: float, base_lo: np.ndarray,
                     base_hi: np.ndarray, base_ref: np.ndarray, carried: Carried | None, min_distance: float,
                     deviation: tuple[float, float, float, float] | None) -> np.ndarray:
        """The program the adaptation's chained repair solves: tool at ``X_WG``, torso fixed, base free inside
        ``[base_lo, base_hi]`` and pulled toward ``base_ref`` (1 per m^2, 0.3 per rad^2), the arm toward the
        seed (0.1 per rad^2); joint limits and ``min_distance`` to everything but the carried object.
        ``deviation`` = (position box m, angle cone rad, position weight, angle weight): the tool may leave
        ``X_WG`` by that much at those costs. Returns the joints the solver ends at (unverified)."""
        kin, w = self.kin, self.world
        t0 = time.perf_counter()
        plant = w.plant
        seed = np.asarray(q_seed, float).copy()
        seed[w.torso_index] = torso
        if carried is not None:  # its pose follows the (known) tool pose
            w.set_object_pose(carried.name, X_WG @ carried.X_GO)
        ik, qv, q_full, sl = _program(w, seed)
        prog = ik.get_mutable_prog()
        bx = sl.start + w.base_indices
        free = np.zeros(plant.num_positions(), bool)
        free[sl.start + kin.arm_indices] = True
        free[bx] = True
        fixed = np.flatnonzero(~free)
        prog.AddBoundingBoxConstraint(q_full[fixed], q_full[fixed], qv[fixed])
        prog.AddBoundingBoxConstraint(base_lo, base_hi, qv[bx])
        q_full[bx] = np.clip(q_full[bx], base_lo, base_hi)
        box, cone = (2e-4, np.deg2rad(0.2)) if deviation is None else deviation[:2]
        ik.AddPositionConstraint(kin.tool, np.zeros(3), plant.world_frame(),
                                 X_WG.translation() - box, X_WG.translation() + box)
        ik.AddOrientationConstraint(kin.tool, RigidTransform().rotation(), plant.world_frame(), X_WG.rotation(), cone)
        if deviation is not None:
            ik.AddPositionCost(plant.world_frame(), X_WG.translation(), kin.tool, np.zeros(3),
                               deviation[2] * np.eye(3))
            ik.AddOrientationCost(plant.world_frame(), X_WG.rotation(), kin.tool, RigidTransform().rotation(),
                                  deviation[3])
        arm = sl.start + kin.arm_indices
        prog.AddQuadraticErrorCost(0.1 * np.eye(len(arm)), q_full[arm], qv[arm])
        prog.AddQuadraticErrorCost(np.diag([1.0, 1.0, 0.3]), base_ref, qv[bx])
        handle = self._distance_filter(carried)
        try:
            ik.AddMinimumDistanceLowerBoundConstraint(min_distance, influence_distance_offset=0.03)
            result = self._solve(prog, q_full, 150)
        finally:
            w.scene_graph.collision_filter_manager(w.sg_context).RemoveDeclaration(handle)
        w.counts.ik_drake += 1
        w.counts.ik_drake_s += time.perf_counter() - t0
        return result.GetSolution(qv)[sl]

    def _distance_filter(self, carried: Carried | None):
        """Resting objects touch their supports, and the carried object the fingers: only robot-vs-world
        distances matter to a minimum-distance constraint. Returns the transient filter's handle."""
        w = self.world
        manager = w.scene_graph.collision_filter_manager(w.sg_context)
        decl = CollisionFilterDeclaration().ExcludeWithin(GeometrySet(w.non_robot_geometries()))
        if carried is not None:
            decl.ExcludeBetween(GeometrySet(w.object_geometries(carried.name)), GeometrySet(w.robot_geometries()))
        return manager.ApplyTransient(decl)

    def _solve(self, prog, q_full, major_iterations: int):
        if self._snopt.available():
            options = SolverOptions()
            # distance-constrained solves either converge quickly or not at all: cap their effort
            options.SetOption(self._snopt.id(), "Major iterations limit", major_iterations)
            return self._snopt.Solve(prog, q_full, options)
        return Solve(prog, q_full)

    # ------------------------------------------------------------------------------------- reach

    def reachable(self, X_WG, carried, rng, q_seed, yaw_offsets, back_offs, torso, facing_from) -> IkResult:
        """Seeds: the base that puts the nominal tool pose on the target, turned by ``yaw_offsets`` and backed
        off along its heading by ``back_offs`` (a seed inside furniture rarely converges out of it)."""
        kin, w = self.kin, self.world
        last = IkResult(False, w.robot_positions(), Failure(FailureKind.UNREACHABLE))
        b = kin.base_seed(X_WG, facing_from)
        X_c = unturned(X_WG, b.yaw)
        if X_c is not None:
            # a top grasp turned about the vertical: reach it unturned (the hand's z axis along the heading),
            # then, base fixed there, turn the hand with the wrist roll (``solve`` seeds that)
            for back in back_offs:
                seed = (w.q_nominal if q_seed is None else q_seed).copy()
                seed[w.base_indices] = [b.x - back * np.cos(b.yaw), b.y - back * np.sin(b.yaw), b.yaw]
                res = self.solve(X_c, None, torso, seed, True, 0.005, carried, POSITION_TOL, ANGLE_TOL, 1,
                                 rng)
                if res.success:
                    res = self.solve(X_WG, res.base(w), float(res.q[w.torso_index]), res.q, True, 0.005, carried,
                                     POSITION_TOL, ANGLE_TOL, 1, rng)
                    if res.success:
                        return res
                last = res
        for back in back_offs:
            for dyaw in yaw_offsets:
                seed = (w.q_nominal if q_seed is None else q_seed).copy()
                yaw = b.yaw + dyaw
                seed[w.base_indices] = [b.x - back * np.cos(yaw), b.y - back * np.sin(yaw), yaw]
                res = self.solve(X_WG, None, torso, seed, True, 0.005, carried, POSITION_TOL, ANGLE_TOL, 1,
                                 rng)
                if res.success:
                    return res
                last = res
        return last

    def _rolled_seed(self, X_WG: RigidTransform, base: BasePose, q0: np.ndarray, position_tol: float
                     ) -> np.ndarray | None:
        """For a top grasp turned about the vertical away from the base's heading, a seed with the hand
        reached unturned and then turned by the wrist roll (a local solver does not find a half turn of
        the wrist by itself). None when the grasp is not a top grasp or hardly turned."""
        kin, w = self.kin, self.world
        X_c = unturned(X_WG, base.yaw)
        if X_c is None:
            return None
        turn = float(wrap_angle(hand_heading(X_WG.rotation().matrix()) - hand_heading(X_c.rotation().matrix())))
        wrist = kin.arm_indices[6]
        q, converged = newton(kin, q0, X_c, iters=30)
        if not converged or kin.pose_error(q, X_c)[0] > position_tol:
            q, converged = self.solve_program(X_c, q0, True, float(q0[w.torso_index]), False, 0.0, None)
            if not converged or kin.pose_error(q, X_c)[0] > position_tol:
                return None
        for roll in (-turn, turn):
            q_r = q.copy()
            q_r[wrist] += roll
            dp, da = kin.pose_error(q_r, X_WG)
            if dp < 1e-3 and da < 1e-2:
                return q_r
        return None


def _program(w, seed: np.ndarray):
    """A fresh ``InverseKinematics`` on the world's context with the robot at ``seed``: the program, its
    position variables, the full position vector and the robot's slice of it."""
    plant = w.plant
    w.sync_filters()  # the program's distance constraints read the main context: held objects filtered there
    sl = w.robot_position_slice
    q_full = plant.GetPositions(w.plant_context).copy()
    q_full[sl] = seed
    plant.SetPositions(w.plant_context, q_full)
    ik = InverseKinematics(plant, w.plant_context, with_joint_limits=True)
    return ik, ik.q(), q_full, sl


def newton(kin: Kinematics, q: np.ndarray, X_WG: RigidTransform, iters: int = 12, damping: float = 1e-3
           ) -> tuple[np.ndarray, bool]:
    """Damped least-squares steps on the arm joints toward the tool pose; joint limits by clipping.

    Tracking runs this a few times per waypoint, so each step does the least Python work: the 6x6 system
    goes to LAPACK's ``gesv`` directly (what ``numpy.linalg.solve`` calls, without its checks), the small
    vector arithmetic in floats."""
    w = kin.world
    plant, context, tool = w.plant, w.plant_context, kin.tool
    world_frame = plant.world_frame()
    t0 = time.perf_counter()
    q = q.copy()
    arm, arm_v = kin.arm_indices, kin.arm_velocity_indices
    lower, upper = kin.newton_lower, kin.newton_upper
    p_goal, R_goal = X_WG.translation(), X_WG.rotation().matrix()
    damped = damping * np.eye(6)
    origin = np.zeros(3)
    converged = None
    for _ in range(iters):
        w.set_robot_positions(q)
        X = tool.CalcPoseInWorld(context)
        dp = p_goal - X.translation()
        dw = rotvec(R_goal @ X.rotation().matrix().T)
        dx, dy, dz = dp.tolist()
        wx, wy, wz = dw.tolist()
        if math.sqrt(dx * dx + dy * dy + dz * dz) < 2e-4 and math.sqrt(wx * wx + wy * wy + wz * wz) < 2e-3:
            converged = True
            break
        J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, tool, origin, world_frame,
                                              world_frame)[:, arm_v]
        err = np.array((wx, wy, wz, dx, dy, dz))
        dq = J.T @ lapack.dgesv(J @ J.T + damped, err)[2]
        step = np.max(np.abs(dq))
        if step > 0.4:
            dq *= 0.4 / step
        q[arm] = np.minimum(np.maximum(q[arm] + dq, lower), upper)
    if converged is None:
        w.set_robot_positions(q)
        X = tool.CalcPoseInWorld(context)
        converged = bool(np.linalg.norm(p_goal - X.translation()) < 1e-3)
    w.counts.ik_newton += 1
    w.counts.ik_newton_s += time.perf_counter() - t0
    return q, converged


def rotvec(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis x angle) of a rotation matrix."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    angle = math.acos(min(max((r00 + r11 + r22 - 1) / 2, -1.0), 1.0))
    if angle < 1e-9:
        return np.zeros(3)
    ax, ay, az = r21 - r12, r02 - r20, r10 - r01
    s = math.sqrt(ax * ax + ay * ay + az * az)
    if s < 1e-9:  # angle ~ pi
        return Rotation.from_matrix(R).as_rotvec()
    return np.array((ax / s * angle, ay / s * angle, az / s * angle))


def points_down(R_WG: np.ndarray) -> bool:
    """A top grasp: the tool's approach (x) axis within ~45 deg of vertical."""
    return bool(abs(R_WG[2, 0]) > 0.7)


def hand_heading(R_WG: np.ndarray) -> float:
    """Heading of the tool's z axis on the ground: where a hand reaching down straight ahead points it."""
    return float(np.arctan2(R_WG[1, 2], R_WG[0, 2]))


def unturned(X_WG: RigidTransform, yaw: float, min_turn: float = np.deg2rad(20.0)) -> RigidTransform | None:
    """A top grasp (tool x axis down) turned about its approach axis so that the hand's z axis points
    along ``yaw``, the way the arm reaches down straight ahead; None for other grasps or when the
    grasp is within ``min_turn`` of that already."""
    R = X_WG.rotation().matrix()
    if not points_down(R):
        return None
    turn = float(wrap_angle(hand_heading(R) - yaw))
    if abs(turn) <= min_turn:
        return None
    for sign in (1.0, -1.0):
        X_c = RigidTransform(X_WG.rotation() @ RotationMatrix.MakeXRotation(sign * turn), X_WG.translation())
        if abs(wrap_angle(hand_heading(X_c.rotation().matrix()) - yaw)) < 1e-3:
            return X_c
    return None
