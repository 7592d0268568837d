"""Learned motion models for the three phases of an action (reach, manipulate, release).

Representation (why it looks like this)
---------------------------------------
Each phase is a time-driven Gaussian mixture over a 10-D feature, expressed in the frame of a related
object (the paper's action models, Sec. IV-B)::

    [ s | p (3) | r (3) | bx, by | byaw ]     index 0 | 1:4 | 4:7 | 7:9 | 9

* ``s`` in [0, 1] is the normalised phase time (the regression input);
* ``p`` the tool-frame position in the frame (m);
* ``r`` the tool-frame orientation as a rotation vector (rad), a *left* perturbation of a reference
  orientation ``R_ref`` (the chordal mean of the demonstrations in that frame): ``R_FG = exp([r]) R_ref``;
* ``bx, by, byaw`` the base pose in the frame's planar projection (origin x, y and heading of the frame's
  x axis; the base stays upright so only yaw enters), ``byaw`` as a continuous deviation from a reference
  heading.

Why not raw quaternions (the authors' 15-D encoding): q and -q are the same rotation, so a Gaussian over
quaternions splits or averages opposite signs; the unit-norm constraint is ignored by means and regression
(outputs must be re-normalised, covariances are singular along q); and 4 numbers carry 3 DoF.  A rotation
vector relative to a nearby reference is minimal, sign-free, and -- because it is a left perturbation --
rotates like a vector when the frame moves: ``R_WF exp([r]) R_ref = exp([R_WF r]) R_WF R_ref``.  So
re-anchoring a model to a new object pose is one affine map ``x_W = A x_F + b`` with
``A = diag(1, R_WF, R_WF, Rz(yaw_F), 1)`` applied to every mean and covariance (Calinon's task-parameterised
GMM transform): means are translated and rotated, the position / rotation-vector / base-xy blocks and their
cross-covariances are rotated, time and yaw variances are untouched.

Frames per phase (the caller passes them): reach -> the object at its start pose; release -> the object at
its goal pose; manipulate -> both (object start frame, goal frame).  One GMM is fitted per frame on the same
data expressed in that frame; at generation each frame-local GMR prediction is mapped to the world and the
predictions are fused by a product of Gaussians (TP-GMM).  Where a frame's demonstrations agree (small
variance) it dominates: the start frame near s = 0, the goal frame near s = 1.

Generation (``attractor``): the per-frame GMR predictions fused into a moving attractor that a critically
damped pursuit follows from the robot's actual pose to the target.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from tai_drake.learning.articulation import Articulation
from tai_drake.learning.attractor import Attractor, GenerationSettings, product_of_frames, pursue
from tai_drake.learning.mixtures import Mixture, fit_time_gmm, gmr
from tai_drake.learning.trajectory import PHASES, Phase, PhaseTrajectory
from tai_drake.poses import (
    continuous_log,
    invert,
    mean_pose,
    min_jerk,
    planar_rotation,
    so3_exp,
    so3_log,
    wrap_angle,
)

N_FEATURES = 10
TIME, POS, ROT, BXY, BYAW = slice(0, 1), slice(1, 4), slice(4, 7), slice(7, 9), slice(9, 10)
OUTPUTS = tuple(range(1, N_FEATURES))  # regression outputs (9): p, r, bx, by, byaw


# ---------------------------------------------------------------------------- frames, encoding


def planar_frame(T_WF: np.ndarray) -> np.ndarray:
    """(x, y, yaw) of a frame's projection on the floor (origin and heading of its x axis)."""
    T = np.asarray(T_WF, float)
    return np.array([T[0, 3], T[1, 3], np.arctan2(T[1, 0], T[0, 0])])


