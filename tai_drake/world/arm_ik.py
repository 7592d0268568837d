"""Closed-form inverse kinematics of one PR2 arm, vectorised over many targets and shoulder-pan values.

The PR2 arm has a spherical wrist (forearm roll, wrist flex and wrist roll meet in one point) and its shoulder
lift and upper-arm roll axes meet, offset from the pan axis. With the shoulder pan fixed, every other joint
follows in closed form: the elbow from the shoulder-wrist distance, the upper-arm roll (two branches) and the
shoulder lift from the wrist centre's direction, the wrist from the remaining rotation. Sweeping the pan over
its range gives every solution of the 7-DoF arm up to the pan's sampling; a few microseconds per candidate
instead of a nonlinear program per seed.

The chain's offsets are read from the plant, and ``ArmChain.from_plant`` compares its forward kinematics with
the plant's at random configurations: a change to the URDF that this closed form cannot follow fails loudly
at load instead of returning wrong answers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tai_drake.world import pr2

# the chain's structure: (parent frame, child frame, expected offset direction along x (or None: any), axis)
_ARM_LINKS = ("shoulder_pan_link", "shoulder_lift_link", "upper_arm_roll_link", "elbow_flex_link",
              "forearm_roll_link", "wrist_flex_link", "wrist_roll_link")
_AXES = np.array([[0, 0, 1], [0, 1, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0]], float)
FK_TOLERANCE = 1e-9  # m / rad: the closed form must agree with the plant's forward kinematics this closely


class ArmModelMismatch(RuntimeError):
    """The URDF's arm is not the chain the closed form solves (offsets off-axis, other axes, ...)."""


