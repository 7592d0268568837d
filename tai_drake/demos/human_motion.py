"""The simulated teacher's motion: a person walks, reaches with a minimum-jerk hand, grasps, moves the
object (lift, carry with a small arc in height, lower; a door along its hinge arc), releases and retracts.

Motion is a piecewise :class:`Timeline` of segments, each moving some streams (object, hand, torso poses as
4x4 matrices) while the others hold their pose. Torso frame: at chest height, upright, +x = facing direction.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform

from tai_drake.demos.format import HAND, TORSO
from tai_drake.demos.human_grasp import UP, frame_with_z, human_grasp
from tai_drake.demos.teacher_scene import SceneKnowledge
from tai_drake.demos.teacher_settings import TeacherSettings
from tai_drake.poses import min_jerk, planar, slerp_matrices, wrap_angle, yaw_of
from tai_drake.scenario import Scenario, TeacherActionSpec
from tai_drake.state import State


def _duration(distance: float, peak_speed: float, minimum: float) -> float:
    return max(minimum, 1.875 * distance / peak_speed)


def _planar_T(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    return planar(x, y, yaw, z).GetAsMatrix4()


Streams = dict[str, np.ndarray]
SegmentFn = Callable[[np.ndarray], dict[str, np.ndarray]]  # local times (n,) -> stream -> (n, 4, 4)


@dataclass
class Timeline:
    """Piecewise motion: each segment moves some streams over [t0, t0 + T); the others hold their pose."""

    current: dict[str, np.ndarray]
    segments: list[tuple[float, float, SegmentFn]] = field(default_factory=list)
    t: float = 0.0

    def add(self, duration: float, fn: SegmentFn | None = None) -> tuple[float, float]:
        t0 = self.t
        if fn is not None:
            end = fn(np.array([duration]))
            self.current = {**self.current, **{k: v[0] for k, v in end.items()}}
        self.segments.append((t0, duration, fn or (lambda tl: {})))
        self.t += duration
        return t0, self.t

    def sample(self, start: dict[str, np.ndarray], rate: float) -> tuple[np.ndarray, Streams]:
        n = int(np.floor(self.t * rate)) + 1
        times = np.arange(n) / rate
        out = {k: np.repeat(v[None], n, 0) for k, v in start.items()}
        held = dict(start)
        for t0, T, fn in self.segments:
            mask = (times >= t0) & (times < t0 + T) if T > 0 else np.zeros(n, bool)
            for k, v in held.items():
                out[k][times >= t0] = v
            if mask.any():
                for k, v in fn(times[mask] - t0).items():
                    out[k][mask] = v
            end = fn(np.array([T]))
            held = {**held, **{k: v[0] for k, v in end.items()}}
            for k, v in held.items():
                out[k][times >= t0 + T] = v
        return times, out


def _interp_pose(A: np.ndarray, B: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses a fraction ``s`` (n,) of the way from A to B (A, B: (n, 4, 4) or (4, 4))."""
    A = np.broadcast_to(A, (len(s), 4, 4))
    B = np.broadcast_to(B, (len(s), 4, 4))
    out = np.tile(np.eye(4), (len(s), 1, 1))
    out[:, :3, 3] = A[:, :3, 3] + s[:, None] * (B[:, :3, 3] - A[:, :3, 3])
    for i in range(len(s)):
        out[i, :3, :3] = slerp_matrices(A[i, :3, :3], B[i, :3, :3], float(s[i]))
    return out


def _torso_path(T0: np.ndarray, T1: np.ndarray, s: np.ndarray) -> np.ndarray:
    y0, y1 = np.arctan2(T0[1, 0], T0[0, 0]), np.arctan2(T1[1, 0], T1[0, 0])
    yaw = y0 + s * wrap_angle(y1 - y0)
    p = T0[:3, 3] + s[:, None] * (T1[:3, 3] - T0[:3, 3])
    return np.stack([_planar_T(*pi, yi) for pi, yi in zip(p, yaw, strict=True)])