def express_in_frame(gripper_W: np.ndarray, base_W: np.ndarray, T_WF: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World gripper poses (N,4,4) and base poses (N,3) in frame F (base: planar projection of F, yaw kept continuous)."""
    g = invert(np.asarray(T_WF, float)) @ np.asarray(gripper_W, float)
    x, y, yaw = planar_frame(T_WF)
    b = np.asarray(base_W, float).reshape(-1, 3)
    xy = (b[:, :2] - [x, y]) @ planar_rotation(yaw)  # = Rz(-yaw) (p - o) row-wise
    return g, np.column_stack([xy, b[:, 2] - yaw])


def express_in_world(gripper_F: np.ndarray, base_F: np.ndarray, T_WF: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of ``express_in_frame``."""
    g = np.asarray(T_WF, float) @ np.asarray(gripper_F, float)
    x, y, yaw = planar_frame(T_WF)
    b = np.asarray(base_F, float).reshape(-1, 3)
    xy = b[:, :2] @ planar_rotation(yaw).T + [x, y]
    return g, np.column_stack([xy, b[:, 2] + yaw])


@dataclass(frozen=True, eq=False)
class FrameModel:
    """The GMM of one phase in one frame, with the references its rotation vector and yaw are relative to."""

    mixture: Mixture
    rotation_ref: np.ndarray  # (3, 3) R_ref, in frame coordinates
    yaw_ref: float  # base heading reference in the frame's planar projection (rad)

    def encode(self, traj: PhaseTrajectory, T_WF: np.ndarray) -> np.ndarray:
        """``(F, 10)`` features of a trajectory in this frame (s from the trajectory's own times)."""
        return encode(traj, T_WF, self.rotation_ref, self.yaw_ref)

    def reanchored(self, T_WF: np.ndarray) -> tuple[Mixture, np.ndarray]:
        """The mixture in world features (rotation vector about ``R_WF R_ref``, absolute yaw) and that reference."""
        A, b = frame_affine(T_WF, self.yaw_ref)
        return self.mixture.affine(A, b), np.asarray(T_WF, float)[:3, :3] @ self.rotation_ref

    def to_dict(self) -> dict[str, Any]:
        return {"mixture": self.mixture.to_dict(), "rotation_ref": self.rotation_ref.tolist(),
                "yaw_ref": float(self.yaw_ref)}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> FrameModel:
        return FrameModel(Mixture.from_dict(d["mixture"]), np.asarray(d["rotation_ref"], float), float(d["yaw_ref"]))


def encode(traj: PhaseTrajectory, T_WF: np.ndarray, rotation_ref: np.ndarray, yaw_ref: float) -> np.ndarray:
    """A phase trajectory as the motion model's features: phase, gripper position and rotation, base x, y, yaw in frame F."""
    g, b = express_in_frame(traj.gripper, traj.base, T_WF)
    s = (traj.times - traj.times[0]) / max(traj.duration, 1e-12)
    r = so3_log(g[:, :3, :3] @ rotation_ref.T)
    dyaw = np.unwrap(np.concatenate([[wrap_angle(b[0, 2] - yaw_ref)], b[1:, 2] - yaw_ref]))
    return np.column_stack([s, g[:, :3, 3], r, b[:, :2], dyaw])


def frame_affine(T_WF: np.ndarray, yaw_ref: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b)`` mapping frame-local features to world features (TP-GMM task parameters)."""
    T = np.asarray(T_WF, float)
    x, y, yaw = planar_frame(T)
    A = np.eye(N_FEATURES)
    A[POS, POS] = T[:3, :3]
    A[ROT, ROT] = T[:3, :3]
    A[BXY, BXY] = planar_rotation(yaw)
    b = np.zeros(N_FEATURES)
    b[POS] = T[:3, 3]
    b[BXY] = [x, y]
    b[BYAW] = yaw + yaw_ref
    return A, b


# ---------------------------------------------------------------------------------- phase model


def _as_frames(frames: Any, n_frames: int | None = None) -> np.ndarray:
    F = np.asarray(frames, float)
    if F.shape == (4, 4):
        F = F[None]
    if n_frames is not None and F.shape != (n_frames, 4, 4):
        raise ValueError(f"expected {n_frames} frame(s) (n,4,4), got shape {F.shape}")
    return F


@dataclass
class PhaseMotionModel:
    """Time-driven (TP-)GMM of one phase; ``fit`` then ``generate`` (sklearn habits: hyper-parameters here,
    fitted state in the trailing-underscore fields).

    ``n_components=None`` picks K by BIC in ``component_range`` (default 5..10, which contains the authors'
    8 and 10) per frame.  ``reg_covar`` = 1e-5 is added to every covariance diagonal: a floor of ~3 mm / 3 mrad
    / 0.003 (phase time) standard deviation, which keeps covariances invertible when all demonstrations agree
    (e.g. the grasp at the end of a reach) without blurring the frame weighting of the product of Gaussians.
    Each demonstration is resampled to ``n_nodes`` nodes so every demonstration weighs the same.
    """

    n_components: int | None = None
    component_range: tuple[int, int] = (5, 10)
    reg_covar: float = 1e-5
    n_nodes: int = 60
    settings: GenerationSettings = field(default_factory=GenerationSettings)
    frame_models_: tuple[FrameModel, ...] = ()
    duration_: float = 0.0

    # ------------------------------------------------------------------ fitting

    @property
    def n_frames(self) -> int:
        return len(self.frame_models_)

    @property
    def is_fitted(self) -> bool:
        return self.n_frames > 0

    def fit(self, trajectories: Sequence[PhaseTrajectory], frames: Any, *, rng: np.random.Generator) -> PhaseMotionModel:
        """Fit on D demonstrations; ``frames`` is (D, 4, 4) for one frame per demo or (D, J, 4, 4) for J frames."""
        F = np.asarray(frames, float)
        if F.ndim == 3:
            F = F[:, None]
        if F.shape[0] != len(trajectories) or F.shape[2:] != (4, 4):
            raise ValueError(f"frames must be (D, 4, 4) or (D, J, 4, 4) with D = {len(trajectories)}; got {F.shape}")
        demos = [t.resampled(self.n_nodes) for t in trajectories]
        self.duration_ = float(np.mean([t.duration for t in trajectories]))
        models = []
        for j in range(F.shape[1]):
            g, b = zip(*(express_in_frame(d.gripper, d.base, F[i, j]) for i, d in enumerate(demos)), strict=True)
            R_ref = mean_pose(np.concatenate(g))[:3, :3]
            yaws = np.concatenate(b)[:, 2]
            yaw_ref = float(np.arctan2(np.sin(yaws).mean(), np.cos(yaws).mean()))
            X = np.concatenate([encode(d, F[i, j], R_ref, yaw_ref) for i, d in enumerate(demos)])
            models.append(FrameModel(self._fit_mixture(X, rng), R_ref, yaw_ref))
        self.frame_models_ = tuple(models)
        return self

    def _fit_mixture(self, X: np.ndarray, rng: np.random.Generator) -> Mixture:
        seed = int(rng.integers(2**31 - 1))
        lo, hi = self.component_range
        ks = [self.n_components] if self.n_components else range(lo, hi + 1)
        ks = [k for k in ks if k * 2 <= len(X)] or [1]
        best, best_bic = None, np.inf
        with threadpool_limits(1, user_api="blas"):  # 10x10 linear algebra: threads only add contention
            for k in ks:
                gm = fit_time_gmm(X, k, reg_covar=self.reg_covar, seed=seed)
                bic = gm.bic(X)
                if bic < best_bic:
                    best, best_bic = gm, bic
        order = np.argsort(best.means_[:, 0])  # components sorted by time
        return Mixture(best.weights_[order].copy(), best.means_[order].copy(), best.covariances_[order].copy())

    def encode(self, trajectory: PhaseTrajectory, frames: Any) -> list[np.ndarray]:
        """Per frame, the (F, 10) features of a trajectory."""
        F = _as_frames(frames, self.n_frames)
        return [fm.encode(trajectory, T) for fm, T in zip(self.frame_models_, F, strict=True)]

    def score(self, trajectories: Sequence[PhaseTrajectory], frames: Any) -> float:
        """Mean per-node log-likelihood, averaged over the frame-local mixtures (higher is better)."""
        F = np.asarray(frames, float)
        if F.ndim == 3 and self.n_frames == 1 and F.shape[0] == len(trajectories):
            F = F[:, None]
        vals = [fm.mixture.log_likelihood(fm.encode(t.resampled(self.n_nodes), F[i, j])).mean()
                for i, t in enumerate(trajectories) for j, fm in enumerate(self.frame_models_)]
        return float(np.mean(vals))

    def sample(self, n_samples: int, *, rng: np.random.Generator, frame: int = 0) -> np.ndarray:
        """``(n, 10)`` feature samples from one frame-local mixture (frame coordinates)."""
        return self.frame_models_[frame].mixture.sample(n_samples, rng)

    # --------------------------------------------------------------- regression

    def attractor(self, frames: Any, s: np.ndarray) -> Attractor:
        """The learned motion re-anchored to ``frames`` (J, 4, 4) at phase times ``s``: GMR per frame, product."""
        if not self.is_fitted:
            raise RuntimeError("PhaseMotionModel is not fitted")
        F = _as_frames(frames, self.n_frames)
        s = np.atleast_1d(np.asarray(s, float))
        preds = []
        for fm, T in zip(self.frame_models_, F, strict=True):
            mix_w, R_ref_w = fm.reanchored(T)
            reg = gmr(mix_w, s[:, None], [0], OUTPUTS)
            preds.append((reg.mean, reg.covariance, R_ref_w))
        a = product_of_frames(preds)
        return Attractor(s, a.position, a.rotation, a.base, a.covariance)

    def _reference(self, frames, s, start_g, start_b, goal_g, goal_b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Attractor at ``s`` blended from the actual start and into the target (exact at s = 0 and s = 1).

        Convex quintic blends, ``x0 + w_in (F - x0)`` then ``+ w_out (target - .)``: besides hitting both end
        poses exactly they make the reference's velocity and acceleration vanish at both ends, so the phase
        starts and ends at rest however the regression's slope looks there.  Rotations blend along geodesics.
        """
        cfg = self.settings
        a = self.attractor(frames, s)
        w_in = min_jerk(s / cfg.blend_in)[:, None]
        w_out = min_jerk((s - (1.0 - cfg.blend_out)) / cfg.blend_out)[:, None]
        pos = start_g[:3, 3] + w_in * (a.position - start_g[:3, 3])
        rot = so3_exp(w_in * continuous_log(a.rotation @ start_g[:3, :3].T)) @ start_g[:3, :3]
        base = a.base.copy()
        base[:, 2] += 2.0 * np.pi * np.round((start_b[2] - base[0, 2]) / (2.0 * np.pi))  # start's yaw branch
        base = start_b + w_in * (base - start_b)
        if goal_g is None or goal_b is None:  # no target given: the learned end, still reached at rest
            end = self.attractor(frames, np.array([1.0]))
            if goal_g is None:
                goal_g = np.eye(4)
                goal_g[:3, :3], goal_g[:3, 3] = end.rotation[0], end.position[0]
            if goal_b is None:
                goal_b = end.base[0]  # yaw branch fixed below
        pos = pos + w_out * (goal_g[:3, 3] - pos)
        rot = so3_exp(w_out * continuous_log(goal_g[:3, :3] @ np.swapaxes(rot, 1, 2))) @ rot
        g_b = np.asarray(goal_b, float).copy()
        g_b[2] = base[-1, 2] + wrap_angle(g_b[2] - base[-1, 2])
        base = base + w_out * (g_b - base)
        return pos, rot, base

    def _duration(self, ref_at) -> float:
        cfg = self.settings
        s = np.linspace(0.0, 1.0, 201)
        pos, rot, base = ref_at(s)
        ds = s[1] - s[0]
        rate_p = np.linalg.norm(np.diff(pos, axis=0), axis=1).max() / ds
        rate_r = np.linalg.norm(so3_log(rot[1:] @ np.swapaxes(rot[:-1], 1, 2)), axis=1).max() / ds
        rate_b = np.linalg.norm(np.diff(base[:, :2], axis=0), axis=1).max() / ds
        rate_y = np.abs(np.diff(base[:, 2])).max() / ds
        m = cfg.speed_margin
        return float(max(self.duration_, rate_p / (m * cfg.max_gripper_speed), rate_r / (m * cfg.max_gripper_rate),
                         rate_b / (m * cfg.max_base_speed), rate_y / (m * cfg.max_base_rate), 1e-3))

    def generate(
        self,
        start_gripper: np.ndarray,
        start_base: np.ndarray,
        frames: Any,
        goal_gripper: np.ndarray | None = None,
        *,
        goal_base: np.ndarray | None = None,
        dt: float = 0.05,
        duration: float | None = None,
        orientation: str = "learned",
    ) -> PhaseTrajectory:
        """Drive the robot from its current gripper pose (4x4) and base (x, y, yaw) along the learned motion.

        Ends at ``goal_gripper`` if given (grasp pose for reach, goal pose for manipulate), else at the
        learned end (release: the retreat).  Output sampled every ``dt`` s, first node exactly the start,
        then a settle of at most ``settings.settle_max`` s until converged.

        ``orientation``: ``learned`` follows the regression's orientation; ``slerp`` turns the gripper along
        the geodesic from the start to the target orientation over the phase (positions still learned) — for
        reaches, whose early orientations are the human hand's, not the robot's; ``hold`` keeps the start
        orientation (a retreat after releasing).
        """
        cfg = self.settings
        F = _as_frames(frames, self.n_frames)
        g0 = np.asarray(start_gripper, float).copy()
        b0 = np.asarray(start_base, float).reshape(3).copy()
        gg = None if goal_gripper is None else np.asarray(goal_gripper, float)

        def ref_at(s):
            pos, rot, base = self._reference(F, s, g0, b0, gg, goal_base)
            if orientation == "hold":
                rot = np.broadcast_to(g0[:3, :3], rot.shape).copy()
            elif orientation == "slerp":
                R_end = gg[:3, :3] if gg is not None else rot[-1]
                v = so3_log(R_end @ g0[:3, :3].T)
                w = min_jerk(np.clip(np.asarray(s, float), 0.0, 1.0))[:, None]
                rot = so3_exp(w * v) @ g0[:3, :3]
            return pos, rot, base

        T = self._duration(ref_at) if duration is None else float(duration)
        n_out = max(int(np.ceil(T / dt - 1e-9)), 1)
        T = n_out * dt
        n_sub = max(int(cfg.substeps), 1)
        h = dt / n_sub
        t = np.arange(n_out * n_sub + 1) * h
        pos, rot, base = ref_at(t / T)
        return pursue(cfg, g0, b0, pos, rot, base, n_sub, h)

    # ----------------------------------------------------------------- storage

    def to_dict(self) -> dict[str, Any]:
        return {
            "n_components": self.n_components,
            "component_range": list(self.component_range),
            "reg_covar": self.reg_covar,
            "n_nodes": self.n_nodes,
            "settings": self.settings.to_dict(),
            "frame_models": [fm.to_dict() for fm in self.frame_models_],
            "duration": self.duration_,
        }

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> PhaseMotionModel:
        return PhaseMotionModel(
            n_components=d["n_components"],
            component_range=tuple(d["component_range"]),
            reg_covar=float(d["reg_covar"]),
            n_nodes=int(d["n_nodes"]),
            settings=GenerationSettings.from_dict(d["settings"]),
            frame_models_=tuple(FrameModel.from_dict(f) for f in d["frame_models"]),
            duration_=float(d["duration"]),
        )


# --------------------------------------------------------------------------------- action model


def phase_frames(phase: str, object_start: np.ndarray, object_goal: np.ndarray) -> np.ndarray:
    """The frames a phase is expressed in: reach -> start; manipulate -> (start, goal); release -> goal."""
    if phase == Phase.REACH:
        return np.asarray(object_start, float)[None]
    if phase == Phase.MANIPULATE:
        return np.stack([np.asarray(object_start, float), np.asarray(object_goal, float)])
    if phase == Phase.RELEASE:
        return np.asarray(object_goal, float)[None]
    raise ValueError(f"unknown phase {phase!r}")


def estimate_grasp(reaches: Sequence[PhaseTrajectory], object_starts: np.ndarray) -> np.ndarray:
    """Mean tool pose relative to the object at the end of the reaches, ``X_OG`` (4x4)."""
    rel = invert(np.asarray(object_starts, float)) @ np.stack([r.gripper[-1] for r in reaches])
    return mean_pose(rel)


@dataclass
class ActionMotionModel:
    """The three phase models of one action, the robot grasp ``X_OG`` (tool frame in the object frame) and,
    for a door, the axis the demonstrations turned it about (``articulation``, learned, else None)."""

    phases: dict[str, PhaseMotionModel] = field(default_factory=lambda: {p: PhaseMotionModel() for p in PHASES})
    grasp_: np.ndarray = field(default_factory=lambda: np.eye(4))
    articulation: Articulation | None = None

    def fit(
        self,
        demonstrations: Sequence[Mapping[str, PhaseTrajectory]],
        object_starts: np.ndarray,
        object_goals: np.ndarray,
        grasp: np.ndarray,
        *,
        rng: np.random.Generator,
        articulation: Articulation | None = None,
    ) -> ActionMotionModel:
        """``demonstrations[i][phase]`` adapted trajectories; ``object_starts/goals`` (D, 4, 4) world poses."""
        O_s, O_g = np.asarray(object_starts, float), np.asarray(object_goals, float)
        for p in PHASES:
            frames = np.stack([phase_frames(p, s, g) for s, g in zip(O_s, O_g, strict=True)])
            self.phases[p].fit([d[p] for d in demonstrations], frames, rng=rng)
        self.grasp_ = np.asarray(grasp, float).copy()
        self.articulation = articulation
        return self

    def on_arc(self, object_start: np.ndarray, object_pose: np.ndarray) -> np.ndarray:
        """An articulated object's pose moved onto its learned arc (unchanged for a free object)."""
        if self.articulation is None:
            return np.asarray(object_pose, float)
        return self.articulation.project(object_start, object_pose)

    def carried_object(self, manipulate: PhaseTrajectory) -> np.ndarray:
        """``(F, 4, 4)`` object poses while grasped: ``X_WO = X_WG X_OG^-1``."""
        return manipulate.gripper @ invert(self.grasp_)

    def generate_action(
        self,
        object_start: np.ndarray,
        object_goal: np.ndarray,
        start_gripper: np.ndarray,
        start_base: np.ndarray,
        *,
        dt: float = 0.05,
        orientations: Mapping[str, str] | None = None,
    ) -> dict[str, PhaseTrajectory]:
        """Reach to ``object_start @ grasp``, carry to ``object_goal @ grasp``, release; each phase starts where
        the previous one ended.  Every phase's clock starts at 0. ``orientations``: per phase, see
        ``PhaseMotionModel.generate`` (default: all learned). An articulated object's goal and carried path are
        kept on its learned arc."""
        O_s = np.asarray(object_start, float)
        O_g = self.on_arc(O_s, object_goal)
        targets = {Phase.REACH.value: O_s @ self.grasp_, Phase.MANIPULATE.value: O_g @ self.grasp_,
                   Phase.RELEASE.value: None}
        g, b = np.asarray(start_gripper, float), np.asarray(start_base, float)
        out: dict[str, PhaseTrajectory] = {}
        for p in PHASES:
            traj = self.phases[p].generate(g, b, phase_frames(p, O_s, O_g), targets[p], dt=dt,
                                           orientation=(orientations or {}).get(p, "learned"))
            if p == Phase.MANIPULATE.value and self.articulation is not None:
                carried = self.articulation.project_path(O_s, traj.gripper @ invert(self.grasp_))
                traj = replace(traj, gripper=carried @ self.grasp_)
            out[p] = traj
            g, b = traj.gripper[-1], traj.base[-1]
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"grasp": self.grasp_.tolist(), "phases": {p: m.to_dict() for p, m in self.phases.items()},
                "articulation": None if self.articulation is None else self.articulation.to_dict()}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> ActionMotionModel:
        return ActionMotionModel({p: PhaseMotionModel.from_dict(m) for p, m in d["phases"].items()},
                                 np.asarray(d["grasp"], float), Articulation.from_dict(d.get("articulation")))
