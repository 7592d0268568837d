"""PR2 constants: joint and frame names, named configurations, and where our PR2 model lives.

Everything that needs to know the robot's names imports them from here, so the URDF
(``models/pr2/pr2.urdf``) and the code cannot drift apart silently.
"""

from __future__ import annotations

import numpy as np

from tai_drake.model_paths import PACKAGE_NAME, add_tai_drake_package, models_root  # noqa: F401  (re-exported)

PR2_URDF_URL = "package://tai_drake/models/pr2/pr2.urdf"
MODEL_NAME = "pr2"

BASE_JOINTS = ("x", "y", "theta")
TORSO_JOINT = "torso_lift_joint"
HEAD_JOINTS = ("head_pan_joint", "head_tilt_joint")
SIDES = ("r", "l")

BASE_FRAME = "base_footprint"  # planar base pose (on the floor)
BASE_ORIGIN = "base_origin"  # root link, welded to the world by scenario files
CAMERA_FRAME = "high_def_optical_frame"  # z forward, x right, y down

GRIPPER_MAX_OPENING = 0.09  # metres, total gap between the pads (each finger travels 0.045)
TORSO_WORKING_HEIGHT = 0.15  # torso lift used by the named "tucked" / "ready" configurations

_ARM_JOINT_SUFFIXES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "upper_arm_roll_joint",
    "elbow_flex_joint",
    "forearm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
)

# The right arm mirrors the left one through the sagittal plane: joints about x or z change sign.
_MIRROR = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])

# Tucked: the ROS pr2_tuck_arms pose (left [0.06, 1.25, 1.79, -1.68, -1.73, -0.10, -0.09],
# right [-0.02, 1.11, -1.56, -2.12, -1.42, -1.84, 0.21]; the right forearm folds above the left one), nudged by
# an IK (minimum distance 0.02 m, closest to the ROS pose) so it is collision free with our primitives.
# The mirrored left pose is NOT usable for the right arm: both forearms would cross at the same height.
# Seen from above the arms stay over the base (|y| < 0.32 m; the right elbow juts ~5 cm past the front edge, x < 0.39).
# Upper arm a little below horizontal, forearm pitched up, forearm/wrist rolled by pi so the wrist flex
# bends the hand back to level (pitch 0.5 - 1.6 + 1.1 = 0): the tool points straight ahead, palm level,
# fingers closing horizontally, ~0.78 m ahead of the shoulder pan axis and ~0.09 m above it (with the torso
# at 0.15: tool at about (0.73, -+0.188, 1.03) from base_footprint). Joints are >= 0.7 rad from their limits.
_READY_RIGHT = np.array([0.0, 0.5, 0.0, -1.6, np.pi, -1.1, np.pi])

TUCKED_ARM: dict[str, tuple[float, ...]] = {
    "r": (-0.04, 1.01, -1.54, -2.12, -1.42, -1.85, 0.21),
    "l": (0.08, 1.24, 1.79, -1.63, -1.74, -0.10, -0.09),
}
READY_ARM: dict[str, tuple[float, ...]] = {
    "r": tuple(float(v) for v in _READY_RIGHT),
    "l": tuple(float(v) for v in _READY_RIGHT * _MIRROR),
}
# The idle arm while the other one works: hanging beside its own shoulder, turned out to the side with the
# forearm folded up (links at x in [-0.11, 0.31] m from the base centre -- inside the base's front edge at
# 0.334 m -- and |y| <= 0.49 m), so the base can drive right up to a table or cabinet without the idle arm
# meeting it first, and the working arm's upper arm can sweep across the front of the body, which the
# classic tuck (idle forearm across the front) would block.
PARKED_ARM = {
    "l": (1.2, 1.35, 0.8, -2.25, 0.0, -1.0, 0.0),
    "r": (-1.2, 1.35, -0.8, -2.25, 0.0, -1.0, 0.0),
}

NAMED_CONFIGURATIONS = ("zero", "tucked", "ready")


def _check_side(side: str) -> str:
    if side not in SIDES:
        raise ValueError(f"side must be 'r' or 'l', got {side!r}")
    return side


def arm_joints(side: str) -> tuple[str, ...]:
    """The 7 arm joint names of one side, shoulder to wrist (chain order)."""
    _check_side(side)
    return tuple(f"{side}_{suffix}" for suffix in _ARM_JOINT_SUFFIXES)


def gripper_joints(side: str) -> tuple[str, ...]:
    """(leader, follower) finger joints; the follower mimics the leader, only the leader is actuated."""
    _check_side(side)
    return (f"{side}_gripper_l_finger_joint", f"{side}_gripper_r_finger_joint")


def tool_frame(side: str) -> str:
    """Grasp frame between the finger pads: x = approach, fingers close along y."""
    _check_side(side)
    return f"{side}_gripper_tool_frame"


def named_positions(plant, name: str, side_active: str = "r") -> np.ndarray:
    """Full plant position vector for a named configuration, base at the origin.

    "zero": all joints 0 (arms straight ahead). "tucked": both arms tucked, torso at 0.15.
    "ready": ``side_active`` arm in READY_ARM, the other tucked, torso at 0.15. Positions of
    joints not belonging to the PR2 (other models in the plant) keep the plant's defaults.
    """
    _check_side(side_active)
    if name not in NAMED_CONFIGURATIONS:
        raise ValueError(f"unknown configuration {name!r}; known: {NAMED_CONFIGURATIONS}")
    instance = plant.GetModelInstanceByName(MODEL_NAME)
    q = plant.GetPositions(plant.CreateDefaultContext()).copy()
    robot_joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance)]
    for joint in robot_joints:
        if joint.num_positions() == 1:
            q[joint.position_start()] = 0.0
    if name == "zero":
        return q
    values: dict[str, float] = {TORSO_JOINT: TORSO_WORKING_HEIGHT}
    for side in SIDES:
        arm = READY_ARM[side] if (name == "ready" and side == side_active) else TUCKED_ARM[side]
        values.update(zip(arm_joints(side), arm, strict=True))
    for joint_name, value in values.items():
        q[plant.GetJointByName(joint_name, instance).position_start()] = value
    return q
