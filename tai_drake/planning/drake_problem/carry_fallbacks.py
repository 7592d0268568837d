"""The carry's fall-backs when the learned carry cannot be tracked: withdraw the object then carry it as
learned; withdraw, stow, drive with it and place it (an arc, else a direct place)."""

from __future__ import annotations

import itertools

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.learning.motion import phase_frames
from tai_drake.planning.base_path import BaseMotionConfig
from tai_drake.planning.drake_problem.context import (
    DRIVE_DT,
    DT,
    MAX_STRETCH,
    PRE_GRASP_BACKOFFS,
    ContextPart,
    ProblemContext,
)
from tai_drake.planning.drake_problem.paths import (
    backing_bases,
    behind,
    ease_bases,
    flipped,
    interpolated,
    joined,
    joint_steps,
    placing_path,
    reanchored_bases,
    smoothstep,
    withdraw,
)
from tai_drake.poses import invert, to_rigid_transform, to_rigid_transforms, wrap_angle
from tai_drake.state import BasePose, State
from tai_drake.world.kinematics import Carried, TrackResult

_WITHDRAW_DISTANCES = (0.15, 0.25, 0.35)  # m the hand backs out with the object first
# besides along the approach axis, the object is withdrawn straight toward the base when that way differs
# from the approach's (in the floor plane) by more than this (rad)
_WAY_OUT_MIN_TURN = float(np.deg2rad(10.0))
_WITHDRAW_RISE = 0.012  # m lifted off the support before sliding out
# before driving with a withdrawn object: hand raised by one of these (m) and drawn in to this far ahead
_STOW_RISES = (0.15, 0.08, 0.25)
_STOW_REACH = 0.45  # m ahead of the base centre
# driving with a held object: slower turns and accelerations than a free drive (an arm holding an object
# out front is thrown off its path by a fast turn), a clearance between the object and the furniture
# (each check then costs a distance query, so the search gives up sooner) and a smaller one for the base
_CARRY_DRIVE = BaseMotionConfig(max_speed=0.3, max_yaw_rate=0.5, max_accel=0.25, max_yaw_accel=0.5,
                                carried_clearance=0.02, base_clearance=0.02, max_expansions=5000)
_PLACE_ABOVE = 0.1  # m: a direct place comes straight down from this high over the place


