"""The arm's posture between motions: the retract to the carry configuration (guided, else sampled), the
idle arm tucked to pass a doorway and parked again, the arm folded, and the hand cleared off a door let go of."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.planning.drake_problem.context import DT, ContextPart
from tai_drake.planning.drake_problem.paths import joint_steps, retreat, smoothstep
from tai_drake.planning.joint_rrt import RrtConfig, densify, rrt_connect
from tai_drake.state import BasePose, State
from tai_drake.world import pr2
from tai_drake.world.failures import Failure, describe
from tai_drake.world.kinematics import Carried

# a door let go of: the hand slides past its edge (m), round toward the base (m), the base backs off (m)
_CLEAR_OUT = 0.2
_CLEAR_ROUND = (0.15, 0.0, 0.3)
_CLEAR_BACK_OFFS = (0.0, 0.2, 0.3, 0.4)
_RETRACT_STEPS = 10
RETRACT_BASE_BACKOFF = 0.25  # m a retract that cannot fold the arm where it stands backs the base up first
_IDLE_ARM_STEP = 0.05  # rad per 0.15 s waypoint when the idle arm tucks to pass a doorway, or parks
# when no guided retract is free: RRT-Connect (``joint_rrt``) for the arm alone (this many tree steps),
# then for arm and base within these ranges (m, rad) to the carry configuration this far behind (m)
_RRT = RrtConfig(max_iterations=2000)
_RRT_ARM_ITERATIONS = 500
_RRT_BASE_RANGE = 0.4
_RRT_YAW_RANGE = 0.6
_RRT_BACK_OFF = 0.25


class ArmPosture(ContextPart):
    """Collision-checked joint paths of the arms."""

    def joint_path(self, qa: np.ndarray, qb: np.ndarray, steps: int, *, eased: bool = False,
                    carried: Carried | None = None) -> tuple[np.ndarray, Failure | None]:
        """``steps`` configurations from ``qa`` (excluded) to ``qb``, straight in joint space, each collision
        checked (with ``carried`` in the hand): the waypoints (up to the first collision) and that collision
        (None when free). ``eased``
        spaces them by a smoothstep, so a path timed at uniform steps starts and stops gently (a fold that
        sets off at full joint speed leaves the simulated arm behind)."""
        s = np.linspace(0, 1, steps + 1)[1:]
        if eased:
            s = smoothstep(s)
        qs = qa[None] + s[:, None] * (qb - qa)[None]
        for i, qi in enumerate(qs):
            failure = self.kin.collision_failure(qi, carried)
            if failure is not None:
                return qs[:i + 1], failure
        return qs, None

    def retract(self, q: np.ndarray, q_ready: np.ndarray) -> tuple[np.ndarray, Failure | None]:
        """Joint-space path from ``q`` to the carry configuration, every configuration collision checked.

        Straight in joint space when that is free; else first away from what the hand is next to (the door
        it just let go of swings toward the robot): the gripper backs out along its approach axis, or the
        base backs up, or both, and the arm folds from there. Returns the waypoints and None, or the first
        collision.
        """
        w, kin = self.world, self.kin
        qs, first = self.joint_path(q, q_ready, _RETRACT_STEPS)
        if first is None:
            return qs, None
        X0 = w.tool_pose(self.side, q)
        here = BasePose.from_array(q[w.base_indices])
        for back_hand, back_base in ((0.1, 0.0), (0.0, RETRACT_BASE_BACKOFF), (0.1, RETRACT_BASE_BACKOFF)):
            path, qa = [], q.copy()
            if back_hand > 0.0:
                X = retreat(X0, DT, back=back_hand, up=0.0, n=10)
                res = kin.track(X, [here] * len(X), float(q[w.torso_index]), qa)
                if not res.all_feasible:
                    continue
                path.append(res.q)
                qa = res.q[-1].copy()
            if back_base > 0.0:
                qb = qa.copy()
                qb[w.base_indices[:2]] -= back_base * np.array([np.cos(here.yaw), np.sin(here.yaw)])
                seg, reason = self.joint_path(qa, qb, 5)
                if reason:
                    continue
                path.append(seg)
                qa = qb
            target = q_ready.copy()
            target[w.base_indices] = qa[w.base_indices]
            seg, reason = self.joint_path(qa, target, _RETRACT_STEPS)
            if not reason:
                return np.vstack(path + [seg]), None
        sampled = self.sampled_retract(q, q_ready)
        if sampled is not None:
            return sampled, None
        return qs, first

    def tucked_idle(self, q: np.ndarray, state: State) -> tuple[np.ndarray, np.ndarray, str]:
        """The idle arm tucked (ROS's tuck, over the base: |y| < 0.33 m) for driving where the parked arm,
        turned out to the side, does not pass (a doorway with its door open wide): the
        tucked configuration, the collision-checked joint path to it and "" -- or ``q`` itself, no path and
        why not ("" when it is tucked already)."""
        idle = self.world.arm_indices[self.ctx.idle_side]
        q_tuck = q.copy()
        q_tuck[idle] = pr2.TUCKED_ARM[self.ctx.idle_side]
        if np.allclose(q_tuck[idle], q[idle]):
            return q, np.zeros((0, len(q))), ""
        qs, reason = self.idle_arm_path(q, q_tuck, state)
        return (q, qs, reason) if reason else (q_tuck, qs, "")

    def idle_arm_path(self, qa: np.ndarray, qb: np.ndarray, state: State) -> tuple[np.ndarray, str]:
        """Joint path of the idle arm from ``qa`` to ``qb`` (nothing else moves), collision checked in
        ``state``: straight, else the elbow first or last (straight from parked to tucked, the idle hand
        passes through the working arm's upper arm), at most ``_IDLE_ARM_STEP`` rad per 0.15 s waypoint
        (the tuck turns the forearm far; done fast, its coupling throws the simulated wrist off its path)."""
        w = self.world
        idle = np.asarray(w.arm_indices[self.ctx.idle_side])
        w.set_state(state, robot_base=False)
        first = None
        for moved_first in ((), (3,), (0, 1, 2, 4, 5, 6)):  # arm joint 3 is the elbow flex
            via = [qb]
            if moved_first:
                mid = qa.copy()
                mid[idle[list(moved_first)]] = qb[idle[list(moved_first)]]
                via = [mid, qb]
            parts, q_from, why = [], qa, None
            for q_to in via:
                steps = joint_steps(q_from, q_to, _IDLE_ARM_STEP, at_least=_RETRACT_STEPS)
                part, why = self.joint_path(q_from, q_to, steps, eased=True)
                if why:
                    break
                parts.append(part)
                q_from = q_to
            if not why:
                return np.vstack(parts), ""
            first = first or why
        return np.zeros((0, len(qa))), describe(first)

    def folded(self, q: np.ndarray) -> np.ndarray:
        """``q`` with the active arm in its carry configuration (base, torso and the other arm kept)."""
        arm = self.world.arm_indices[self.side]
        out = q.copy()
        out[arm] = self.world.q_nominal[arm]
        return out

    def clear_articulated(self, q: np.ndarray, after: State, obj: str, articulation) -> np.ndarray | None:
        """After letting go of a door, the hand off past its free edge and the arm folded, when folding
        straight from where it let go would hit the door (None when it would not, or nothing is found).

        A door pulled open toward the robot turns its handle away: the arm ends wrapped round the free edge
        and every fold swings it through the slab. As a person would, the hand slides out along the door,
        past its edge (``_CLEAR_OUT`` m, radially from the hinge), comes round toward the base
        (``_CLEAR_ROUND`` m), the base backs off (``_CLEAR_BACK_OFFS``), and then the arm folds."""
        w, kin = self.world, self.kin
        q_fold = self.folded(q)
        w.set_state(after, robot_base=False)
        if not self.joint_path(q, q_fold, _RETRACT_STEPS)[1]:
            return None
        X0 = w.tool_pose(self.side, q)
        p0 = X0.translation()
        pivot = after.pose(obj).multiply(np.asarray(articulation.pivot, float))
        radial = p0[:2] - pivot[:2]
        if np.linalg.norm(radial) < 1e-3:
            return None
        radial /= np.linalg.norm(radial)
        toward = q[w.base_indices[:2]] - p0[:2]
        round_ = np.array([-radial[1], radial[0]])
        round_ = round_ if round_ @ toward > 0 else -round_
        here = BasePose.from_array(q[w.base_indices])
        heading = np.array([np.cos(here.yaw), np.sin(here.yaw)])
        for side in _CLEAR_ROUND:
            path, qa = [], q.copy()
            for shift in (_CLEAR_OUT * radial, _CLEAR_OUT * radial + side * round_):
                X_via = RigidTransform(X0.rotation(), p0 + np.append(shift, 0.0))
                # the configuration nearest the one before (the hand slides, the arm keeps its shape): a global
                # answer on another branch would swing the arm through the slab on the way there
                q_via, dp, da = kin.converge(qa, X_via, iters=40)
                if dp > 1e-3 or da > np.deg2rad(1.0) or not kin.in_limits(q_via) or kin.collision_reason(q_via):
                    sol = kin.solve(X_via, base=here, torso=float(q[w.torso_index]), q_seed=qa, restarts=1,
                                    rng=np.random.default_rng(0))
                    if not sol.success:
                        break
                    q_via = sol.q
                q_via = q_via.copy()
                q_via[w.base_indices] = q[w.base_indices]
                seg, why = self.joint_path(qa, q_via, joint_steps(qa, q_via, 0.02, at_least=5),
                                            eased=True)
                if why:
                    break
                path.append(seg)
                qa = q_via
            else:
                for back in _CLEAR_BACK_OFFS:
                    qb = qa.copy()
                    qb[w.base_indices[:2]] -= back * heading
                    moves = [self.joint_path(qa, qb, max(5, int(np.ceil(back / 0.01))), eased=True)] if back else []
                    target = q_fold.copy()
                    target[w.base_indices] = qb[w.base_indices]
                    steps = joint_steps(qb, target, 0.02, at_least=_RETRACT_STEPS)
                    moves.append(self.joint_path(qb, target, steps, eased=True))
                    if not any(why for _, why in moves):
                        return np.vstack(path + [m for m, _ in moves])
        return None

    def sampled_retract(self, q: np.ndarray, q_ready: np.ndarray) -> np.ndarray | None:
        """A sampled path (RRT-Connect) to the carry configuration: the way out for an arm wrapped round
        what it let go of (a door's free edge), when no guided retract is free. First the arm alone, then
        arm and base together, to the carry configuration where the base stands or ``_RRT_BACK_OFF``
        behind it. None when none is found."""
        w = self.world
        arm = w.arm_indices[self.side]
        base = w.base_indices
        # continuous joints have no limits: sample them within a turn of where they are
        lower = np.maximum(w.q_lower[arm], np.minimum(q[arm], q_ready[arm]) - np.pi)
        upper = np.minimum(w.q_upper[arm], np.maximum(q[arm], q_ready[arm]) + np.pi)
        yaw = float(q[base[2]])
        reach = np.array([_RRT_BASE_RANGE, _RRT_BASE_RANGE, _RRT_YAW_RANGE])
        both = np.concatenate([base, arm])
        attempts = [(arm, q_ready, lower, upper, _RRT_ARM_ITERATIONS)]
        for back in (0.0, _RRT_BACK_OFF):  # the base may move on the way, and end where it was or behind
            goal = q_ready.copy()
            goal[base] = q[base]
            goal[base[:2]] -= back * np.array([np.cos(yaw), np.sin(yaw)])
            attempts.append((both, goal, np.concatenate([q[base] - reach, lower]),
                             np.concatenate([q[base] + reach, upper]), _RRT.max_iterations))
        for idx, goal, lo, hi, iterations in attempts:
            full = q.copy()

            def is_free(v: np.ndarray, idx=idx, full=full) -> bool:
                full[idx] = v
                return not self.kin.collision_reason(full)

            if not is_free(goal[idx]):
                continue
            res = rrt_connect(is_free, q[idx], goal[idx], lo, hi, np.random.default_rng(0),
                              replace(_RRT, max_iterations=iterations))
            self.ctx.counts.count(self.ctx.counts.sampled_retract, "found" if res.path is not None else "failed")
            if res.path is not None:
                moves = densify(res.path, 0.05)
                qs = np.repeat(q[None], len(moves), axis=0)
                qs[:, idx] = moves
                return qs
        return None