def _stand_pose(grasp_W: np.ndarray, from_xy: np.ndarray, height: float, distance: float,
                direction: np.ndarray | None = None) -> np.ndarray:
    """Torso pose ``distance`` in front of a grasp point, facing it (direction: unit horizontal person->grasp)."""
    g = grasp_W[:2, 3]
    if direction is None:
        d = g - from_xy
        direction = d / max(np.linalg.norm(d), 1e-9)
    p = g - distance * direction
    return _planar_T(p[0], p[1], height, float(np.arctan2(direction[1], direction[0])))


# ------------------------------------------------------------------------------ one demonstration


@dataclass(frozen=True)
class Person:
    height: float
    X_rest: np.ndarray  # hand in torso frame when not reaching


def draw_person(rng: np.random.Generator, s: TeacherSettings) -> Person:
    h = rng.uniform(*s.torso_height)
    # right hand hanging by the side, a little forward: fingers down, palm facing the thigh
    rest = frame_with_z(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0]),
                        np.array([rng.uniform(0.08, 0.16), -0.24, -rng.uniform(0.45, 0.52)]))
    return Person(h, rest)


@dataclass
class _Move:
    """What one demonstrated action fixes before it starts: the object's start and goal (4x4), the hand
    on it (``X_OH``), the direction the hand backs off along and where the person stands to grasp.

    ``back_dir`` is turned to the goal once an object has been carried, and the approach segment reads it
    when the timeline is sampled, i.e. after that turn: its pre-grasp arc bends along the goal's back-off
    direction, not the start's. That is how the teacher has always generated demonstrations (changing it
    changes every carried demonstration), so it is kept.
    """

    name: str
    X_start: np.ndarray
    X_goal4: np.ndarray
    X_OH: np.ndarray
    back_dir: np.ndarray
    stand: np.ndarray


def demonstrate_action(tl: Timeline, scenario: Scenario, scene: SceneKnowledge, state: State,
                       action: TeacherActionSpec, X_goal: RigidTransform, person: Person,
                       rng: np.random.Generator, s: TeacherSettings) -> tuple[float, float, float, float]:
    """Append walk + reach, manipulate, release and retract of one action; return its truth times."""
    move = _grasp_move(tl, scene, state, action, X_goal, person, rng, s)
    t_reach_start, t_grasp = _approach(tl, move, person, rng, s)
    if move.name in scene.hinges:
        t_release = _turn_door(tl, move, rng)
    else:
        t_release = _carry(tl, scene, state, action, move, person, rng, s)
    t_retreat = _release_and_retract(tl, move.back_dir, person, rng, s)
    return t_reach_start, t_grasp, t_release, t_retreat


def _grasp_move(tl: Timeline, scene: SceneKnowledge, state: State, action: TeacherActionSpec,
                X_goal: RigidTransform, person: Person, rng: np.random.Generator, s: TeacherSettings) -> _Move:
    """The human grasp on the object and the stand pose in front of it (facing a door along its handle)."""
    name = action.object
    X_start = state.pose(name).GetAsMatrix4()
    torso0 = tl.current[TORSO]
    X_OH, back_dir = human_grasp(action.grasp, name, X_start, torso0[:2, 3], scene, rng)
    H_grasp = X_start @ X_OH
    if name in scene.hinges:
        d = -back_dir[:2] / np.linalg.norm(back_dir[:2])
        stand = _stand_pose(H_grasp, torso0[:2, 3], person.height, s.stand_distance, d)
    else:
        stand = _stand_pose(H_grasp, torso0[:2, 3], person.height, s.stand_distance)
    return _Move(name, X_start, X_goal.GetAsMatrix4(), X_OH, back_dir, stand)