class CarryFallbacks(ContextPart):
    """Withdraw-then-carry and withdraw-drive-place."""

    def __init__(self, ctx: ProblemContext, tracker, stands, posture):
        super().__init__(ctx)
        self.tracker, self.stands, self.posture = tracker, stands, posture

    def withdraw_then_carry(self, skill, O_start, O_goal, G_grasp, q0, torso, carried: Carried, after: State):
        """Slide the object out the way the hand came in, then carry it as learned from there.

        A box taken from a shelf must leave along the shelf before it may turn toward its goal; the learned
        carry bends toward the goal from the start (the goal frame pulls) and a cabinet with little
        headroom leaves no room to lift over its edge. The hand first rises ``_WITHDRAW_RISE`` and backs out
        along its approach axis, base still; then the manipulation model is regenerated with the object's
        start frame where the withdrawal left it.
        Returns (waypoints, tracking result) of the first variant that is feasible, else why the last failed.
        """
        w = self.world
        X0 = to_rigid_transform(G_grasp)
        here = BasePose.from_array(q0[w.base_indices])
        why = "no withdrawal distance"
        for way, back in [(way, back) for way in ways_out(X0, here) for back in _WITHDRAW_DISTANCES]:
            W = withdraw(X0, back, _WITHDRAW_RISE, way_out=way)
            first = self.track_withdrawal(W, here, torso, q0, carried)
            if not first.all_feasible:
                why = f"withdraw {back:.2f} m{_way_label(way)}: {first.reasons[first.first_failure]}"
                continue
            here_out = BasePose.from_array(first.q[-1][w.base_indices])
            q_mid = first.q[-1].copy()
            O_out = W[-1].GetAsMatrix4() @ invert(skill.grasp)  # the carry starts over from out here
            model = skill.motion.phases["manipulate"]
            args = (W[-1].GetAsMatrix4(), q_mid[w.base_indices], phase_frames("manipulate", O_out, O_goal),
                    O_goal @ skill.grasp)
            rest = model.generate(*args, dt=DT)
            if flipped(rest, model, MAX_STRETCH):
                rest = model.generate(*args, dt=DT, orientation="slerp")
            X_rest = to_rigid_transforms(rest.gripper[1:])
            porter = self.stands.porter_bases(X_rest, here_out, after, O_goal @ skill.grasp, carried.name)
            for bases in (reanchored_bases(rest.base, here_out), porter, [here_out] * len(X_rest)):
                if bases is None:
                    continue
                second = self.tracker.track_carry(X_rest, bases, torso, q_mid, carried)
                if second.all_feasible:
                    return W + X_rest, joined(first, second)
                why = f"carry after {back:.2f} m{_way_label(way)}: {second.reasons[second.first_failure]}"
        return why

    def withdraw_drive_place(self, skill, O_start, O_goal, G_grasp, q0, torso, carried: Carried,
                              before: State, after: State):
        """Withdraw the object, drive with it held (2-D A* with the object in the collision model) to a
        base behind one from which IK reaches the place, and set it down from there (an arc over what is
        in between, the base easing in): a carry too long or too cluttered for the learned base motion
        becomes transport plus a short placing motion. The goal itself is still the learned one; the bases
        tried are ``_place_stands``.
        Returns (waypoints, tracking result), else why the last variant failed."""
        w = self.world
        X0 = to_rigid_transform(G_grasp)
        here = BasePose.from_array(q0[w.base_indices])
        X_place = to_rigid_transform(O_goal @ skill.grasp)
        why = "no base reaches the place"
        ways = ways_out(X0, here)
        # every place stand with the object withdrawn the first way, then the second: the bases are
        # found once (IK), as the first pass asks for them
        places = itertools.tee(self.stands.place_stands(after, X_place, carried, here), len(ways))
        for way, stands in zip(ways, places, strict=True):
            withdrawn: dict[float, tuple[list[RigidTransform], TrackResult] | str] = {}
            for place in stands:
                for back in _WITHDRAW_DISTANCES:
                    if back not in withdrawn:
                        withdrawn[back] = self.withdraw_and_stow(X0, back, here, torso, q0, carried, before, way)
                    if isinstance(withdrawn[back], str):
                        why = withdrawn[back]
                        continue
                    out = self.drive_and_place(place, *withdrawn[back], X_place, torso, carried, before, after)
                    if not isinstance(out, str):
                        return out
                    why = out
        return why

    def drive_and_place(self, place: BasePose, W: list[RigidTransform], first: TrackResult,
                        X_place: RigidTransform, torso: float, carried: Carried, before: State, after: State
                        ) -> tuple[list[RigidTransform], TrackResult] | str:
        """From the withdrawn, stowed object (``W``, ``first``): drive to a base behind ``place`` and set the
        object down (hand poses, joint path), else why the last pre-place base failed."""
        w = self.world
        q_mid = first.q[-1].copy()
        here_out = BasePose.from_array(q_mid[w.base_indices])
        why = "no pre-place base"
        for pre_back in PRE_GRASP_BACKOFFS:
            pre = behind(place, pre_back)
            bp = self.ctx.paths.plan(w, before, here_out, pre, q_mid, carried=carried, config=_CARRY_DRIVE)
            if not bp.feasible:
                why = f"drive: {bp.reason}"
                continue
            drive = np.array([w.robot_q(b, torso, template=q_mid) for b in bp.sample(DRIVE_DT)[1:]])
            q_pre = drive[-1] if len(drive) else q_mid
            G_pre = w.tool_pose(self.side, q_pre)
            X_rest = placing_path(G_pre, X_place, DT)
            w.set_state(after, robot_base=False)
            second = self.tracker.track_carry(X_rest, ease_bases(pre, place, len(X_rest)), torso, q_pre, carried)
            if not second.all_feasible:
                why = f"placing: {second.reasons[second.first_failure]}"
                direct = self.direct_place(q_pre, place, X_place, torso, carried)
                if isinstance(direct, str):
                    why += f" (direct: {direct})"
                    continue
                X_rest, second = direct
            n_drive = len(drive)
            driven = TrackResult(drive.reshape(n_drive, -1), np.ones(n_drive, bool), [None] * n_drive)
            return W + [G_pre] * n_drive + X_rest, joined(first, driven, second)
        return why

    def direct_place(self, q_pre: np.ndarray, place: BasePose, X_place: RigidTransform, torso: float,
                      carried: Carried) -> tuple[list[RigidTransform], TrackResult] | str:
        """Set the object down as a textbook would, when the arc from the stowed hand (``placing_path``)
        cannot be tracked: the arm moves in joint space, base still behind the place, into the posture that
        holds the object ``_PLACE_ABOVE`` over the place from ``place``; the base eases in with the arm so
        held; the hand comes straight down. The tracking IK follows the stowed arm's branch: turning a
        side-grasped box far on the way, it dropped the elbow onto the table's edge.
        Returns (hand poses, joint path), else why not."""
        w, kin = self.world, self.kin
        X_above = RigidTransform(X_place.rotation(), X_place.translation() + [0.0, 0.0, _PLACE_ABOVE])
        top = kin.solve(X_above, base=place, torso=torso, q_seed=q_pre, carried=carried, restarts=2,
                        rng=np.random.default_rng(0))
        if not top.success:
            return f"over the place: {top.reason}"
        yaw = w.base_indices[2]
        q_top = top.q.copy()
        q_top[yaw] = q_pre[yaw] + wrap_angle(q_top[yaw] - q_pre[yaw])  # no spin between the two
        q_held = q_top.copy()
        q_held[w.base_indices] = q_pre[w.base_indices]
        moves = []
        for qa, qb in ((q_pre, q_held), (q_held, q_top)):
            qs, why = self.posture.joint_path(qa, qb, joint_steps(qa, qb, 0.02, at_least=5), eased=True,
                                       carried=carried)
            if why:
                return str(why)
            moves.append(qs)
        qs = np.vstack(moves)
        X_moves = [w.tool_pose(self.side, qi) for qi in qs]
        n_down = max(2, int(np.ceil(_PLACE_ABOVE / (0.1 * DT))))
        X_down = [interpolated(X_above, X_place, float(smoothstep((i + 1) / n_down))) for i in range(n_down)]
        down = self.tracker.track_relaxed(X_down, [place] * n_down, torso, q_top, carried, {})
        if not down.all_feasible:
            return f"down: {down.reasons[down.first_failure]}"
        moved = TrackResult(qs, np.ones(len(qs), bool), [None] * len(qs))
        return X_moves + X_down, joined(moved, down)

    def withdraw_and_stow(self, X0: RigidTransform, back: float, here: BasePose, torso: float, q0: np.ndarray,
                           carried: Carried, before: State, way: np.ndarray | None = None
                           ) -> tuple[list[RigidTransform], TrackResult] | str:
        """The object withdrawn ``back`` m along the approach (or ``way``) and stowed for driving (hand
        poses, joint path), else why not."""
        w = self.world
        W = withdraw(X0, back, _WITHDRAW_RISE, way_out=way)
        w.set_state(before, robot_base=False)
        first = self.track_withdrawal(W, here, torso, q0, carried)
        if not first.all_feasible:
            return f"withdraw {back:.2f} m{_way_label(way)}: {first.reasons[first.first_failure]}"
        here_out = BasePose.from_array(first.q[-1][w.base_indices])
        stowed = self.stow(W[-1], here_out, torso, first.q[-1], carried)
        if isinstance(stowed, str):
            return f"stow after {back:.2f} m{_way_label(way)}: {stowed}"
        X_stow, stow = stowed
        return W + X_stow, joined(first, stow)

    def stow(self, X_from: RigidTransform, base: BasePose, torso: float, q0: np.ndarray, carried: Carried
              ) -> tuple[list[RigidTransform], TrackResult] | str:
        """Raise the withdrawn object and draw it in toward the body before driving with it.

        Straight out of a shelf the hand is at arm's length and the object only a few centimetres above the
        shelf, which is about as high as the table it is carried to: the arm held so would sweep through the
        table at the placing base (and the drive would need a wide corridor). The hand rises ``_STOW_RISES``
        and comes in to at most ``_STOW_REACH`` ahead of the base centre, orientation held, base still; where
        drawing it in swings the elbow into the open door beside it, the hand only rises.
        """
        X_BW = base.transform().inverse()
        p_B = (X_BW @ X_from).translation()
        why = "no stow height"
        for reach, rise in [(_STOW_REACH, r) for r in _STOW_RISES] + [(np.inf, r) for r in _STOW_RISES]:
            target_B = np.array([min(p_B[0], reach), p_B[1], p_B[2] + rise])
            X_to = RigidTransform(X_from.rotation(), base.transform() @ target_B)
            n = max(5, int(np.ceil(np.linalg.norm(X_to.translation() - X_from.translation()) / (0.1 * DT))))
            X = [interpolated(X_from, X_to, float(smoothstep(k / n))) for k in range(1, n + 1)]
            res = self.tracker.track_relaxed(X, [base] * n, torso, q0, carried, {})
            if res.all_feasible:
                return X, res
            why = f"{rise:.2f} m up{'' if np.isinf(reach) else ', drawn in'}: {res.reasons[res.first_failure]}"
        return why

    def track_withdrawal(self, W: list[RigidTransform], here: BasePose, torso: float, q0: np.ndarray,
                          carried: Carried) -> TrackResult:
        """Withdraw the held object along ``W`` with the base still, else with the base backing up under
        the hand (the arm then keeps its shape: a box pulled out of a shelf from a base close to it, which
        the arm alone cannot reach back far enough for, or which swings the elbow into the open door)."""
        still = self.tracker.track_relaxed(W, [here] * len(W), torso, q0, carried, {})
        if still.all_feasible:
            return still
        moved = self.tracker.track_relaxed(W, backing_bases(W, here), torso, q0, carried, {})
        return moved if moved.all_feasible else still



def ways_out(X_grasp: RigidTransform, here: BasePose) -> tuple[np.ndarray | None, ...]:
    """The ways a grasped object is withdrawn: back along the tool's approach (None), then, when it differs
    by more than ``_WAY_OUT_MIN_TURN``, straight toward the base in the floor plane. An object turned on a
    shelf is grasped along its own axes, and backing out along them slides it into the shelf's side; a
    person draws it straight out toward themselves."""
    p = X_grasp.translation()
    toward = np.array([here.x - p[0], here.y - p[1], 0.0])
    if np.linalg.norm(toward) < 1e-6:
        return (None,)
    toward /= np.linalg.norm(toward)
    back = -X_grasp.rotation().matrix()[:, 0]
    if np.hypot(back[0], back[1]) < 1e-6:
        return (None, toward)
    turn = abs(wrap_angle(float(np.arctan2(toward[1], toward[0]) - np.arctan2(back[1], back[0]))))
    return (None, toward) if turn > _WAY_OUT_MIN_TURN else (None,)


def _way_label(way: np.ndarray | None) -> str:
    return "" if way is None else " toward the base"
