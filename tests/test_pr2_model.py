"""Our PR2 URDF: loads offline, matches the reference kinematics, and its named configurations are usable."""

import os

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

import itertools  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pydrake.geometry import Box, Capsule, Cylinder, Sphere  # noqa: E402
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402

from tai_drake.model_paths import offline_parser  # noqa: E402
from tai_drake.world import pr2  # noqa: E402

# Forward kinematics at q = 0 of the public PR2 description (pr2_description URDF).
REFERENCE_FK = {
    "r_gripper_tool_frame": (0.951, -0.188, 0.790675),
    "l_gripper_tool_frame": (0.951, 0.188, 0.790675),
    "torso_lift_link": (-0.05, 0.0, 0.790675),
    "r_shoulder_pan_link": (-0.05, -0.188, 0.790675),
    "head_tilt_link": (0.00093, 0.0, 1.172125),
    "high_def_optical_frame": (0.02413, -0.109, 1.271625),
}
REFERENCE_LIMITS = {
    "torso_lift_joint": (0.0, 0.31),
    "r_shoulder_pan_joint": (-2.2853981634, 0.714601836603),
    "l_shoulder_pan_joint": (-0.714601836603, 2.2853981634),
    "r_shoulder_lift_joint": (-0.5236, 1.3963),
    "l_upper_arm_roll_joint": (-0.8, 3.9),
    "r_elbow_flex_joint": (-2.3213, 0.0),
    "l_wrist_flex_joint": (-2.094, 0.0),
    "head_tilt_joint": (-0.471238, 1.39626),
}
MARGIN = 0.01  # metres: named configurations keep this clearance between unfiltered robot geometries


class Robot:
    """A PR2 alone in a diagram with its scene graph, as the tests need it."""

    def __init__(self, time_step: float = 0.001):
        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
        parser = offline_parser(self.plant)
        (self.instance,) = parser.AddModelsFromUrl(pr2.PR2_URDF_URL)
        self.plant.WeldFrames(self.plant.world_frame(), self.plant.GetFrameByName(pr2.BASE_ORIGIN))
        self.plant.Finalize()
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyContextFromRoot(self.context)
        self.inspector = self.scene_graph.model_inspector()

    def set_q(self, q: np.ndarray) -> None:
        self.plant.SetPositions(self.plant_context, q)

    def query(self):
        return self.scene_graph.get_query_output_port().Eval(
            self.scene_graph.GetMyContextFromRoot(self.context)
        )

    def position(self, frame: str) -> np.ndarray:
        return self.plant.GetFrameByName(frame).CalcPoseInWorld(self.plant_context).translation()

    def collision_geometries(self, body_name: str) -> list:
        return self.plant.GetCollisionGeometriesForBody(self.plant.GetBodyByName(body_name))

    def world_aabb(self, geometry_ids) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box (in the world) around the given primitives at the current configuration."""
        query = self.query()
        points = [query.GetPoseInWorld(g) @ _local_corners(self.inspector.GetShape(g)) for g in geometry_ids]
        cloud = np.hstack(points)
        return cloud.min(axis=1), cloud.max(axis=1)


def _local_corners(shape) -> np.ndarray:
    """3x8 corners of the shape's bounding box in its own frame (primitives only, as the model uses)."""
    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
    elif isinstance(shape, Cylinder):
        half = np.array([shape.radius(), shape.radius(), shape.length() / 2])
    elif isinstance(shape, Capsule):
        half = np.array([shape.radius(), shape.radius(), shape.length() / 2 + shape.radius()])
    elif isinstance(shape, Sphere):
        half = np.full(3, shape.radius())
    else:
        raise TypeError(f"unexpected non-primitive shape {shape}")
    return np.array(list(itertools.product(*[(-h, h) for h in half]))).T


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


def _named(robot: Robot) -> dict[str, np.ndarray]:
    return {
        "zero": pr2.named_positions(robot.plant, "zero"),
        "tucked": pr2.named_positions(robot.plant, "tucked"),
        "ready_r": pr2.named_positions(robot.plant, "ready", side_active="r"),
        "ready_l": pr2.named_positions(robot.plant, "ready", side_active="l"),
    }


def test_loads_offline_with_expected_dimensions(robot):
    plant = robot.plant
    assert plant.num_positions() == 3 + 1 + 2 + 7 + 2 + 7 + 2 == 24
    assert plant.num_velocities() == 24
    assert plant.num_actuators() == 22
    assert pr2.models_root().joinpath("package.xml").is_file()
    # the package URL resolves to the file in this repository
    parser = offline_parser(plant)
    assert not parser.package_map().Contains("drake_models")
    pr2.add_tai_drake_package(parser.package_map())  # idempotent
    assert parser.package_map().GetPath("tai_drake") == str(pr2.models_root())