def _approach(tl: Timeline, move: _Move, person: Person, rng: np.random.Generator,
              s: TeacherSettings) -> tuple[float, float]:
    """Walk and reach, then close the fingers; returns when the reach starts and when the grasp holds."""
    torso0 = tl.current[TORSO]
    stand = move.stand
    H_grasp = move.X_start @ move.X_OH
    # walk + reach (the hand starts reaching while the last steps are taken)
    walk_d = float(np.linalg.norm(stand[:2, 3] - torso0[:2, 3]))
    turn = abs(float(wrap_angle(np.arctan2(stand[1, 0], stand[0, 0]) - np.arctan2(torso0[1, 0], torso0[0, 0]))))
    T_walk = 0.0 if walk_d < 0.03 and turn < 0.1 else max(
        _duration(walk_d, rng.uniform(*s.walk_speed), 1.0), turn / 1.2 * 1.875)
    X_rest = person.X_rest
    rest_at_stand = stand @ X_rest
    reach_d = float(np.linalg.norm(H_grasp[:3, 3] - rest_at_stand[:3, 3]))
    T_reach = _duration(reach_d + 0.1, rng.uniform(*s.hand_speed), 0.8)
    t_r = max(0.0, T_walk - rng.uniform(0.3, 0.6))
    T_app = max(T_walk, t_r + T_reach)
    pre = rng.uniform(0.06, 0.10)

    def approach(tloc):
        sw = min_jerk(tloc / T_walk) if T_walk > 0 else np.ones_like(tloc)
        torso = _torso_path(torso0, stand, sw)
        rest = torso @ X_rest
        m = min_jerk((tloc - t_r) / T_reach)
        hand = _interp_pose(rest, H_grasp, m)
        hand[:, :3, 3] += move.back_dir[None] * (pre * np.sin(np.pi * m))[:, None]
        return {TORSO: torso, HAND: hand}

    t_reach_start, _ = tl.add(T_app, approach)
    _, t_grasp = tl.add(rng.uniform(0.25, 0.45))  # fingers close; then the object starts to move
    return t_reach_start, t_grasp


def _turn_door(tl: Timeline, move: _Move, rng: np.random.Generator) -> float:
    """Swing a door about its hinge to the goal angle, the person following the handle; returns when the
    hand lets go."""
    name, X_start, X_goal4, X_OH, stand = move.name, move.X_start, move.X_goal4, move.X_OH, move.stand
    X_hinge = X_start  # the door frame is on its hinge axis
    theta = float(wrap_angle(yaw_of(RigidTransform(np.linalg.inv(X_start) @ X_goal4))))
    r_handle = float(np.linalg.norm(X_OH[:2, 3]))
    T_man = _duration(abs(theta) * r_handle, rng.uniform(0.5, 0.8), 1.5)
    stand_rel = np.linalg.inv(X_hinge) @ stand
    follow = rng.uniform(0.4, 0.6)

    def manipulate(tloc):
        th = theta * min_jerk(tloc / T_man)
        door = np.stack([X_hinge @ _planar_T(0.0, 0.0, 0.0, a) for a in th])
        hand = door @ X_OH
        torso = np.stack([X_hinge @ _planar_T(0.0, 0.0, 0.0, follow * a) @ stand_rel for a in th])
        for k in range(len(th)):  # keep facing the hand
            d = hand[k, :2, 3] - torso[k, :2, 3]
            torso[k] = _planar_T(*torso[k, :3, 3], float(np.arctan2(d[1], d[0])))
        return {name: door, HAND: hand, TORSO: torso}

    _, t_release = tl.add(T_man, manipulate)
    return t_release


