"""The simulated human teacher: demonstrations as a markerless tracking pipeline would record them.

A person (not the robot) walks to each object, reaches with a minimum-jerk hand profile, grasps it with a
*human* hand pose (palm down over a handle, palm on the side of a box, wrapped round a door handle), moves
it (lift, carry with a small arc in height, lower; a door along its hinge arc), releases, retracts and moves
on. The intention has real ambiguity: a goal mode is drawn at random per action and jittered, start states
and action orders vary. Poses are then corrupted like a real tracker's (white and low-frequency noise,
short dropouts). The generator also returns its ground truth (phase times) for tests only; the segmenter
never sees it.

Hand frame (documented in ``scenarios/demos/README.md``): origin at the palm centre, +z out of the palm
(toward what is grasped), +x along the fingers. Torso frame: at chest height, upright, +x = facing direction.
Every random choice comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation

from tai_drake.demos.format import (
    HAND,
    MAX_DROPOUT_FRAMES,
    TORSO,
    Demonstration,
    write_demonstration,
    write_json_atomic,
)
from tai_drake.poses import min_jerk, planar, slerp_matrices, wrap_angle, yaw_of
from tai_drake.scenario import Scenario, TeacherActionSpec
from tai_drake.state import State
from tai_drake.success import check_relations, world_bounds

UP = np.array([0.0, 0.0, 1.0])


class GenerationError(ValueError):
    """The teacher cannot produce a valid demonstration (infeasible scenario, bad request)."""


@dataclass(frozen=True)
class TeacherSettings:
    """Human motion and tracker noise. Defaults follow the brief: 30 Hz, mm-level noise, ~1 % dropouts."""

    frame_rate: float = 30.0
    walk_speed: tuple[float, float] = (0.8, 1.0)  # peak torso speed, m/s
    hand_speed: tuple[float, float] = (0.6, 1.0)  # peak hand speed while reaching, m/s
    carry_speed: tuple[float, float] = (0.5, 0.8)  # peak object speed, m/s
    stand_distance: float = 0.45  # torso to grasp point, horizontal
    torso_height: tuple[float, float] = (1.25, 1.40)
    noise: bool = True
    sigma_object: float = 0.003
    sigma_hand: float = 0.005
    sigma_torso: float = 0.004
    sigma_rot_object_deg: float = 1.0
    sigma_rot_hand_deg: float = 1.5
    sigma_rot_torso_deg: float = 1.0
    drift_position: float = 0.0015  # amplitude of the low-frequency jitter, m
    drift_rotation_deg: float = 0.3
    dropout_rate: float = 0.004  # per frame and stream: start of a 1-3 frame dropout (~0.8 % of frames lost)
    max_goal_attempts: int = 60
    max_demo_attempts: int = 20


@dataclass(frozen=True)
class ActionTruth:
    """When one demonstrated action's phases begin and end (s): reach, manipulate = [grasp, release], release."""

    object: str
    reach_start: float
    grasp: float
    release: float
    retreat_end: float
    mode: int = 0  # which of the teacher's goal modes was drawn

    def to_dict(self) -> dict:
        return {"object": self.object, "reach_start": round(self.reach_start, 6), "grasp": round(self.grasp, 6),
                "release": round(self.release, 6), "retreat_end": round(self.retreat_end, 6), "mode": self.mode}


@dataclass(frozen=True, eq=False)
class GeneratedDemo:
    """A demonstration, the frames written as null (tracker dropouts), and the generator's ground truth."""

    demonstration: Demonstration
    dropped: dict[str, np.ndarray]
    truth: tuple[ActionTruth, ...]
    start_state: State
    final_state: State
    clean_hand: np.ndarray  # (F, 4, 4) noise-free hand poses (tests: hinge circle)
    kind: str = "task"

    def truth_dict(self) -> dict:
        names = self.start_state.names
        return {"kind": self.kind, "actions": [a.to_dict() for a in self.truth],
                "start_state": {n: _pose_list(self.start_state.pose(n)) for n in names},
                "final_state": {n: _pose_list(self.final_state.pose(n)) for n in names}}


def _pose_list(X: RigidTransform) -> list[float]:
    p, q = X.translation(), RotationMatrix(X.rotation()).ToQuaternion()
    return [round(float(v), 6) for v in (*p, q.w(), q.x(), q.y(), q.z())]


