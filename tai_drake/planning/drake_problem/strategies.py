"""Realising one plan step by a strategy: retract the arm, drive the base to where the skill starts, then
reach, carry and release with the skill's motion models, every waypoint tracked with IK.

learned: the skill's base and hand motion; stand: the base where IK reaches the grasp (and the place), the
learned hand motion; direct: that base and a textbook reach (``reach``). The first feasible strategy wins.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.learning.motion import phase_frames
from tai_drake.planning.base_path import BaseMotionConfig
from tai_drake.planning.drake_problem.arm_posture import ArmPosture
from tai_drake.planning.drake_problem.carry import Carry
from tai_drake.planning.drake_problem.context import (
    APPROACH_DISTANCE,
    DRIVE_DT,
    DT,
    MAX_STRETCH,
    ContextPart,
    ProblemContext,
)
from tai_drake.planning.drake_problem.paths import (
    ease_bases,
    flipped,
    reanchored_bases,
    straight_final_approach,
)
from tai_drake.planning.drake_problem.reach import DirectReach
from tai_drake.planning.drake_problem.release import Release
from tai_drake.planning.drake_problem.stands import Stands
from tai_drake.planning.drake_problem.step_builder import StepBuilder, StepInProgress
from tai_drake.planning.drake_problem.step_failure import RealisationFailure, StepFailure
from tai_drake.planning.drake_problem.tracking import Tracker
from tai_drake.planning.motion_plan import RobotContext, StepMotion
from tai_drake.planning.plan import PlanStep
from tai_drake.poses import invert, to_rigid_transform, to_rigid_transforms, wrap_angle
from tai_drake.state import BasePose
from tai_drake.world import pr2
from tai_drake.world.failures import Failure
from tai_drake.world.kinematics import Carried, TrackResult

# the hand's orientation along each generated phase (``PhaseMotionModel.generate``)
_ORIENTATIONS = {"reach": "slerp", "manipulate": "learned", "release": "hold"}
_PARKED_DRIVE_EXPANSIONS = 3000  # A* budget of a drive with the idle arm parked (then tucked: the default)


class StepRealiser(ContextPart):
    """The strategies, tried in turn; the retract (the same for every strategy) is planned once per step."""

    def __init__(self, ctx: ProblemContext, posture: ArmPosture, stands: Stands, tracker: Tracker,
                 reach: DirectReach, carry: Carry, release: Release):
        super().__init__(ctx)
        self.posture, self.stands, self.tracker = posture, stands, tracker
        self.reach, self.carrier, self.releaser = reach, carry, release
        self.retracts: dict[bytes, tuple[np.ndarray, Failure | None]] = {}

    def realize(self, context: RobotContext | None, step: PlanStep
                ) -> tuple[StepMotion | None, RealisationFailure | None]:
        """Try the skill as learned (base and gripper from the motion models), then with the base standing
        where IK says the grasp is reachable ("deviate as necessary"): the first feasible motion wins, else
        every strategy's failure."""
        failures = []
        self.retracts = {}  # the retract is the same for every strategy: planned once per step
        for strategy in self.order(step.action):
            self.ctx.say(f"realising: move {step.action} relative to {step.template}, {strategy} strategy")
            motion, failure = self.realize_with(context, step, strategy)
            if failure is None:
                return motion, None
            failures.append((strategy, failure))
        return None, RealisationFailure(tuple(failures))

    def order(self, obj: str) -> tuple[str, ...]:
        """The strategies in the order tried for ``obj``: the configured order, with the one named first
        for this object (``first_strategies``) moved ahead."""
        strategies = self.config.strategies
        first = dict(self.config.first_strategies).get(obj)
        if first not in strategies:
            return strategies
        return (first,) + tuple(s for s in strategies if s != first)

    def realize_with(self, context: RobotContext | None, step: PlanStep, strategy: str
                     ) -> tuple[StepMotion | None, StepFailure | None]:
        w = self.world
        obj = step.action
        skill = self.ctx.learned.skills[obj]
        before, after = step.state_before, step.state_after
        q = (self.ctx.q_start if context is None else context.q).copy()
        torso = float(q[w.torso_index])
        X_OG = skill.grasp
        X_GO = invert(X_OG)
        O_start = before.pose(obj).GetAsMatrix4()
        O_goal = after.pose(obj).GetAsMatrix4()
        w.set_state(before, robot_base=False)
        s = StepInProgress(step, strategy, skill, torso, X_OG, X_GO, O_start, O_goal, StepBuilder(self.ctx, q))
        # 1. retract the arm to the nominal carry configuration (joint interpolation, checked)
        q_ready, why = self._retract(s, q)
        if why:
            return None, why
        # 2. drive to where the skill starts (learned), or to a base from which IK reaches the grasp (stand)
        pre, why = self._drive_target(s, q, q_ready)
        if why:
            return None, why
        why = self._drive(s, q_ready, pre)
        if why:
            return None, why
        # 3. generate the action's motion from here
        q_here, why = self._act(s, s.builder.path[-1].copy())
        if why:
            return None, why
        if skill.motion.articulation is not None:
            cleared = self.posture.clear_articulated(q_here, after, obj, skill.motion.articulation)
            if cleared is not None:
                s.builder.append("clear", cleared, np.full(len(cleared), DT))
        why = s.builder.check_pieces(before, after, obj, s.carried)
        if why:
            return None, why
        return s.builder.finish(after, obj, X_GO, strategy, s.carry), None

    def _retract(self, s: StepInProgress, q: np.ndarray) -> tuple[np.ndarray, StepFailure | None]:
        """The carry configuration the arm retracts to (appended to the path), or why it cannot."""
        q_ready = self.posture.folded(q)
        if np.max(np.abs(q_ready - q)) > 1e-3:
            key = q.tobytes()
            if key not in self.retracts:
                self.retracts[key] = self.posture.retract(q, q_ready)
            qs, failure = self.retracts[key]
            if failure is not None:
                return q_ready, StepFailure("retract", failure)
            s.builder.append("retract", qs, np.full(len(qs), 0.15))
            q_ready = qs[-1].copy()
        return q_ready, None

    def _drive_target(self, s: StepInProgress, q: np.ndarray, q_ready: np.ndarray
                      ) -> tuple[BasePose | None, StepFailure | None]:
        """The free base before the grasp the drive ends at (the stand set when the strategy has one)."""
        if s.strategy in ("stand", "direct"):
            s.stand = self.stands.shared_stand(s.before, s.after, s.O_start @ s.X_OG, s.O_goal @ s.X_OG, q,
                                               s.torso)
            if s.stand is None:
                return None, StepFailure("no stand pose reaches the grasp")
            target = s.stand
        else:
            target = self.stands.learned_grasp_base(s.skill, s.O_start, s.O_goal, q_ready)
        pre = self.stands.pre_pose(s.before, target, q_ready)
        if pre is None:
            return None, StepFailure("drive", detail="no collision-free base before the grasp")
        return pre, None

    def _drive(self, s: StepInProgress, q_ready: np.ndarray, pre: BasePose) -> StepFailure | None:
        """Drive the base to ``pre`` (the idle arm tucked if the parked one does not pass, parked again after):
        appended to the path, else why not."""
        w, before, b = self.world, s.before, s.builder
        approach = pre.as_array()
        start_base = BasePose.from_array(q_ready[w.base_indices])
        goal_base = BasePose.from_array(approach)
        if not (np.hypot(approach[0] - start_base.x, approach[1] - start_base.y) > 0.02
                or abs(wrap_angle(approach[2] - start_base.yaw)) > np.deg2rad(2)):
            return None
        idle = w.arm_indices[self.ctx.idle_side]
        tucked_already = np.allclose(q_ready[idle], pr2.TUCKED_ARM[self.ctx.idle_side])
        # with the tucked arm to fall back on, a drive with the parked arm is given a smaller search: one
        # that needs more (a doorway the parked arm does not pass) is driven tucked instead
        parked = BaseMotionConfig() if tucked_already else replace(BaseMotionConfig(),
                                                                    max_expansions=_PARKED_DRIVE_EXPANSIONS)
        bp = self.ctx.paths.plan(w, before, start_base, goal_base, q_ready, config=parked)
        q_drive, why = q_ready, ""
        if not bp.feasible:
            q_drive, tuck, why = self.posture.tucked_idle(q_ready, before)
            if q_drive is not q_ready:
                bp = self.ctx.paths.plan(w, before, start_base, goal_base, q_drive)
        if not bp.feasible:
            return StepFailure("drive", detail=bp.reason, label_detail="no base path",
                               also=f" (idle arm not tucked: {why})" if why else " (idle arm tucked too)")
        if q_drive is not q_ready:
            b.append("tuck", tuck, np.full(len(tuck), 0.15))
        poses = bp.sample(DRIVE_DT)
        qs = np.array([w.robot_q(p, s.torso, template=q_drive) for p in poses[1:]])
        if len(qs):
            b.append("drive", qs, np.full(len(qs), DRIVE_DT))
        if q_drive is not q_ready:
            q_end = b.path[-1].copy()
            q_park = q_end.copy()
            idle = w.arm_indices[self.ctx.idle_side]
            q_park[idle] = q_ready[idle]
            park, reason = self.posture.idle_arm_path(q_end, q_park, before)
            if reason:
                return StepFailure("drive", detail=f"the idle arm, tucked to pass, cannot park again ({reason})",
                                   label_detail="the idle arm, tucked to pass, cannot park again")
            b.append("park", park, np.full(len(park), 0.15))
        return None

    def _act(self, s: StepInProgress, q_here: np.ndarray) -> tuple[np.ndarray, StepFailure | None]:
        """Reach, carry and release from ``q_here`` (appended to the path): the configuration they end in, or
        why a phase failed."""
        w = self.world
        g, b = w.tool_pose(self.side, q_here).GetAsMatrix4(), q_here[w.base_indices]
        # keep the base at the stand pose where the place is reachable from it too
        s.stand_place = self.stands.placeable_from(s.stand, s.after, s.obj, s.O_goal @ s.X_OG, s.torso, q_here)
        s.carried = Carried(s.obj, RigidTransform(s.X_GO))
        for name in ("reach", "manipulate", "release"):
            self.ctx.say(f"realising: move {s.obj} relative to {s.step.template}, {s.strategy} strategy, {name}")
            traj = self._generated(s, name, g, b)
            g, b = traj.gripper[-1], traj.base[-1]
            also = ""  # why the fall-backs failed too
            X = to_rigid_transforms(traj.gripper[1:])
            here = BasePose.from_array(q_here[w.base_indices])
            bases = self._phase_bases(s, name, traj, X, here, q_here)
            if name == "reach":
                X, res = self._reach(s, X, bases, q_here)
            elif name == "manipulate":
                X, res, also = self.carrier.carry(s, traj, X, bases, here, q_here)
            else:
                X, res = self.releaser.release(s, traj, X, bases, q_here)
            if not res.all_feasible:
                i = res.first_failure
                return q_here, StepFailure(name, res.failures[i], where=f"waypoint {i + 1}/{len(X)}", also=also)
            s.builder.append(name, res.q, np.full(len(res.q), DT))
            q_here = res.q[-1].copy()
        return q_here, None

    def _generated(self, s: StepInProgress, name: str, g: np.ndarray, b: np.ndarray):
        """Phase ``name`` of the skill's motion from where the generated phase before it ended, made only once
        the phases before it are tracked (a reach that fails costs no carry); the carry along the geodesic
        when the learned one flips."""
        motion = s.skill.motion
        traj = _phase_motion(motion, name, s.O_start, s.O_goal, g, b, _ORIENTATIONS[name])
        if name == "manipulate" and flipped(traj, motion.phases["manipulate"], MAX_STRETCH):
            traj = _phase_motion(motion, name, s.O_start, s.O_goal, g, b, "slerp")
        return traj

    def _phase_bases(self, s: StepInProgress, name: str, traj, X: list, here: BasePose, q_here: np.ndarray
                     ) -> list[BasePose]:
        """The base along a phase: in from the pre-grasp base to the stand while the arm reaches, at the stand
        while carrying where the place is reachable from it, else the learned base motion re-anchored."""
        w = self.world
        if s.stand is not None and name == "reach":  # in from the pre-grasp base while the arm reaches
            return ease_bases(BasePose.from_array(q_here[w.base_indices]), s.stand, len(X))
        if s.stand is not None and s.stand_place is not None:
            # the release stands where the carry ended (at the stand, unless a fall-back carry moved it)
            return [s.stand if name == "manipulate" else here] * len(X)
        # the learned base motion, re-anchored to where the base actually is, kept off furniture
        w.set_state(s.before if name == "reach" else s.after, robot_base=False)
        return self.stands.clear_bases(reanchored_bases(traj.base, here), q_here)

    def _reach(self, s: StepInProgress, X: list, bases: list[BasePose], q_here: np.ndarray
               ) -> tuple[list, TrackResult]:
        """The reach: direct (a new stand when it ends elsewhere), else the learned one, straight at the end."""
        w = self.world
        X_grasp = to_rigid_transform(s.O_start @ s.X_OG)
        if s.strategy == "direct":
            w.set_state(s.before, robot_base=False)
            X, res, base = self.reach.direct_reach(q_here, s.stand, s.torso, X_grasp, s.obj)
            if res.all_feasible and base is not s.stand:  # the place is judged from where the reach ended
                s.stand = base
                s.stand_place = self.stands.placeable_from(s.stand, s.after, s.obj, s.O_goal @ s.X_OG, s.torso,
                                                           res.q[-1])
            return X, res
        X = straight_final_approach(X, X_grasp, APPROACH_DISTANCE)
        w.set_state(s.before, robot_base=False)
        res = self.tracker.track_with_contact_window(X, bases, s.torso, q_here, s.obj, at_end=True)
        return X, res


def _phase_motion(motion, name: str, O_start: np.ndarray, O_goal: np.ndarray, g: np.ndarray, b: np.ndarray,
                  orientation: str):
    """One phase as ``ActionMotionModel.generate_action`` makes it in turn (target, frames, a door's carry
    kept on its arc), from gripper ``g`` and base ``b``. Here rather than there: ``learning.motion`` is in
    the learner's code fingerprint, and the shipped models would all be renamed."""
    O_g = motion.on_arc(O_start, O_goal)
    target = {"reach": O_start @ motion.grasp_, "manipulate": O_g @ motion.grasp_, "release": None}[name]
    traj = motion.phases[name].generate(g, b, phase_frames(name, O_start, O_g), target, dt=DT,
                                        orientation=orientation)
    if name == "manipulate" and motion.articulation is not None:
        carried = motion.articulation.project_path(O_start, traj.gripper @ invert(motion.grasp_))
        traj = replace(traj, gripper=carried @ motion.grasp_)
    return traj