def _carry(tl: Timeline, scene: SceneKnowledge, state: State, action: TeacherActionSpec, move: _Move,
           person: Person, rng: np.random.Generator, s: TeacherSettings) -> float:
    """Lift (a side grasp pulls out toward the person first), carry in a small arc, lower; returns the
    release time and turns ``move.back_dir`` to the object at its goal."""
    name, X_start, X_goal4, X_OH = move.name, move.X_start, move.X_goal4, move.X_OH
    back_dir, stand = move.back_dir, move.stand
    clear = _clearance_over(scene, state, name, X_goal4)
    h_place = clear + rng.uniform(0.04, 0.07)
    if action.grasp == "side":  # pull it out toward the person first (it may stand in a cabinet)
        out = np.array([back_dir[0], back_dir[1], 0.0]) / np.linalg.norm(back_dir[:2])  # toward the person
        leg1 = UP * rng.uniform(0.02, 0.035) + out * rng.uniform(0.22, 0.30)
    else:
        leg1 = UP * max(rng.uniform(0.06, 0.10), h_place + X_goal4[2, 3] - X_start[2, 3])
    p0, pg = X_start[:3, 3], X_goal4[:3, 3]
    p1 = p0 + leg1
    p2 = pg + UP * h_place
    legs = [p1 - p0, p2 - p1, pg - p2]
    v = rng.uniform(*s.carry_speed)
    T = [_duration(float(np.linalg.norm(d)), v, 0.5) for d in legs]
    H_goal = X_goal4 @ X_OH
    stand_goal = _stand_pose(H_goal, stand[:2, 3], person.height, s.stand_distance)
    walk2 = float(np.linalg.norm(stand_goal[:2, 3] - stand[:2, 3]))
    walks = walk2 > 0.35
    if walks:
        T[1] = max(T[1], _duration(walk2, rng.uniform(*s.walk_speed), 1.0))
    starts = [0.0, 0.6 * T[0], 0.6 * T[0] + T[1] - 0.4 * T[2]]
    T_man = starts[2] + T[2]
    R0, Rg = X_start[:3, :3], X_goal4[:3, :3]
    turn_face = stand.copy()
    if not walks:  # turn toward where the object goes
        d = H_goal[:2, 3] - stand[:2, 3]
        turn_face = _planar_T(*stand[:3, 3], float(np.arctan2(d[1], d[0])) * 0.5
                              + 0.5 * float(np.arctan2(stand[1, 0], stand[0, 0])))

    def manipulate(tloc):
        p = np.repeat(p0[None], len(tloc), 0)
        for d, t0, Tk in zip(legs, starts, T, strict=True):
            p = p + d[None] * min_jerk((tloc - t0) / Tk)[:, None]
        u = min_jerk(tloc / T_man)
        obj = np.tile(np.eye(4), (len(tloc), 1, 1))
        obj[:, :3, 3] = p
        for k in range(len(tloc)):
            obj[k, :3, :3] = slerp_matrices(R0, Rg, float(u[k]))
        if walks:
            torso = _torso_path(stand, stand_goal, min_jerk((tloc - starts[1]) / T[1]))
        else:
            torso = _torso_path(stand, turn_face, u)
        return {name: obj, HAND: obj @ X_OH, TORSO: torso}

    _, t_release = tl.add(T_man, manipulate)
    # back off the way the hand came, now relative to the object at its goal
    move.back_dir = UP.copy() if action.grasp == "top" else X_goal4[:3, :3] @ (X_start[:3, :3].T @ back_dir)
    return t_release


def _release_and_retract(tl: Timeline, back_dir: np.ndarray, person: Person, rng: np.random.Generator,
                         s: TeacherSettings) -> float:
    """Open the hand, retract it to the rest pose backing off along ``back_dir``; returns the end time."""
    X_rest = person.X_rest
    tl.add(rng.uniform(0.2, 0.4))
    torso_r = tl.current[TORSO]
    hand_r = tl.current[HAND]
    rest = torso_r @ X_rest
    T_ret = _duration(float(np.linalg.norm(rest[:3, 3] - hand_r[:3, 3])) + 0.06, rng.uniform(*s.hand_speed), 0.7)
    off = rng.uniform(0.04, 0.07)

    def retract(tloc):
        m = min_jerk(tloc / T_ret)
        hand = _interp_pose(hand_r, rest, m)
        hand[:, :3, 3] += back_dir[None] * (off * np.sin(np.pi * m))[:, None]
        return {HAND: hand}

    _, t_retreat = tl.add(T_ret, retract)
    return t_retreat


def _clearance_over(scene: SceneKnowledge, state: State, name: str, X_goal: np.ndarray) -> float:
    """How far the tops of other objects whose footprint contains the goal rise above the goal's bottom."""
    best = 0.0
    p = X_goal[:3, 3]
    for other, X in state.objects.items():
        if other == name:
            continue
        lo, hi = scene.bounds[other]
        local = X.inverse().multiply(p)
        if np.all(local[:2] >= lo[:2]) and np.all(local[:2] <= hi[:2]) and local[2] >= lo[2] - 0.01:
            top = X.multiply(np.array([0.0, 0.0, hi[2]]))[2]
            if top > p[2] + 0.005:
                best = max(best, float(top - p[2]))
    return best



def start_torso(scenario: Scenario, rng: np.random.Generator, height: float) -> np.ndarray:
    r = scenario.sampling.robot
    b = scenario.initial_state.robot.base
    x = rng.uniform(*r.x) if r.x else b[0]
    y = rng.uniform(*r.y) if r.y else b[1]
    yaw = np.radians(rng.uniform(*r.yaw_deg) if r.yaw_deg else b[2])
    return _planar_T(x, y, height, yaw)


