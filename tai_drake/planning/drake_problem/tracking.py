"""Tracking tool paths with the tolerances each part of a motion allows: loose away from the object, exact
near the grasp and the place, the carried object's resting touches forgiven, its transit kept clear."""

from __future__ import annotations

import numpy as np

from tai_drake.planning.drake_problem.context import ContextPart
from tai_drake.planning.drake_problem.paths import joined
from tai_drake.world.failures import Failure, FailureKind, kind_of
from tai_drake.world.kinematics import Carried

# m: carried object vs scenery forgiven while carrying; more lets an object be set down pressed into
# what it rests on in planning, which the simulator then refuses
_CARRIED_TOLERANCE = 2e-3
_CONTACT_FRACTION = 0.5  # share of reach end / release start where touching the object is the grasp
# Away from the object (first part of a reach, end of a retreat) the gripper only has to stay near the
# learned path; near the grasp it must be on it. Collisions are always checked on the actual joints.
_FREE_POSITION_TOL = 0.02
_FREE_ANGLE_TOL = float(np.deg2rad(6.0))
# m the carried object keeps from everything in transit (the middle 80 % of a carry): a grazing
# contact in planning becomes a drag in the simulator
TRANSIT_CLEARANCE = 0.008
_VERTICAL_TOL = 0.015  # m: a carried object this near (horizontally) its start or goal is lifted or lowered


