"""Articulation learned from demonstrated object poses: a door's hinge found without a hinge model, free
objects left free, and generated door motions kept on the arc (to the millimetre, not the 2 cm of GMR)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from tai_drake.learning.articulation import Articulation
from tai_drake.learning.motion import ActionMotionModel
from tai_drake.learning.trajectory import PhaseTrajectory
from tai_drake.poses import invert

HINGE = np.array([0.0, 0.0, 0.0])  # door frames sit on their hinge axis (models/objects/cabinet_door.sdf)


def pose(p, yaw=0.0, roll=0.0):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xz", [roll, yaw]).as_matrix()
    T[:3, 3] = p
    return T


def door_path(X0: np.ndarray, angle: float, n: int = 60, noise: float = 0.0, rng=None,
              pivot=HINGE) -> np.ndarray:
    """Poses of a door turned about its own z axis through ``pivot`` (object frame), with tracking noise."""
    out = []
    for a in np.linspace(0.0, angle, n):
        R = Rotation.from_euler("z", a).as_matrix()
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = pivot - R @ pivot
        X = X0 @ T
        if noise:
            X = X.copy()
            X[:3, 3] += rng.normal(0.0, noise, 3)
            X[:3, :3] = Rotation.from_rotvec(rng.normal(0.0, noise, 3)).as_matrix() @ X[:3, :3]
        out.append(X)
    return np.stack(out)


def test_hinge_found_from_noisy_demonstrations():
    rng = np.random.default_rng(3)
    X0 = pose([0.85, -1.1, 0.02])
    paths = [door_path(X0, np.deg2rad(rng.uniform(75, 90)), noise=0.003, rng=rng) for _ in range(5)]
    art = Articulation.fit(paths)
    assert art is not None
    assert np.allclose(art.axis, [0.0, 0.0, 1.0])  # snapped: within 2 deg of the frame's z
    assert np.linalg.norm(art.pivot[:2] - HINGE[:2]) < 0.005  # m
    assert art.residual < 0.01
    assert np.rad2deg(art.angle_range[0]) > 70 and np.rad2deg(art.angle_range[1]) < 95


def test_offset_pivot_found():
    """A door whose frame is not on its hinge: the fixed line is still found (here 0.3 m along y)."""
    pivot = np.array([0.0, 0.3, 0.0])
    X0 = pose([1.0, 0.5, 0.0], yaw=0.7)
    paths = [door_path(X0, np.deg2rad(a), pivot=pivot) for a in (60, 80, 95)]
    art = Articulation.fit(paths)
    assert art is not None
    assert np.linalg.norm(art.pivot - pivot) < 1e-6
    end = art.pose_at(X0, np.deg2rad(80))
    assert np.abs(end - paths[1][-1]).max() < 1e-9


def test_free_objects_are_not_articulated():
    rng = np.random.default_rng(1)
    X0 = pose([1.0, -0.8, 0.75], yaw=np.pi / 2)
    carried = []
    for _ in range(4):  # lifted, carried 1 m and turned: no point stays put
        goal = pose([0.6 + rng.uniform(-0.1, 0.1), 1.0, 0.72], yaw=rng.uniform(0, np.pi))
        s = np.linspace(0, 1, 50)
        P = np.stack([pose((1 - a) * X0[:3, 3] + a * goal[:3, 3] + [0, 0, 0.1 * np.sin(np.pi * a)],
                           yaw=np.pi / 2 + a * (Rotation.from_matrix(goal[:3, :3]).as_euler("xyz")[2] - np.pi / 2))
                      for a in s])
        carried.append(P)
    assert Articulation.fit(carried) is None
    slid = [np.stack([pose([1.0 + 0.3 * a, 0.0, 0.0]) for a in np.linspace(0, 1, 30)])] * 3
    assert Articulation.fit(slid) is None  # no turn at all: no evidence of an axis


@settings(max_examples=40, deadline=None)
@given(st.floats(-np.pi * 0.9, np.pi * 0.9), st.floats(-0.3, 0.3), st.floats(-3.0, 3.0))
def test_projection_is_on_the_arc_and_idempotent(angle, tilt, yaw0):
    art = Articulation(np.array([0.0, 0.1, 0.0]), np.array([0.0, 0.0, 1.0]), 0.0, (0.0, 1.5))
    X0 = pose([0.3, -0.2, 0.5], yaw=yaw0)
    X_on = art.pose_at(X0, angle)
    assert art.angle_of(X0, X_on) == pytest.approx(angle, abs=1e-9)
    assert art.arc_error(X0, X_on) < 1e-9
    # a pose knocked off the arc (tilted, shifted) projects back onto it, at the same turning angle
    off = X_on @ pose([0.02, -0.01, 0.005], roll=tilt)
    P = art.project(X0, off)
    assert art.arc_error(X0, P) < 1e-9
    assert art.angle_of(X0, P) == pytest.approx(art.angle_of(X0, off), abs=1e-9)
    assert np.abs(art.project(X0, P) - P).max() < 1e-9


def test_round_trip():
    art = Articulation(np.array([0.001, -0.002, 0.0]), np.array([0.0, 0.0, 1.0]), 0.008, (1.3, 1.5))
    back = Articulation.from_dict(art.to_dict())
    assert np.allclose(back.pivot, art.pivot) and back.angle_range == art.angle_range
    assert Articulation.from_dict(None) is None


def test_generated_door_motion_stays_on_the_arc():
    """A motion model whose GMR wanders off the arc (1-2 cm), with the learned articulation: the generated
    carried door keeps its hinge point within 1 mm and ends at the (projected) goal angle."""
    rng = np.random.default_rng(5)
    grasp = pose([-0.05, 0.53, 0.83], yaw=np.pi)
    model = ActionMotionModel()
    starts, goals, demos = [], [], []
    for _ in range(5):
        X0 = pose([0.85 + rng.uniform(-0.05, 0.05), -1.1 + rng.uniform(-0.05, 0.05), 0.02])
        P = door_path(X0, np.deg2rad(rng.uniform(75, 90)), noise=0.004, rng=rng)
        t = np.linspace(0.0, 4.0, len(P))
        base = np.column_stack([P[:, 0, 3] - 0.6, P[:, 1, 3] + 0.3, np.zeros(len(P))])
        G = P @ grasp
        reach = PhaseTrajectory(np.linspace(0, 2, 20), np.repeat(G[:1], 20, 0) @ pose([-0.01, 0, 0]), base[:1].repeat(20, 0))
        release = PhaseTrajectory(np.linspace(0, 1, 10), np.repeat(G[-1:], 10, 0), base[-1:].repeat(10, 0))
        demos.append({"reach": reach, "manipulate": PhaseTrajectory(t, G, base), "release": release})
        starts.append(P[0])
        goals.append(P[-1])
    art = Articulation.fit([d["manipulate"].gripper @ invert(grasp) for d in demos])
    assert art is not None
    model.fit(demos, np.stack(starts), np.stack(goals), grasp, rng=np.random.default_rng(0), articulation=art)
    O_s = pose([0.9, -1.05, 0.02])
    O_g = O_s @ pose([0.03, 0.0, 0.0], yaw=np.deg2rad(80))  # a goal sample off the arc by 3 cm
    phases = model.generate_action(O_s, O_g, O_s @ grasp @ pose([-0.2, 0, 0]), np.array([0.2, -0.8, 0.0]))
    door = phases["manipulate"].gripper @ invert(grasp)
    err = [art.arc_error(O_s, X) for X in door]
    assert max(err) < 1e-3
    assert np.rad2deg(art.angle_of(O_s, door[-1])) == pytest.approx(80.0, abs=1.0)
    hinge = (O_s @ np.append(art.pivot, 1.0))[:2]
    r = np.linalg.norm(phases["manipulate"].gripper[:, :2, 3] - hinge, axis=1)
    assert np.abs(r - r[0]).max() < 1e-3  # the handle stays on its circle


@given(st.lists(st.floats(-np.pi, np.pi), min_size=1, max_size=5), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0),
       st.floats(-np.pi, np.pi))
@settings(max_examples=60, deadline=None)
def test_vectorised_arc_poses_match_the_articulation(angles, px, py, tilt):
    """``planning.goal_refinement.arc_poses`` (the door goal search's batch) equals ``Articulation.pose_at``
    angle by angle, for any pivot and axis (1e-12)."""
    from tai_drake.planning.goal_refinement import arc_poses

    axis = np.array([np.sin(tilt) * 0.3, 0.0, 1.0])
    axis /= np.linalg.norm(axis)
    arc = Articulation(np.array([px, py, 0.2]), axis, 0.0, (-np.pi, np.pi))
    X0 = np.eye(4)
    X0[:3, :3] = Rotation.from_euler("z", 0.7).as_matrix()
    X0[:3, 3] = [0.5, -1.0, 0.3]
    P = arc_poses(X0, arc.pivot, arc.axis, np.array(angles))
    for Pi, a in zip(P, angles, strict=True):
        np.testing.assert_allclose(Pi, arc.pose_at(X0, a), atol=1e-12)