def test_exported_joint_and_frame_names_exist(robot):
    plant = robot.plant
    names = list(pr2.BASE_JOINTS) + [pr2.TORSO_JOINT] + list(pr2.HEAD_JOINTS)
    for side in ("r", "l"):
        assert len(pr2.arm_joints(side)) == 7
        names += list(pr2.arm_joints(side)) + list(pr2.gripper_joints(side))
        assert plant.HasFrameNamed(pr2.tool_frame(side))
    assert len(names) == 24
    for name in names:
        assert plant.HasJointNamed(name), name
    # actuated: every joint but the mimicking r finger of each gripper
    actuated = {plant.get_joint_actuator(a).joint().name() for a in plant.GetJointActuatorIndices()}
    assert actuated == set(names) - {pr2.gripper_joints("r")[1], pr2.gripper_joints("l")[1]}
    for frame in (
        "base_footprint",
        "base_link",
        "head_plate_frame",
        "high_def_optical_frame",
        "r_gripper_palm_link",
        "l_wrist_roll_link",
        "r_upper_arm_link",
        "l_forearm_link",
    ):
        assert plant.HasFrameNamed(frame), frame


def test_forward_kinematics_matches_reference_at_zero(robot):
    robot.set_q(pr2.named_positions(robot.plant, "zero"))
    for frame, expected in REFERENCE_FK.items():
        np.testing.assert_allclose(robot.position(frame), expected, atol=1e-6, err_msg=frame)
    X = robot.plant.GetFrameByName("r_wrist_roll_link").CalcPose(
        robot.plant_context, robot.plant.GetFrameByName("r_gripper_tool_frame")
    )
    np.testing.assert_allclose(X.inverse().translation(), [0.18, 0, 0], atol=1e-9)
    np.testing.assert_allclose(X.rotation().matrix(), np.eye(3), atol=1e-9)


def test_torso_lift_raises_the_tool(robot):
    q = pr2.named_positions(robot.plant, "zero")
    robot.set_q(q)
    before = robot.position("r_gripper_tool_frame")
    q[robot.plant.GetJointByName(pr2.TORSO_JOINT).position_start()] = 0.31
    robot.set_q(q)
    np.testing.assert_allclose(robot.position("r_gripper_tool_frame") - before, [0, 0, 0.31], atol=1e-9)


def test_base_joints_move_base_footprint(robot):
    q = pr2.named_positions(robot.plant, "zero")
    start = {j: robot.plant.GetJointByName(j).position_start() for j in pr2.BASE_JOINTS}
    q[start["x"]], q[start["y"]], q[start["theta"]] = 1.0, -2.0, np.pi / 2
    robot.set_q(q)
    X = robot.plant.GetFrameByName(pr2.BASE_FRAME).CalcPoseInWorld(robot.plant_context)
    np.testing.assert_allclose(X.translation(), [1.0, -2.0, 0.0], atol=1e-12)
    # the right tool, 0.951 ahead and 0.188 right of the base at q = 0, is now ahead along +y
    np.testing.assert_allclose(
        robot.position("r_gripper_tool_frame"), [1.188, -2.0 + 0.951, 0.790675], atol=1e-9
    )


def test_joint_limits_match_reference(robot):
    for name, (lower, upper) in REFERENCE_LIMITS.items():
        joint = robot.plant.GetJointByName(name)
        assert joint.position_lower_limits()[0] == pytest.approx(lower, abs=1e-9), name
        assert joint.position_upper_limits()[0] == pytest.approx(upper, abs=1e-9), name
    assert robot.plant.GetJointByName("torso_lift_joint").velocity_upper_limits()[0] == pytest.approx(0.013)
    assert robot.plant.GetJointByName("x").position_upper_limits()[0] == pytest.approx(50.0)
    for continuous in ("theta", "r_forearm_roll_joint", "l_wrist_roll_joint"):
        joint = robot.plant.GetJointByName(continuous)
        assert np.isinf(joint.position_upper_limits()[0]) and np.isinf(joint.position_lower_limits()[0])
        assert np.isfinite(joint.velocity_upper_limits()[0])


def test_named_configurations_within_limits(robot):
    lower = robot.plant.GetPositionLowerLimits()
    upper = robot.plant.GetPositionUpperLimits()
    for name, q in _named(robot).items():
        assert q.shape == (24,)
        assert np.all(q >= lower) and np.all(q <= upper), name
    q = pr2.named_positions(robot.plant, "ready", side_active="r")
    arm = [robot.plant.GetJointByName(j).position_start() for j in pr2.arm_joints("r")]
    np.testing.assert_allclose(q[arm], pr2.READY_ARM["r"])
    assert q[robot.plant.GetJointByName(pr2.TORSO_JOINT).position_start()] == pytest.approx(0.15)
    with pytest.raises(ValueError):
        pr2.named_positions(robot.plant, "dance")