@dataclass(frozen=True)
class ArmChain:
    """One arm's kinematic chain from the torso-lift link to the tool frame, and its joint limits.

    ``X_FT0``: the torso-lift link in the base footprint frame with the lift at 0 (the lift moves it along
    the footprint's z). ``p_pan``: the shoulder pan axis' origin in the torso-lift frame. ``a1``: pan to
    shoulder lift, ``a2``: upper arm (lift to elbow), ``a3``: forearm (elbow to wrist), ``a_tool``: wrist centre
    to tool frame, all along the links' x axes.
    """

    side: str
    X_FT0: np.ndarray
    p_pan: np.ndarray
    a1: float
    a2: float
    a3: float
    a_tool: float
    lower: np.ndarray  # (7,) arm joint limits; +-inf for the continuous rolls
    upper: np.ndarray

    @classmethod
    def from_plant(cls, plant, robot, side: str, *, check: bool = True, rng: np.random.Generator | None = None
                   ) -> ArmChain:
        """Read the chain of ``side`` from a finalised plant (``robot``: the PR2's model instance) and, with
        ``check``, verify its forward kinematics against the plant's at random configurations."""
        ctx = plant.CreateDefaultContext()
        names = [f"{side}_{n}" for n in _ARM_LINKS]

        def rel(a: str, b: str) -> np.ndarray:
            return plant.CalcRelativeTransform(ctx, plant.GetFrameByName(a, robot),
                                               plant.GetFrameByName(b, robot)).GetAsMatrix4()

        q0 = plant.GetPositions(ctx)
        for j in plant.GetJointIndices(robot):
            joint = plant.get_joint(j)
            if joint.num_positions() == 1:
                q0[joint.position_start()] = 0.0
        plant.SetPositions(ctx, q0)
        X_FT0 = rel(pr2.BASE_FRAME, "torso_lift_link")
        offsets = [rel("torso_lift_link", names[0])] + [rel(names[i], names[i + 1]) for i in range(6)]
        offsets.append(rel(names[6], pr2.tool_frame(side)))
        for X in offsets:
            if not np.allclose(X[:3, :3], np.eye(3), atol=1e-12):
                raise ArmModelMismatch(f"{side} arm: a joint frame is rotated at q = 0; the closed-form IK "
                                       "assumes every arm frame aligned with the torso at zero")
        along = [X[:3, 3] for X in offsets[1:]]
        for k, p in enumerate(along):
            if np.abs(p[1:]).max() > 1e-12:
                raise ArmModelMismatch(f"{side} arm: link offset {k + 1} {p} is not along x")
        a = [float(p[0]) for p in along]
        if abs(a[1]) > 1e-12 or abs(a[3]) > 1e-12 or abs(a[5]) > 1e-12:
            raise ArmModelMismatch(f"{side} arm: the shoulder lift/roll or the wrist axes do not meet")
        lower, upper = [], []
        for k, suffix in enumerate(pr2.arm_joints(side)):
            joint = plant.GetJointByName(suffix, robot)
            axis = np.asarray(joint.revolute_axis(), float)
            if not np.allclose(axis, _AXES[k]):
                raise ArmModelMismatch(f"{suffix}: axis {axis}, the closed form expects {_AXES[k]}")
            lower.append(float(joint.position_lower_limits()[0]))
            upper.append(float(joint.position_upper_limits()[0]))
        chain = cls(side, X_FT0, offsets[0][:3, 3].copy(), a[0], a[2], a[4], a[6], np.array(lower),
                    np.array(upper))
        if check:
            chain.check_against(plant, robot, rng or np.random.default_rng(0))
        return chain

    def check_against(self, plant, robot, rng: np.random.Generator, n: int = 20) -> float:
        """Worst pose difference (m or rad) between this chain's and the plant's forward kinematics over ``n``
        random configurations; raises ``ArmModelMismatch`` beyond ``FK_TOLERANCE``."""
        ctx = plant.CreateDefaultContext()
        tool = plant.GetFrameByName(pr2.tool_frame(self.side), robot)
        footprint = plant.GetFrameByName(pr2.BASE_FRAME, robot)
        torso_joint = plant.GetJointByName(pr2.TORSO_JOINT, robot)
        joints = [plant.GetJointByName(j, robot) for j in pr2.arm_joints(self.side)]
        lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
        worst = 0.0
        for _ in range(n):
            q = rng.uniform(lo, hi)
            lift = float(rng.uniform(torso_joint.position_lower_limits()[0], torso_joint.position_upper_limits()[0]))
            torso_joint.set_translation(ctx, lift)
            for j, v in zip(joints, q, strict=True):
                j.set_angle(ctx, float(v))
            X_plant = plant.CalcRelativeTransform(ctx, footprint, tool).GetAsMatrix4()
            X_mine = self.tool_in_footprint(q[None], np.array([lift]))[0]
            worst = max(worst, float(np.abs(X_plant - X_mine).max()))
        if worst > FK_TOLERANCE:
            raise ArmModelMismatch(f"{self.side} arm: closed-form forward kinematics differs from the plant's by "
                                   f"{worst:.2e} (tolerance {FK_TOLERANCE:.0e}): models/pr2/pr2.urdf changed")
        return worst

    # ---------------------------------------------------------------------------------------- forward

    def torso_in_footprint(self, lift: np.ndarray) -> np.ndarray:
        """(N, 4, 4) poses of the torso-lift link in the base footprint frame."""
        lift = np.atleast_1d(np.asarray(lift, float))
        X = np.repeat(self.X_FT0[None], len(lift), axis=0)
        X[:, 2, 3] += lift
        return X

    def tool_in_torso(self, q: np.ndarray) -> np.ndarray:
        """(N, 4, 4) tool poses in the torso-lift frame for (N, 7) arm joint vectors."""
        q = np.atleast_2d(np.asarray(q, float))
        n = len(q)
        T = np.repeat(np.eye(4)[None], n, axis=0)
        T[:, :3, 3] = self.p_pan
        steps = (0.0, self.a1, 0.0, self.a2, 0.0, self.a3, 0.0)
        for k in range(7):
            if steps[k]:
                T[:, :3, 3] += steps[k] * T[:, :3, 0]
            T[:, :3, :3] = T[:, :3, :3] @ _axis_rotations(_AXES[k], q[:, k])
        T[:, :3, 3] += self.a_tool * T[:, :3, 0]
        return T

    def points_in_torso(self, q: np.ndarray) -> np.ndarray:
        """(N, 4, 3) positions in the torso-lift frame of the shoulder (lift axis), the elbow, the wrist centre
        and the tool point: the ends of the upper arm, the forearm and the hand."""
        q = np.atleast_2d(np.asarray(q, float))
        c1, s1 = np.cos(q[:, 0]), np.sin(q[:, 0])
        R = _rz(q[:, 0]) @ _ry(q[:, 1]) @ _rx(q[:, 2])
        shoulder = self.p_pan + self.a1 * np.stack([c1, s1, np.zeros_like(c1)], axis=1)
        elbow = shoulder + self.a2 * R[:, :, 0]
        R = R @ _ry(q[:, 3]) @ _rx(q[:, 4])
        wrist = elbow + self.a3 * R[:, :, 0]
        R = R @ _ry(q[:, 5]) @ _rx(q[:, 6])
        tool = wrist + self.a_tool * R[:, :, 0]
        return np.stack([shoulder, elbow, wrist, tool], axis=1)

    def tool_in_footprint(self, q: np.ndarray, lift: np.ndarray) -> np.ndarray:
        """(N, 4, 4) tool poses in the base footprint frame."""
        return self.torso_in_footprint(lift) @ self.tool_in_torso(q)

    # ---------------------------------------------------------------------------------------- inverse

    def solve(self, X_TG: np.ndarray, pans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Every arm configuration putting the tool at ``X_TG`` (poses in the torso-lift frame, (N, 4, 4)) for
        each shoulder-pan value of ``pans`` ((M,) for all targets, or (N, M)).

        Returns ``q`` of shape (N, M, 2, 7) (the two upper-arm-roll branches) and ``valid`` (N, M, 2): reached
        exactly and within every finite joint limit. The continuous rolls (forearm, wrist) come in (-pi, pi]:
        add whole turns to stay near a seed (``nearest_turn``).
        """
        X = np.asarray(X_TG, float).reshape(-1, 4, 4)
        N = len(X)
        pans = np.asarray(pans, float)
        pans = np.broadcast_to(pans, (N, pans.shape[-1])) if pans.ndim == 1 else pans
        M = pans.shape[1]
        R = X[:, :3, :3]
        W = X[:, :3, 3] - self.a_tool * R[:, :, 0] - self.p_pan  # wrist centre from the pan origin
        c1, s1 = np.cos(pans), np.sin(pans)
        # wrist centre in the pan frame, from the shoulder-lift point
        dx = c1 * W[:, None, 0] + s1 * W[:, None, 1] - self.a1
        dy = -s1 * W[:, None, 0] + c1 * W[:, None, 1]
        dz = np.broadcast_to(W[:, None, 2], (N, M))
        a2, a3 = self.a2, self.a3
        c4 = (dx * dx + dy * dy + dz * dz - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
        ok = np.abs(c4) <= 1.0
        q4 = -np.arccos(np.clip(c4, -1.0, 1.0))  # the elbow bends one way only (limits [-2.32, 0])
        ux = a2 + a3 * np.cos(q4)
        uz = -a3 * np.sin(q4)
        with np.errstate(divide="ignore", invalid="ignore"):
            s3 = -dy / uz
        ok &= (np.abs(s3) <= 1.0) & (uz > 1e-9)
        b = np.arcsin(np.clip(s3, -1.0, 1.0))
        q3 = np.stack([b, np.pi - b], axis=-1)  # (N, M, 2)
        q3 = _into_limits(q3, self.lower[2], self.upper[2])
        vx = np.broadcast_to(ux[..., None], q3.shape)
        vz = uz[..., None] * np.cos(q3)
        q2 = _wrap(np.arctan2(dx, dz)[..., None] - np.arctan2(vx, vz))
        q1 = np.broadcast_to(pans[..., None], q3.shape)
        q4b = np.broadcast_to(q4[..., None], q3.shape)
        # the wrist: R_w = (Rz(q1) Ry(q2) Rx(q3) Ry(q4))^T R = Rx(q5) Ry(q6) Rx(q7), composed column by column
        c1b, s1b = np.cos(q1), np.sin(q1)
        c2, s2 = np.cos(q2), np.sin(q2)
        c3, s3b = np.cos(q3), np.sin(q3)
        c4, s4 = np.cos(q4b), np.sin(q4b)
        zero = np.zeros_like(c1b)
        a0 = (c1b * c2, s1b * c2, -s2)  # Rz Ry: columns a0, a1, a2
        a1 = (-s1b, c1b, zero)
        a2 = (c1b * s2, s1b * s2, c2)
        b1 = tuple(c3 * u + s3b * v for u, v in zip(a1, a2, strict=True))  # times Rx(q3)
        b2 = tuple(-s3b * u + c3 * v for u, v in zip(a1, a2, strict=True))
        e0 = tuple(c4 * u - s4 * v for u, v in zip(a0, b2, strict=True))  # times Ry(q4)
        e2 = tuple(s4 * u + c4 * v for u, v in zip(a0, b2, strict=True))
        Rt = R[:, None, None]  # the target's columns, broadcast over pans and branches

        def dot(col, j):
            return col[0] * Rt[..., 0, j] + col[1] * Rt[..., 1, j] + col[2] * Rt[..., 2, j]

        w00, w10, w20 = dot(e0, 0), dot(b1, 0), dot(e2, 0)
        w01, w02, w11, w21 = dot(e0, 1), dot(e0, 2), dot(b1, 1), dot(e2, 1)
        q6 = -np.arccos(np.clip(w00, -1.0, 1.0))
        s6 = np.sin(q6)
        singular = np.abs(s6) < 1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            q5 = np.where(singular, 0.0, np.arctan2(w10 / s6, -w20 / s6))
            q7 = np.where(singular, np.arctan2(w21, w11), np.arctan2(w01 / s6, w02 / s6))
        q = np.stack([q1, q2, q3, q4b, q5, q6, q7], axis=-1)
        valid = np.broadcast_to(ok[..., None], q3.shape) & self.within_limits(q)
        q = np.where(valid[..., None], q, np.nan)
        return q, valid

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Per configuration (last axis the 7 joints): inside every finite limit."""
        return np.all((q >= self.lower - tol) & (q <= self.upper + tol), axis=-1)

    def pan_grid(self, n: int) -> np.ndarray:
        """``n`` shoulder-pan values spread evenly over the pan's range (ends excluded by half a step)."""
        lo, hi = self.lower[0], self.upper[0]
        return lo + (np.arange(n) + 0.5) * (hi - lo) / n


def nearest_turn(q: np.ndarray, seed: np.ndarray, continuous: np.ndarray) -> np.ndarray:
    """``q`` with whole turns added to its ``continuous`` joints (a bool mask) to be nearest ``seed``."""
    out = np.array(q, float, copy=True)
    d = out[..., continuous] - seed[..., continuous]
    out[..., continuous] -= 2.0 * np.pi * np.round(d / (2.0 * np.pi))
    return out


def _into_limits(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Angles moved by whole turns into [lo, hi] where one fits (else left wrapped to (-pi, pi])."""
    a = _wrap(a)
    for shift in (-2.0 * np.pi, 2.0 * np.pi):
        moved = a + shift
        a = np.where(((a < lo) | (a > hi)) & (moved >= lo) & (moved <= hi), moved, a)
    return a


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _axis_rotations(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    if axis[0]:
        return _rx(angles)
    if axis[1]:
        return _ry(angles)
    return _rz(angles)


def chain_from_urdf(side: str) -> ArmChain:
    """The chain of ``side`` read from ``models/pr2/pr2.urdf`` alone (a plant of its own, checked)."""
    from pydrake.multibody.plant import MultibodyPlant

    from tai_drake.model_paths import offline_parser

    plant = MultibodyPlant(0.0)
    (robot,) = offline_parser(plant).AddModels(url=pr2.PR2_URDF_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(pr2.BASE_ORIGIN, robot))
    plant.Finalize()
    return ArmChain.from_plant(plant, robot, side)