# ------------------------------------------------------------------------------ small pose helpers


def _duration(distance: float, peak_speed: float, minimum: float) -> float:
    return max(minimum, 1.875 * distance / peak_speed)


def _planar_T(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    return planar(x, y, yaw, z).GetAsMatrix4()


def _frame(z_axis: np.ndarray, x_hint: np.ndarray, p: np.ndarray) -> np.ndarray:
    """4x4 with the given z axis and x as close as possible to ``x_hint``."""
    z = z_axis / np.linalg.norm(z_axis)
    x = x_hint - np.dot(x_hint, z) * z
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = p
    return T


def _rot(rotvec) -> np.ndarray:
    return Rotation.from_rotvec(rotvec).as_matrix()


# ------------------------------------------------------------------------------ scene knowledge


@dataclass(frozen=True)
class SceneKnowledge:
    """What the person knows of the scene: frames of the models, geometry bounds, door hinges."""

    handles: dict[str, np.ndarray]  # object -> X_OH of its ``handle`` frame (4x4)
    hinges: dict[str, np.ndarray]  # door -> X_W of the hinge frame (door pose when closed)
    bounds: dict[str, tuple[np.ndarray, np.ndarray]]


def scene_knowledge(world, scenario: Scenario) -> SceneKnowledge:
    """What the simulated teacher knows of the scene: the doors' handles and hinges (never the learner's input)."""
    plant = world.plant
    handles, hinges = {}, {}
    init = scenario.initial()
    for o in scenario.objects:
        inst = world.models.object_instances[o.name]
        if plant.HasFrameNamed("handle", inst):
            handles[o.name] = plant.GetFrameByName("handle", inst).GetFixedPoseInBodyFrame().GetAsMatrix4()
        if o.hinge is not None:
            carrier = world.models.object_instances[o.hinge.parent]
            X_PH = plant.GetFrameByName(o.hinge.frame, carrier).GetFixedPoseInBodyFrame()
            hinges[o.name] = (init.pose(o.hinge.parent) @ X_PH).GetAsMatrix4()
    return SceneKnowledge(handles, hinges, world_bounds(world))


# ------------------------------------------------------------------------------ start states and goals


def sample_start_state(scenario: Scenario, world, rng: np.random.Generator, max_attempts: int | None = None) -> State:
    """A start state drawn from the scenario's ``sampling`` ranges, collision-free with every object supported."""
    init = scenario.initial()
    ranges = scenario.sampling.objects
    attempts = max_attempts or scenario.sampling.max_attempts
    hinged = {o.name for o in scenario.objects if o.hinge is not None}
    for _ in range(attempts):
        objects = dict(init.objects)
        for name, rng_spec in ranges.items():
            if rng_spec.follow:
                continue
            X0 = init.pose(name)
            p = X0.translation().copy()
            yaw = yaw_of(X0)
            if rng_spec.x:
                p[0] = rng.uniform(*rng_spec.x)
            if rng_spec.y:
                p[1] = rng.uniform(*rng_spec.y)
            if rng_spec.yaw_deg:
                yaw = np.radians(rng.uniform(*rng_spec.yaw_deg))
            objects[name] = RigidTransform(RotationMatrix.MakeZRotation(yaw), p)
        for name, rng_spec in ranges.items():
            if rng_spec.follow:  # keep the start pose relative to the followed object (a lid on its box)
                X_rel = init.pose(rng_spec.follow).inverse() @ init.pose(name)
                objects[name] = objects[rng_spec.follow] @ X_rel
        state = State(objects)
        world.set_state(state, robot_base=False)
        if world.object_contacts(list(scenario.movable_objects)):
            continue
        if all(world.is_supported(n) for n in scenario.movable_objects if n not in hinged):
            return state
    raise GenerationError(f"{scenario.source}: sampling.objects: no collision-free, supported start state in "
                          f"{attempts} draws from the sampling ranges")


def sample_goal(scenario: Scenario, world, state: State, action: TeacherActionSpec, rng: np.random.Generator,
                settings: TeacherSettings = TeacherSettings()) -> tuple[RigidTransform, int]:
    """A goal pose for ``action.object`` (mode drawn at random, jittered), collision-free and supported."""
    name = action.object
    hinged = scenario.object(name).hinge is not None
    for _ in range(settings.max_goal_attempts):
        mode = int(rng.integers(len(action.modes))) if action.modes else 0
        X_mode = action.modes[mode].transform() if action.modes else RigidTransform()
        jx = np.asarray(action.jitter_xyz, float) * rng.uniform(-1.0, 1.0, 3)
        jyaw = np.radians(action.jitter_yaw_deg) * rng.uniform(-1.0, 1.0)
        X_ref = state.pose(name) if action.reference == "self" else state.pose(action.reference)
        if action.reference != "self" and scenario.object(action.reference).symmetry == "z":
            # a round reference's yaw is an arbitrary label nobody sees: modes are taken in the room's axes at
            # its position (else "next to the bowl" lands on a random side, the object turned at random)
            X_ref = RigidTransform(X_ref.translation())
        if hinged:  # a door turns about its hinge: only the angle of the mode counts
            angle = yaw_of(X_mode) + jyaw
            hinge = scenario.object(name).hinge
            angle = float(np.clip(angle, np.radians(hinge.lower_deg), np.radians(hinge.upper_deg)))
            X_goal = X_ref @ RigidTransform(RotationMatrix.MakeZRotation(angle))
        else:
            X_goal = X_ref @ X_mode @ RigidTransform(RotationMatrix.MakeZRotation(jyaw), jx)
        goal_state = state.with_object(name, X_goal)
        world.set_state(goal_state, robot_base=False)
        if world.object_contacts([name]):
            continue
        if not hinged and not world.is_supported(name):
            continue
        return X_goal, mode
    raise GenerationError(f"{scenario.source}: teacher action on {name!r}: no collision-free, supported goal in "
                          f"{settings.max_goal_attempts} draws (check teacher.actions modes and jitter)")


# ------------------------------------------------------------------------------ human grasps


def human_grasp(kind: str, name: str, X_WO: np.ndarray, torso_xy: np.ndarray, scene: SceneKnowledge,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A human hand pose ``X_OH`` on the object, and the unit direction the hand backs off along (world).

    top: palm down over the handle (or the top face), fingers pointing away from the person, offsets of
    a few cm and a 10-20 deg twist; side: palm flat on the face turned toward the person; handle: hand
    wrapped round a door handle, palm toward the door.
    """
    lo, hi = scene.bounds[name]
    R_WO = X_WO[:3, :3]
    to_obj = X_WO[:2, 3] - torso_xy
    fwd = np.array([*to_obj / max(np.linalg.norm(to_obj), 1e-9), 0.0])  # world, horizontal, person -> object
    fwd_O = R_WO.T @ fwd
    twist = np.radians(rng.uniform(10.0, 20.0)) * rng.choice([-1.0, 1.0])
    tilt = np.radians(rng.uniform(-6.0, 6.0, 2))
    if kind == "handle":
        X_OHd = scene.handles[name]
        p = X_OHd[:3, 3] + X_OHd[:3, 0] * 0.03 + X_OHd[:3, 2] * rng.uniform(-0.015, 0.015)
        T = _frame(-X_OHd[:3, 0], X_OHd[:3, 1], p)
        T[:3, :3] = T[:3, :3] @ _rot([0.0, 0.0, np.radians(rng.uniform(-8.0, 8.0))]) @ _rot([*tilt, 0.0])
        return T, X_WO[:3, :3] @ X_OHd[:3, 0]
    if kind == "top":
        if name in scene.handles:
            base = scene.handles[name][:3, 3] + np.array([0.0, 0.0, 0.035])
        else:
            base = np.array([0.0, 0.0, hi[2] + 0.025])
        axes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], float)
        x_hint = axes[int(np.argmax(axes @ fwd_O))]
        p = base + np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.006, 0.006), rng.uniform(0.0, 0.01)])
        T = _frame(np.array([0.0, 0.0, -1.0]), x_hint, p)
        T[:3, :3] = _rot([0.0, 0.0, twist]) @ T[:3, :3] @ _rot([*tilt, 0.0])
        return T, UP.copy()
    if kind == "side":
        axes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], float)
        n = axes[int(np.argmax(axes @ -fwd_O))]  # face normal pointing at the person
        k = int(np.argmax(np.abs(n)))
        face = hi[k] if n[k] > 0 else lo[k]
        p = np.zeros(3)
        p[k] = face + np.sign(n[k]) * 0.025
        p[1 - k] = 0.5 * (lo[1 - k] + hi[1 - k]) + rng.uniform(-0.02, 0.02)
        p[2] = lo[2] + (hi[2] - lo[2]) * rng.uniform(0.45, 0.6)
        side = np.cross(UP, n)  # fingers round the left edge (a right hand)
        T = _frame(-n, side, p)
        T[:3, :3] = T[:3, :3] @ _rot([0.0, 0.0, np.radians(rng.uniform(-10.0, 10.0))]) @ _rot(
            [np.radians(rng.uniform(-6, 6)), twist * 0.5, 0.0])
        return T, R_WO @ n
    raise GenerationError(f"unknown human grasp kind {kind!r} (known: top, side, handle)")


# ------------------------------------------------------------------------------ the timeline


Streams = dict[str, np.ndarray]
SegmentFn = Callable[[np.ndarray], dict[str, np.ndarray]]  # local times (n,) -> stream -> (n, 4, 4)


@dataclass
class _Timeline:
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
class _Person:
    height: float
    X_rest: np.ndarray  # hand in torso frame when not reaching


def _person(rng: np.random.Generator, s: TeacherSettings) -> _Person:
    h = rng.uniform(*s.torso_height)
    # right hand hanging by the side, a little forward: fingers down, palm facing the thigh
    rest = _frame(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0]),
                  np.array([rng.uniform(0.08, 0.16), -0.24, -rng.uniform(0.45, 0.52)]))
    return _Person(h, rest)


def _demonstrate_action(tl: _Timeline, scenario: Scenario, scene: SceneKnowledge, state: State,
                        action: TeacherActionSpec, X_goal: RigidTransform, person: _Person,
                        rng: np.random.Generator, s: TeacherSettings) -> tuple[float, float, float, float]:
    """Append walk + reach, manipulate, release and retract of one action; return its truth times."""
    name = action.object
    X_start = state.pose(name).GetAsMatrix4()
    X_goal4 = X_goal.GetAsMatrix4()
    torso0 = tl.current[TORSO]
    hinged = name in scene.hinges
    X_OH, back_dir = human_grasp(action.grasp, name, X_start, torso0[:2, 3], scene, rng)
    H_grasp = X_start @ X_OH
    if hinged:
        d = -back_dir[:2] / np.linalg.norm(back_dir[:2])
        stand = _stand_pose(H_grasp, torso0[:2, 3], person.height, s.stand_distance, d)
    else:
        stand = _stand_pose(H_grasp, torso0[:2, 3], person.height, s.stand_distance)

    # --- walk + reach (the hand starts reaching while the last steps are taken)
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
        hand[:, :3, 3] += back_dir[None] * (pre * np.sin(np.pi * m))[:, None]
        return {TORSO: torso, HAND: hand}

    t_reach_start, _ = tl.add(T_app, approach)
    _, t_grasp = tl.add(rng.uniform(0.25, 0.45))  # fingers close; then the object starts to move

    # --- manipulate
    if hinged:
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
    else:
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
        back_dir = UP.copy() if action.grasp == "top" else X_goal4[:3, :3] @ (X_start[:3, :3].T @ back_dir)

    # --- release: open the hand, retract to the rest pose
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
    return t_reach_start, t_grasp, t_release, t_retreat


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


def _noisy(T: np.ndarray, times: np.ndarray, sigma: float, sigma_rot: float, drift: float, drift_rot: float,
           rng: np.random.Generator, yaw_only: bool = False) -> np.ndarray:
    """Tracker noise: white position/orientation noise plus a slow sinusoidal wander."""
    n = len(T)
    out = T.copy()

    def wander(amplitude, dims):
        f = rng.uniform(0.15, 0.8, (dims, 2))
        ph = rng.uniform(0, 2 * np.pi, (dims, 2))
        return amplitude * 0.5 * np.sum(np.sin(2 * np.pi * f[None] * times[:, None, None] + ph[None]), axis=2)

    out[:, :3, 3] += rng.normal(0.0, sigma, (n, 3)) + wander(drift, 3)
    if yaw_only:
        dyaw = rng.normal(0.0, sigma_rot, n) + wander(drift_rot, 1)[:, 0]
        rv = np.zeros((n, 3))
        rv[:, 2] = dyaw
    else:
        rv = rng.normal(0.0, sigma_rot, (n, 3)) + wander(drift_rot, 3)
    out[:, :3, :3] = T[:, :3, :3] @ Rotation.from_rotvec(rv).as_matrix()
    return out


def _dropouts(n: int, rate: float, rng: np.random.Generator) -> np.ndarray:
    """Untracked frames: runs of 1-3, never merged into a run longer than the loader interpolates."""
    dropped = np.zeros(n, bool)
    starts = np.flatnonzero(rng.random(n) < rate)
    lengths = rng.integers(1, 4, len(starts))
    for a, k in zip(starts, lengths, strict=True):
        if 3 <= a < n - 6:
            lo, hi = a, a + k
            while lo > 0 and dropped[lo - 1]:
                lo -= 1
            while hi < n and dropped[hi]:
                hi += 1
            if hi - lo <= MAX_DROPOUT_FRAMES:
                dropped[a:a + k] = True
    return dropped


def _apply_offscreen(scenario: Scenario, world, state: State, actions: Sequence[TeacherActionSpec],
                     rng: np.random.Generator, s: TeacherSettings) -> State:
    """Actions done before recording starts (an action demonstration needs its predecessors' effects)."""
    for a in actions:
        X, _ = sample_goal(scenario, world, state, a, rng, s)
        state = state.with_object(a.object, X)
    return state


def _start_torso(scenario: Scenario, rng: np.random.Generator, height: float) -> np.ndarray:
    r = scenario.sampling.robot
    b = scenario.initial_state.robot.base
    x = rng.uniform(*r.x) if r.x else b[0]
    y = rng.uniform(*r.y) if r.y else b[1]
    yaw = np.radians(rng.uniform(*r.yaw_deg) if r.yaw_deg else b[2])
    return _planar_T(x, y, height, yaw)


def generate_demonstration(scenario: Scenario, rng: np.random.Generator, *, world=None, kind: str = "task",
                           action: str | None = None, settings: TeacherSettings = TeacherSettings(),
                           source: str = "simulated teacher") -> GeneratedDemo:
    """One demonstration: the whole task (``kind="task"``) or one action (``kind="action"``, ``action`` = object).

    Redraws until the final state satisfies the scenario's success relations (the ones on the demonstrated
    objects for an action demonstration).
    """
    from tai_drake.world.planning_world import PlanningWorld

    world = world or PlanningWorld(scenario)
    teacher = scenario.teacher
    by_name = {a.object: a for a in teacher.actions}
    if not by_name:
        raise GenerationError(f"{scenario.source}: the scenario has no teacher.actions")
    if kind == "action" and action not in by_name:
        raise GenerationError(f"{scenario.source}: no teacher action on {action!r} (actions: {', '.join(by_name)})")
    if kind not in ("task", "action"):
        raise GenerationError(f"unknown demonstration kind {kind!r}")
    scene = scene_knowledge(world, scenario)
    for _attempt in range(settings.max_demo_attempts):
        orders = teacher.orders or [[a.object for a in teacher.actions]]
        order = list(orders[int(rng.integers(len(orders)))])
        start = sample_start_state(scenario, world, rng)
        state = start
        if kind == "action":
            k = order.index(action) if action in order else 0
            state = _apply_offscreen(scenario, world, state, [by_name[o] for o in order[:k]], rng, settings)
            start = state
            order = [action]
        person = _person(rng, settings)
        torso0 = _start_torso(scenario, rng, person.height)
        current = {n: state.pose(n).GetAsMatrix4() for n in state.names}
        current[TORSO] = torso0
        current[HAND] = torso0 @ person.X_rest
        first = dict(current)
        tl = _Timeline(dict(current))
        tl.add(rng.uniform(0.6, 1.2))
        truth = []
        for name in order:
            spec = by_name[name]
            X_goal, mode = sample_goal(scenario, world, state, spec, rng, settings)
            times = _demonstrate_action(tl, scenario, scene, state, spec, X_goal, person, rng, settings)
            truth.append(ActionTruth(name, *times, mode=mode))
            state = state.with_object(name, X_goal)
            tl.add(rng.uniform(0.5, 1.1))
        relations = scenario.success if kind == "task" else [r for r in scenario.success if r.object in order]
        ok = check_relations(relations, state, start, scene.bounds)
        if not all(ok.values()):
            continue
        times, streams = tl.sample(first, settings.frame_rate)
        demo, dropped = _observe(scenario, times, streams, rng, settings, source)
        return GeneratedDemo(demo, dropped, tuple(truth), start, state, streams[HAND].copy(), kind)
    raise GenerationError(f"{scenario.source}: the teacher's final states keep failing the success relations "
                          f"({', '.join(k for k, v in ok.items() if not v)}); check teacher.actions against success")


def _observe(scenario: Scenario, times: np.ndarray, streams: Streams, rng: np.random.Generator,
             s: TeacherSettings, source: str) -> tuple[Demonstration, dict[str, np.ndarray]]:
    names = scenario.object_names
    n = len(times)
    objects, dropped, conf = {}, {}, {}
    deg = np.radians
    for name in (*names, HAND, TORSO):
        T = streams[name]
        if s.noise:
            if name == HAND:
                T = _noisy(T, times, s.sigma_hand, deg(s.sigma_rot_hand_deg), s.drift_position,
                           deg(s.drift_rotation_deg), rng)
            elif name == TORSO:
                T = _noisy(T, times, s.sigma_torso, deg(s.sigma_rot_torso_deg), s.drift_position,
                           deg(s.drift_rotation_deg), rng, yaw_only=True)
            else:
                T = _noisy(T, times, s.sigma_object, deg(s.sigma_rot_object_deg), s.drift_position,
                           deg(s.drift_rotation_deg), rng)
            dropped[name] = _dropouts(n, s.dropout_rate, rng)
            conf[name] = np.where(dropped[name], 0.0, np.clip(rng.normal(0.93, 0.03, n), 0.0, 1.0))
        if name in names:
            objects[name] = T
        elif name == HAND:
            hand = T
        else:
            torso = T
    meta = {"source": source, "frame_rate": s.frame_rate, "hand_frame": "palm centre, +z out of the palm, "
            "+x along the fingers", "torso_frame": "chest, upright, +x facing"}
    models = {o.name: o.model for o in scenario.objects}
    demo = Demonstration(scenario.name, names, models, times, objects, hand, torso,
                         conf if s.noise else None, meta)
    return demo, dropped


# ------------------------------------------------------------------------------ sets of files


def demo_file_names(scenario: Scenario, kind: str | None, count: int) -> list[tuple[str, str, str | None, int]]:
    """(file stem, kind, action, stream id) of every file a ``generate`` call writes, in order."""
    kinds = [kind] if kind else (["task", "actions"] if scenario.teacher.separate_actions else ["task"])
    out = []
    for k in kinds:
        if k == "task":
            out += [(f"task_{i:03d}", "task", None, 0) for i in range(count)]
        elif k == "actions":
            for j, a in enumerate(scenario.teacher.actions):
                out += [(f"action_{a.object}_{i:03d}", "action", a.object, j + 1) for i in range(count)]
        else:
            raise GenerationError(f"unknown --kind {k!r} (task or actions)")
    return out


def generate_set(scenario: Scenario, out_dir: str | Path, *, count: int, seed: int, kind: str | None = None,
                 settings: TeacherSettings = TeacherSettings(), world=None,
                 only: Sequence[str] | None = None) -> list[Path]:
    """Generate and write demonstrations (and ``truth/<stem>.truth.json`` sidecars); returns the files written.

    Demo ``i`` of stream ``j`` (0 = task, 1 + k = action k) uses ``default_rng([seed, j, i])``, so any one
    file can be regenerated on its own.
    """
    if count < 1:
        raise GenerationError("--count must be at least 1")
    if kind == "actions" and not scenario.teacher.separate_actions:
        raise GenerationError(f"{scenario.source}: teacher.separate_actions is false; only task demonstrations")
    from tai_drake.world.planning_world import PlanningWorld

    world = world or PlanningWorld(scenario)
    out_dir = Path(out_dir)
    written = []
    for stem, k, action, stream in demo_file_names(scenario, kind, count):
        if only is not None and stem not in only:
            continue
        i = int(stem.rsplit("_", 1)[1])
        rng = np.random.default_rng([seed, stream, i])
        gen = generate_demonstration(scenario, rng, world=world, kind=k, action=action, settings=settings,
                                     source=f"simulated teacher seed {seed} stream {stream} index {i}")
        path = out_dir / f"{stem}.json"
        write_demonstration(path, gen.demonstration, gen.dropped)
        write_json_atomic(out_dir / "truth" / f"{stem}.truth.json", gen.truth_dict())
        written.append(path)
    return written