@pytest.mark.parametrize("name", ["zero", "tucked", "ready_r", "ready_l"])
def test_named_configurations_are_collision_free_with_margin(robot, name):
    robot.set_q(_named(robot)[name])
    query = robot.query()
    assert not query.HasCollisions(), name
    pairs = query.ComputeSignedDistancePairwiseClosestPoints(max_distance=0.05)
    closest = min((p.distance for p in pairs), default=np.inf)
    assert closest >= MARGIN, f"{name}: closest unfiltered pair at {closest:.4f} m"


def test_tucked_arms_stay_over_the_base(robot):
    robot.set_q(pr2.named_positions(robot.plant, "tucked"))
    arm_bodies = [
        b
        for side in ("r", "l")
        for b in (f"{side}_upper_arm_link", f"{side}_forearm_link", f"{side}_gripper_palm_link")
    ]
    ids = [g for b in arm_bodies for g in robot.collision_geometries(b)]
    lo, hi = robot.world_aabb(ids)
    assert np.all(np.abs(lo[:2]) <= 0.40) and np.all(np.abs(hi[:2]) <= 0.40), (lo, hi)
    assert lo[2] > 0.35  # above the base top


def test_ready_tool_pose_is_level_and_in_front(robot):
    robot.set_q(pr2.named_positions(robot.plant, "ready", side_active="r"))
    X = robot.plant.GetFrameByName(pr2.tool_frame("r")).CalcPoseInWorld(robot.plant_context)
    np.testing.assert_allclose(X.rotation().matrix(), np.eye(3), atol=1e-6)  # approach +x, palm level
    p = X.translation()
    assert 0.6 < p[0] < 0.85 and abs(p[1] + 0.188) < 1e-6 and 0.95 < p[2] < 1.1


def test_gripper_opens_to_max_opening_and_is_coupled(robot):
    plant = robot.plant
    assert plant.num_constraints() == 2  # one coupler (mimic) per gripper
    for side in ("r", "l"):
        leader, follower = (plant.GetJointByName(j) for j in pr2.gripper_joints(side))
        assert leader.position_upper_limits()[0] == pytest.approx(pr2.GRIPPER_MAX_OPENING / 2)
        q = pr2.named_positions(plant, "zero")
        q[leader.position_start()] = q[follower.position_start()] = pr2.GRIPPER_MAX_OPENING / 2
        robot.set_q(q)
        query = robot.query()
        pad_l = robot.collision_geometries(f"{side}_gripper_l_finger_link")
        pad_r = robot.collision_geometries(f"{side}_gripper_r_finger_link")
        pad_l = [g for g in pad_l if robot.inspector.GetName(g).endswith("_pad")]
        pad_r = [g for g in pad_r if robot.inspector.GetName(g).endswith("_pad")]
        gap = query.ComputeSignedDistancePairClosestPoints(pad_l[0], pad_r[0]).distance
        assert gap == pytest.approx(pr2.GRIPPER_MAX_OPENING, abs=0.005)
        # the tool frame is midway between the pads
        tool = robot.position(pr2.tool_frame(side))
        pads = [query.GetPoseInWorld(g).translation() for g in (pad_l[0], pad_r[0])]
        np.testing.assert_allclose((pads[0] + pads[1]) / 2, tool, atol=1e-6)


def test_continuous_time_plant_keeps_the_coupler():
    """IK and collision checking use a continuous plant; the mimic must survive there too."""
    assert Robot(time_step=0.0).plant.num_constraints() == 2


def test_collision_geometry_is_primitive_moderate_and_covers_the_links(robot):
    inspector = robot.inspector
    ids = [
        g
        for b in robot.plant.GetBodyIndices(robot.instance)
        for g in robot.plant.GetCollisionGeometriesForBody(robot.plant.get_body(b))
    ]
    assert 28 <= len(ids) <= 45
    for g in ids:
        assert isinstance(inspector.GetShape(g), (Box, Cylinder, Capsule, Sphere))
    robot.set_q(pr2.named_positions(robot.plant, "zero"))
    lo, hi = robot.world_aabb(robot.collision_geometries("base_link"))
    assert hi[0] - lo[0] >= 0.6 and hi[1] - lo[1] >= 0.6
    assert lo[2] == pytest.approx(0.051, abs=1e-6) and hi[2] >= 0.70
    # shoulder housing reaches about 0.49 m below the shoulder, the upper arm spans the 0.4 m to the elbow
    lo, hi = robot.world_aabb(robot.collision_geometries("r_shoulder_pan_link"))
    assert lo[2] <= 0.790675 - 0.48
    lo, hi = robot.world_aabb(robot.collision_geometries("r_upper_arm_link"))
    assert lo[0] <= -0.05 + 0.1 + 0.01 and hi[0] >= -0.05 + 0.1 + 0.48
    total = robot.plant.CalcTotalMass(robot.plant_context, [robot.instance])
    assert 240 < total < 270