class Tracker(ContextPart):
    """Tool-path tracking with tolerances by phase."""

    def track_with_contact_window(self, X, bases, torso, q0, obj, *, at_end: bool):
        """Track, letting the gripper touch its own object near the grasp (reach end / release start).

        If the free part of a reach cannot be tracked (a joint limit or a local minimum of the tracking IK),
        the arm instead moves in joint space to an IK solution at the start of the final approach (every
        interpolated configuration collision checked), and the final approach is tracked as learned.
        """
        res = self.track_window(X, bases, torso, q0, obj, at_end=at_end)
        if res.all_feasible or not at_end:
            return res
        n = len(X)
        split = n - max(1, int(round(_CONTACT_FRACTION * n)))
        if res.first_failure >= split:
            return res  # the final approach itself fails: nothing to gain
        kin = self.kin
        pre = kin.solve(X[split], base=bases[split], torso=torso, q_seed=q0, rng=np.random.default_rng(1),
                        restarts=2)
        if not pre.success:
            return res
        steps = max(2, split)
        qs = q0[None] + np.linspace(0, 1, steps + 1)[1:, None] * (pre.q - q0)[None]
        for qi in qs:
            if kin.collision_reason(qi):
                return res
        final = kin.track(X[split:], bases[split:], torso, pre.q, ignore_collisions_with=(obj,))
        final.q = np.vstack([qs, final.q])
        final.feasible = np.concatenate([np.ones(len(qs), bool), final.feasible])
        final.failures = [None] * len(qs) + final.failures
        return final

    def track_window(self, X, bases, torso, q0, obj, *, at_end: bool):
        n = len(X)
        k = max(1, int(round(_CONTACT_FRACTION * n)))
        split = n - k if at_end else k
        free_tol = {"position_tol": _FREE_POSITION_TOL, "angle_tol": _FREE_ANGLE_TOL}
        first = self.kin.track(X[:split], bases[:split], torso, q0,
                               ignore_collisions_with=() if at_end else (obj,), **(free_tol if at_end else {}))
        if not first.all_feasible or split == n:
            return first
        q_mid = first.q[-1] if split > 0 else q0
        second = self.kin.track(X[split:], bases[split:], torso, q_mid,
                                ignore_collisions_with=(obj,) if at_end else (), **({} if at_end else free_tol))
        return joined(first, second)

    def track_carry(self, X, bases, torso, q0, carried: Carried, *, exact: bool = False):
        """Carry loosely on the learned path in the middle, exactly over the last 20 % (the placing); a door
        (``exact``) is held on its arc all the way: off the arc the gripper would pull against the hinge."""
        if exact:
            return self.track_relaxed(X, bases, torso, q0, carried, {})
        return self.clear_in_transit(self.track_carry_free(X, bases, torso, q0, carried), carried)

    def clear_in_transit(self, res, carried: Carried):
        """Between lifting off and setting down (the middle 80 % of a carry) the object must not touch anything
        at all: a resting-contact allowance there lets a lid slide across the box rim in planning, which the
        simulator's compliant contact turns into tens of newtons pushing the arm off its path. A path that
        grazes (closer than ``TRANSIT_CLEARANCE``) fails here, and the caller's higher carries (``carry``'s lifts)
        get their turn. Straight above where it was lifted from or is set down (within ``_VERTICAL_TOL``
        horizontally) the object may come nearer: a box lowered into a box passes its walls by millimetres."""
        w = self.world
        n = len(res.q)
        margin = TRANSIT_CLEARANCE

        def object_at(q):
            w.set_robot_positions(q)
            return self.kin.tool.CalcPoseInWorld(w.plant_context) @ carried.X_GO

        ends = [object_at(res.q[0]).translation()[:2], object_at(res.q[-1]).translation()[:2]]
        for i in range(int(0.1 * n), int(0.9 * n)):
            if not res.feasible[i]:
                break
            X = object_at(res.q[i])
            if min(np.linalg.norm(X.translation()[:2] - e) for e in ends) < _VERTICAL_TOL:
                continue
            w.set_object_pose(carried.name, X)
            d, what = w.object_clearance(carried.name, margin)
            if d < margin:
                res.feasible[i:] = False
                res.failures[i] = Failure.grazing(carried.name, what, d)
                for k in range(i + 1, n):
                    res.failures[k] = Failure(FailureKind.NOT_REACHED)
                break
        return res

    def track_carry_free(self, X, bases, torso, q0, carried: Carried):
        n = len(X)
        split = int(round(0.8 * n))
        loose = {"position_tol": _FREE_POSITION_TOL, "angle_tol": _FREE_ANGLE_TOL}
        first = self.track_relaxed(X[:split], bases[:split], torso, q0, carried, loose)
        if not first.all_feasible or split == n:
            return first
        q_mid = first.q[-1] if split > 0 else q0
        second = self.track_relaxed(X[split:], bases[split:], torso, q_mid, carried, {})
        return joined(first, second)

    def track_relaxed(self, X, bases, torso, q0, carried: Carried, tol: dict):
        """Track while carrying; a forgiven shallow touch of the carried object does not end the tracking."""
        start, q = 0, q0
        parts = []
        while True:
            res = self.relax_carried(self.kin.track(X[start:], bases[start:], torso, q, carried=carried, **tol),
                                      X[start:], carried)
            k = res.first_failure
            if k > 0 and kind_of(res.failures[k]) is FailureKind.NOT_REACHED:  # waypoint k-1 forgiven: carry on from it
                res.q, res.feasible, res.failures = res.q[:k], res.feasible[:k], res.failures[:k]
                parts.append(res)
                start, q = start + k, res.q[-1]
                continue
            parts.append(res)
            break
        out = parts[0]
        if len(parts) > 1:
            out.q = np.vstack([p.q for p in parts])
            out.feasible = np.concatenate([p.feasible for p in parts])
            out.failures = [f for p in parts for f in p.failures]
        return out

    def relax_carried(self, res, X, carried: Carried):
        """Forgive carried-object touches shallower than ``_CARRIED_TOLERANCE`` (resting contact as it is set down)."""
        w = self.world
        tol = _CARRIED_TOLERANCE
        for i, ok in enumerate(res.feasible):
            if ok or kind_of(res.failures[i]) is not FailureKind.COLLISION:
                continue
            w.set_robot_positions(res.q[i])
            w.set_object_pose(carried.name, self.kin.tool.CalcPoseInWorld(w.plant_context) @ carried.X_GO)
            with w.carrying(carried.name, self.side):
                robot_bad = w.robot_contacts()
                obj_bad = w.object_contacts([carried.name], tolerance=tol)
            if not robot_bad and not obj_bad:
                res.feasible[i] = True
                res.failures[i] = None
        return res

