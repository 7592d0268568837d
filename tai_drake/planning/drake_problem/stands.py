"""Base poses to drive to and stand at: where IK reaches the grasp or the place (with the object held),
the porter's walk under the hand, learned base paths kept off the furniture, the free base before a grasp."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.learning.motion import phase_frames
from tai_drake.planning.base_checker import BASE_LINK
from tai_drake.planning.drake_problem.arm_posture import RETRACT_BASE_BACKOFF
from tai_drake.planning.drake_problem.context import PRE_GRASP_BACKOFFS, ContextPart
from tai_drake.planning.drake_problem.paths import behind, following_bases, smoothstep
from tai_drake.poses import invert, to_rigid_transform, wrap_angle
from tai_drake.state import BasePose, State
from tai_drake.world.kinematics import Carried

# driving with the object to a base that reaches the place: besides the one IK finds first, bases that
# face the place from this many headings around it, this far off (m), the nearest few (this many) tried
_PLACE_RING_HEADINGS = 8
_PLACE_RING_DISTANCE = 0.7
_PLACE_RING_TRIES = 2
# m the body and upper arm of a stand keep from everything, where one of the first so many collision-free
# candidates does: the learned hand motion from a stand must not sweep the upper arm into an open door
_STAND_CLEARANCE = 0.03
_STAND_CLEARANCE_CHECKS = 24


class Stands(ContextPart):
    """Base stands, place stands, porter and clear bases, pre-poses."""

    def stand_base(self, state: State, X_WG: RigidTransform, carried: Carried | None = None, *,
                    hold_torso: bool = False, facing_from: np.ndarray | None = None) -> BasePose | None:
        self.world.set_state(state, robot_base=False)
        res = self.kin.reachable(X_WG, carried=carried, rng=np.random.default_rng(0),
                                 back_offs=(0.0, 0.1, 0.2), torso=self.ctx.torso if hold_torso else None,
                                 facing_from=facing_from, clearance=_STAND_CLEARANCE,
                                 clearance_checks=_STAND_CLEARANCE_CHECKS)
        return res.base(self.world) if res.success else None

    def shared_stand(self, before: State, after: State, G_grasp: np.ndarray, G_place: np.ndarray,
                      q_seed: np.ndarray, torso: float) -> BasePose | None:
        """A base pose from which both the grasp and the place are reachable, else one reaching the grasp."""
        X_grasp, X_place = to_rigid_transform(G_grasp), to_rigid_transform(G_place)
        here = q_seed[self.world.base_indices]
        first = self.stand_base(before, X_grasp, facing_from=here)
        candidates = [first, self.stand_base(after, X_place, facing_from=here)]
        for b in candidates:
            if b is None:
                continue
            self.world.set_state(before, robot_base=False)
            ok_grasp = self.kin.solve(X_grasp, base=b, torso=torso, q_seed=q_seed, restarts=1).success
            self.world.set_state(after, robot_base=False)
            ok_place = self.kin.solve(X_place, base=b, torso=torso, q_seed=q_seed, collision_free=False,
                                      restarts=1).success
            if ok_grasp and ok_place:
                return b
        return first

    def placeable_from(self, base: BasePose | None, after: State, obj: str, G_place: np.ndarray, torso: float,
                        q_seed: np.ndarray) -> BasePose | None:
        """``base`` when IK reaches the place from it with the object held (collisions judged later), else None."""
        if base is None:
            return None
        self.world.set_state(after, robot_base=False)
        with self.world.carrying(obj, self.side):
            ok = self.kin.solve(to_rigid_transform(G_place), base=base, torso=torso, q_seed=q_seed, carried=None,
                                collision_free=False, restarts=1).success
        return base if ok else None

    def place_stands(self, after: State, X_place: RigidTransform, carried: Carried, here: BasePose
                      ) -> Iterator[BasePose]:
        """Bases from which IK reaches the place holding the object (torso held), to drive to, nearest to
        ``here`` first: the one ``_stand_base`` finds, and those found from seeds facing the place from
        ``_PLACE_RING_HEADINGS`` headings around it (``_PLACE_RING_TRIES`` of these at most).

        The base IK finds first may lie where a drive with the object gets to only the long way round, or not
        at all: a side-grasped box to be set down turned toward a table's far end may be reached first
        from beyond that end, past a narrow gap between table and cabinet, though it is reached from the
        table's near end as well."""
        w = self.world
        first = self.stand_base(after, X_place, carried, hold_torso=True, facing_from=here.as_array())
        p = X_place.translation()
        found: list[BasePose] = []
        w.set_state(after, robot_base=False)
        for k in range(_PLACE_RING_HEADINGS):
            yaw = 2.0 * np.pi * k / _PLACE_RING_HEADINGS
            seed = self.ctx.q_start.copy()
            seed[w.base_indices] = [p[0] - _PLACE_RING_DISTANCE * np.cos(yaw),
                                    p[1] - _PLACE_RING_DISTANCE * np.sin(yaw), yaw]
            res = self.kin.solve(X_place, q_seed=seed, carried=carried, torso=self.ctx.torso, restarts=1,
                                 rng=np.random.default_rng(k))
            if not res.success:
                continue
            b = res.base(w)
            if all(np.hypot(b.x - o.x, b.y - o.y) > 0.05 or abs(wrap_angle(b.yaw - o.yaw)) > 0.2
                   for o in found + ([first] if first is not None else [])):
                found.append(b)
        found.sort(key=lambda b: np.hypot(b.x - here.x, b.y - here.y))
        stands = ([first] if first is not None else []) + found[:_PLACE_RING_TRIES]
        yield from sorted(stands, key=lambda b: np.hypot(b.x - here.x, b.y - here.y))

    def porter_bases(self, X, here: BasePose, after: State, G_place: np.ndarray, obj: str
                      ) -> list[BasePose] | None:
        """Carry with the base walking along under the hand (``following_bases``), easing over the last
        half into a base from which IK reaches the place (None when there is none)."""
        place = self.stand_base(after, to_rigid_transform(G_place), Carried(obj, RigidTransform(
            invert(self.ctx.learned.skills[obj].grasp))), hold_torso=True, facing_from=here.as_array())
        if place is None:
            return None
        follow = following_bases(X, here)
        n = len(follow)
        out = []
        for i, b in enumerate(follow):
            a = smoothstep((i / max(1, n - 1) - 0.5) / 0.35)
            dyaw = wrap_angle(place.yaw - b.yaw)
            out.append(BasePose(b.x + a * (place.x - b.x), b.y + a * (place.y - b.y), float(wrap_angle(b.yaw + a * dyaw))))
        return out

    def clear_bases(self, bases: list[BasePose], q: np.ndarray, max_back: float = 0.1, step: float = 0.01
                     ) -> list[BasePose]:
        """A learned base path backed off along its heading where the base itself would touch the furniture
        (a re-anchored demonstration brushes a table edge by millimetres): the arm reaches the little extra.
        Offsets are spread over their neighbours so the base path stays smooth."""
        w = self.world
        back = np.zeros(len(bases))
        for i in sorted(set(range(0, len(bases), 5)) | {len(bases) - 1}):  # the spread covers the rest
            b = bases[i]
            ux, uy = np.cos(b.yaw), np.sin(b.yaw)
            back[i] = max_back
            for k in range(int(round(max_back / step)) + 1):
                w.set_robot_positions(w.robot_q(BasePose(b.x - k * step * ux, b.y - k * step * uy, b.yaw),
                                                float(q[w.torso_index]), template=q))
                if not any(BASE_LINK in (hit.a, hit.b) for hit in w.robot_contacts()):
                    back[i] = k * step
                    break
        if not back.any():
            return bases
        n = len(back)
        # a max over +-10 then a mean over +-5 waypoints: every checked waypoint's offset holds for its
        # unchecked neighbours, and the base eases into and out of it
        wide = np.array([back[max(0, i - 10):i + 11].max() for i in range(n)])
        smooth = np.array([wide[max(0, i - 5):i + 6].mean() for i in range(n)])
        return [behind(b, d) for b, d in zip(bases, smooth, strict=True)]

    def learned_grasp_base(self, skill, O_start: np.ndarray, O_goal: np.ndarray, q: np.ndarray) -> BasePose:
        """Where the learned reach brings the base, relative to the object (the reach ends at the grasp)."""
        w = self.world
        reach = skill.motion.phases["reach"].generate(
            w.tool_pose(self.side, q).GetAsMatrix4(), q[w.base_indices], phase_frames("reach", O_start, O_goal),
            O_start @ skill.grasp, dt=0.1, orientation="slerp")
        return BasePose.from_array(reach.base[-1])

    def drive_origin(self, state: State, start: BasePose, q_ready: np.ndarray) -> BasePose:
        """Where a drive from ``start`` begins: ``start`` itself when the robot stands free there with its
        arms in ``q_ready``, else the base backed up as the retract backs it (a robot that stopped at a
        table, its hand over it, cannot fold its arm where it stands: the folded upper arm meets the top)."""
        w = self.world
        w.set_state(state, robot_base=False)
        w.set_robot_positions(w.robot_q(start, float(q_ready[w.torso_index]), template=q_ready))
        return start if not w.robot_contacts() else behind(start, RETRACT_BASE_BACKOFF)

    def pre_pose(self, state: State, target: BasePose, q_ready: np.ndarray) -> BasePose | None:
        """A base pose ``PRE_GRASP_BACKOFFS`` behind ``target`` (along its heading) that is free with the arm
        in its carry configuration: the drive ends there and the reach brings the base in. Driving right up
        to the grasp base with the arm held out in front would push the hand into a cabinet or a table."""
        w = self.world
        w.set_state(state, robot_base=False)
        for back in PRE_GRASP_BACKOFFS:
            pre = behind(target, back)
            w.set_robot_positions(w.robot_q(pre, float(q_ready[w.torso_index]), template=q_ready))
            if not w.robot_contacts():
                return pre
        return None

