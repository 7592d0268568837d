"""Checks of the scene object models in models/objects (geometry conventions, fits and clearances).

Everything is parsed offline through package://tai_drake/models/objects/<name>.sdf.
Furniture (table, cabinet, room, floor) is welded to the world by its body frame; task objects and
doors are left as free bodies whose pose is set in the context (bodies welded together would have
their collisions filtered by MultibodyPlant, which would make the clearance checks vacuous).
"""

import os

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

import math  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pydrake.geometry import Box, Cylinder, Role, Sphere  # noqa: E402
from pydrake.math import RigidTransform, RotationMatrix  # noqa: E402
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction  # noqa: E402
from pydrake.multibody.tree import SpatialInertia  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402

from tai_drake.model_paths import offline_parser  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
PACKAGE_XML = REPO / "package.xml"
OBJECTS_DIR = REPO / "models" / "objects"

TASK_OBJECTS = ["box", "lid", "small_box", "cereal", "bowl"]
DOORS = ["cabinet_door", "room_door"]
FURNITURE = ["table", "cabinet", "room", "floor"]
ALL_MODELS = TASK_OBJECTS + DOORS + FURNITURE

# Nominal masses [kg] (from the model spec) and tolerance.
MASSES = {
    "table": 25.0,
    "box": 0.6,
    "lid": 0.3,
    "small_box": 0.3,
    "cabinet": 20.0,
    "cabinet_door": 3.0,
    "cereal": 0.4,
    "bowl": 0.3,
    "room": 800.0,
    "room_door": 15.0,
    "floor": 1000.0,
}

# Required named frames per model (beyond the body frame).
REQUIRED_FRAMES = {
    "table": ["top_center"],
    "box": ["interior_bottom"],
    "lid": ["handle"],
    "cabinet": ["shelf_center", "door_hinge"],
    "cabinet_door": ["handle"],
    "room": ["door_hinge"],
    "room_door": ["handle"],
}

GRIPPER_MAX_OPENING = 0.09


def url(name):
    return f"package://tai_drake/models/objects/{name}.sdf"


class Scene:
    """A plant + scene graph holding the given models; furniture welded at given poses."""

    def __init__(self, models, welds=None, extra_spheres=()):
        welds = welds or {}
        builder = DiagramBuilder()
        self.plant, self.scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
        parser = offline_parser(self.plant)
        self.instances = {}
        for name in models:
            (inst,) = parser.AddModels(url=url(name))
            self.instances[name] = inst
            if name in welds:
                self.plant.WeldFrames(self.plant.world_frame(), self.body(name).body_frame(), welds[name])
        self.spheres = {}
        for sname, radius in extra_spheres:
            inst = self.plant.AddModelInstance(sname)
            body = self.plant.AddRigidBody(sname, inst, SpatialInertia.SolidSphereWithMass(0.05, radius))
            self.plant.RegisterCollisionGeometry(
                body, RigidTransform(), Sphere(radius), sname, CoulombFriction(0.8, 0.8)
            )
            self.spheres[sname] = body
        self.plant.Finalize()
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyContextFromRoot(self.context)
        self.sg_context = self.scene_graph.GetMyContextFromRoot(self.context)

    def body(self, name):
        return self.plant.GetBodyByName(name, self.instances[name])

    def frame(self, model, frame_name):
        return self.plant.GetFrameByName(frame_name, self.instances[model])

    def X_WF(self, model, frame_name):
        return self.frame(model, frame_name).CalcPoseInWorld(self.plant_context)

    def set_pose(self, name, X_WB):
        body = self.spheres[name] if name in self.spheres else self.body(name)
        self.plant.SetFreeBodyPose(self.plant_context, body, X_WB)

    def query(self):
        return self.scene_graph.get_query_output_port().Eval(self.sg_context)

    def _body_name(self, inspector, gid):
        return self.plant.GetBodyFromFrameId(inspector.GetFrameId(gid)).name()

    def min_distance(self, body_a, body_b, max_distance=1.0, exclude=()):
        """Minimum signed distance between collision geometries of two bodies (excluding named geometries)."""
        qo = self.query()
        inspector = qo.inspector()
        best = math.inf
        for pair in qo.ComputeSignedDistancePairwiseClosestPoints(max_distance):
            names = {self._body_name(inspector, pair.id_A), self._body_name(inspector, pair.id_B)}
            if names != {body_a, body_b}:
                continue
            geometry_names = {inspector.GetName(g).split("::")[-1] for g in (pair.id_A, pair.id_B)}
            if geometry_names & set(exclude):
                continue
            best = min(best, pair.distance)
        return best

    def colliding_pairs(self):
        qo = self.query()
        inspector = qo.inspector()
        return [
            (
                self._body_name(inspector, p.id_A),
                inspector.GetName(p.id_A),
                self._body_name(inspector, p.id_B),
                inspector.GetName(p.id_B),
                p.depth,
            )
            for p in qo.ComputePointPairPenetration()
        ]


def Rz(deg):
    return RigidTransform(RotationMatrix.MakeZRotation(math.radians(deg)), [0, 0, 0])


def shape_aabb_corners(shape):
    """Corner points (in the geometry frame) of an axis-aligned box bounding the primitive."""
    if isinstance(shape, Box):
        h = np.array([shape.width(), shape.depth(), shape.height()]) / 2
    elif isinstance(shape, Cylinder):
        h = np.array([shape.radius(), shape.radius(), shape.length() / 2])
    elif isinstance(shape, Sphere):
        h = np.full(3, shape.radius())
    else:  # pragma: no cover
        raise AssertionError(f"non-primitive shape {type(shape).__name__}")
    return np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])


def body_collision_aabb(scene, name):
    """(lo, hi) of the collision geometry of `name`'s body, in its body frame."""
    inspector = scene.scene_graph.model_inspector()
    fid = scene.plant.GetBodyFrameIdOrThrow(scene.body(name).index())
    pts = []
    for gid in inspector.GetGeometries(fid, Role.kProximity):
        X_BG = inspector.GetPoseInFrame(gid)
        corners = shape_aabb_corners(inspector.GetShape(gid))  # conservative for rotated cylinders
        pts.append(X_BG.multiply(corners.T).T)
    pts = np.vstack(pts)
    return pts.min(axis=0), pts.max(axis=0)


# --------------------------------------------------------------------------------------------- parsing


@pytest.mark.parametrize("name", ALL_MODELS)
def test_model_parses_offline_one_body_primitives(name):
    assert (OBJECTS_DIR / f"{name}.sdf").is_file()
    scene = Scene([name])
    plant, inst = scene.plant, scene.instances[name]
    assert plant.GetModelInstanceName(inst) == name
    bodies = plant.GetBodyIndices(inst)
    assert len(bodies) == 1, f"{name} must be a single rigid body"
    body = plant.get_body(bodies[0])
    assert body.name() == name
    m = body.default_mass()
    assert m > 0
    assert m == pytest.approx(MASSES[name], rel=0.05)
    M = body.default_spatial_inertia()
    assert M.IsPhysicallyValid()
    I_cm = M.CalcRotationalInertia().ShiftToCenterOfMass(m, M.get_com()).CopyToFullMatrix3()
    assert np.all(np.linalg.eigvalsh(I_cm) > 0)

    inspector = scene.scene_graph.model_inspector()
    fid = plant.GetBodyFrameIdOrThrow(body.index())
    n_collision = 0
    for role in (Role.kProximity, Role.kIllustration):
        gids = inspector.GetGeometries(fid, role)
        assert gids, f"{name} has no {role} geometry"
        for gid in gids:
            shape = inspector.GetShape(gid)
            assert isinstance(shape, (Box, Cylinder, Sphere)), f"{name}: {type(shape).__name__}"
            if role == Role.kProximity:
                n_collision += 1
                props = inspector.GetProximityProperties(gid)
                mu = props.GetProperty("material", "coulomb_friction")
                assert mu.dynamic_friction() == pytest.approx(0.8)
                assert mu.static_friction() == pytest.approx(0.9)
                if name in TASK_OBJECTS:
                    assert props.HasProperty("material", "hunt_crossley_dissipation")
    assert n_collision >= 1


@pytest.mark.parametrize("name", TASK_OBJECTS + ["table", "cabinet", "room"])
def test_body_frame_at_bottom_centre(name):
    """Body frame at the floor-level/bottom-face centre: geometry starts at z = 0, centred in x/y."""
    scene = Scene([name])
    lo, hi = body_collision_aabb(scene, name)
    assert lo[2] == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(lo[:2], -hi[:2], atol=1e-6)


def test_floor_top_surface_at_zero():
    scene = Scene(["floor"])
    lo, hi = body_collision_aabb(scene, "floor")
    assert hi[2] == pytest.approx(0.0, abs=1e-9)
    assert np.all(hi[:2] >= 4.0)


@pytest.mark.parametrize("name", DOORS)
def test_door_frame_on_hinge_axis(name):
    """Door slab starts at the hinge (y = 0) and extends along +y; bottom at z = 0; handle on -x."""
    scene = Scene([name])
    lo, hi = body_collision_aabb(scene, name)
    assert lo[1] == pytest.approx(0.0, abs=1e-6)
    assert lo[2] == pytest.approx(0.0, abs=1e-6)
    X_BH = scene.X_WF(name, "handle")  # body at identity in the default context
    p = X_BH.translation()
    assert p[0] < -0.03, "handle must stand off the -x face"
    assert p[1] > 0.8 * hi[1], "handle must be near the free edge"
    # Handle x axis points out of the handle toward the hand (-x of the door).
    np.testing.assert_allclose(X_BH.rotation().col(0), [-1, 0, 0], atol=1e-9)


@pytest.mark.parametrize("model,frames", sorted(REQUIRED_FRAMES.items()))
def test_required_frames_exist(model, frames):
    scene = Scene([model])
    for f in frames:
        assert scene.plant.HasFrameNamed(f, scene.instances[model]), f"{model} lacks frame {f}"


def test_table_top_center():
    scene = Scene(["table"])
    X = scene.X_WF("table", "top_center")
    np.testing.assert_allclose(X.translation(), [0, 0, 0.72], atol=1e-9)
    lo, hi = body_collision_aabb(scene, "table")
    assert hi[2] == pytest.approx(0.72, abs=1e-9)
    np.testing.assert_allclose(hi[:2] - lo[:2], [0.80, 1.40], atol=1e-9)


# --------------------------------------------------------------------------------------------- box/lid


def test_small_box_fits_inside_box_with_clearance():
    scene = Scene(["box", "small_box"])
    scene.set_pose("box", RigidTransform())
    X_W_ib = scene.X_WF("box", "interior_bottom")
    np.testing.assert_allclose(X_W_ib.translation(), [0, 0, 0.01], atol=1e-9)
    scene.set_pose("small_box", X_W_ib)
    # Resting on the floor: touching but not penetrating.
    assert scene.min_distance("box", "small_box") >= -1e-6
    assert not [p for p in scene.colliding_pairs() if p[4] > 1e-6]
    # Walls clear by >= 1.5 cm on every side (lift 1 mm to take the floor contact out of the way).
    scene.set_pose("small_box", X_W_ib @ RigidTransform([0, 0, 0.001]))
    assert not scene.query().HasCollisions()
    assert scene.min_distance("box", "small_box", exclude=("floor",)) >= 0.015 - 1e-9
    # The small box is also fully below the rim (so the lid closes over it).
    small_lo, small_hi = body_collision_aabb(scene, "small_box")
    box_lo, box_hi = body_collision_aabb(scene, "box")
    assert X_W_ib.translation()[2] + small_hi[2] < box_hi[2] - 0.02


def test_lid_sits_on_box_without_penetration():
    scene = Scene(["box", "lid"])
    scene.set_pose("box", RigidTransform())
    box_height = 0.15
    scene.set_pose("lid", RigidTransform([0, 0, box_height]))
    d = scene.min_distance("box", "lid")
    assert -1e-4 <= d <= 1e-4, "lid must rest on the box rim"
    # Lifted slightly it is clear of everything; lowered 5 mm it would penetrate (it really covers the rim).
    scene.set_pose("lid", RigidTransform([0, 0, box_height + 0.001]))
    assert not scene.query().HasCollisions()
    scene.set_pose("lid", RigidTransform([0, 0, box_height - 0.005]))
    assert scene.query().HasCollisions()


def test_lid_handle_is_graspable_from_above():
    scene = Scene(["lid"], extra_spheres=[("finger_l", 0.008), ("finger_r", 0.008)])
    scene.set_pose("lid", RigidTransform())
    X_WH = scene.X_WF("lid", "handle")
    np.testing.assert_allclose(X_WH.rotation().col(0), [0, 0, 1], atol=1e-9)  # hand comes from above
    np.testing.assert_allclose(X_WH.rotation().col(1), [0, 1, 0], atol=1e-9)  # fingers close along y
    p = X_WH.translation()
    # Finger tips (spheres r 8 mm) either side of the 2.5 cm bar, at bar height: free; inside 9 cm.
    for s, y in (("finger_l", 0.0125 + 0.010), ("finger_r", -(0.0125 + 0.010))):
        scene.set_pose(s, RigidTransform(p + [0, y, 0]))
    assert not scene.query().HasCollisions()
    assert 2 * (0.0125 + 0.010 + 0.008) < GRIPPER_MAX_OPENING
    # Closing on the bar hits it.
    scene.set_pose("finger_l", RigidTransform(p + [0, 0.012, 0]))
    assert scene.query().HasCollisions()


# --------------------------------------------------------------------------------------------- cabinet


def _cabinet_scene(extra=()):
    return Scene(["cabinet", "cabinet_door", *extra], welds={"cabinet": RigidTransform()})


def test_cabinet_geometry_and_frames():
    scene = Scene(["cabinet"])
    lo, hi = body_collision_aabb(scene, "cabinet")
    np.testing.assert_allclose(lo, [-0.225, -0.30, 0.0], atol=1e-9)
    np.testing.assert_allclose(hi, [0.225, 0.30, 1.10], atol=1e-9)
    X_S = scene.X_WF("cabinet", "shelf_center")
    assert X_S.translation()[2] == pytest.approx(0.75, abs=0.01)
    X_H = scene.X_WF("cabinet", "door_hinge")
    np.testing.assert_allclose(X_H.translation()[1], -0.30, atol=1e-9)
    assert X_H.translation()[0] < -0.225
    np.testing.assert_allclose(X_H.rotation().matrix(), np.eye(3), atol=1e-12)


def test_cabinet_door_closed_and_swung_clear_of_carcass():
    scene = _cabinet_scene()
    X_W_hinge = scene.X_WF("cabinet", "door_hinge")
    for deg in np.linspace(0.0, 90.0, 7):
        scene.set_pose("cabinet_door", X_W_hinge @ Rz(deg))
        d = scene.min_distance("cabinet", "cabinet_door")
        assert d >= 0.003 - 1e-9, f"door at {deg} deg is {d} m from the carcass"
        assert not scene.query().HasCollisions()
    # Closed: it really closes the front (within 1 cm of the carcass, covering the whole opening).
    scene.set_pose("cabinet_door", X_W_hinge)
    assert scene.min_distance("cabinet", "cabinet_door") <= 0.01
    lo, hi = body_collision_aabb(scene, "cabinet_door")
    p0 = X_W_hinge.translation()
    assert p0[1] + lo[1] <= -0.28 and p0[1] + hi[1] >= 0.28  # spans the inner width
    assert p0[2] + lo[2] <= 0.02 and p0[2] + hi[2] >= 1.08
    # Positive angles open: swinging the other way drives the door into the carcass.
    scene.set_pose("cabinet_door", X_W_hinge @ Rz(-30))
    assert scene.query().HasCollisions()
    # Opened 90 deg the free edge has swung to -x (toward the handle side).
    scene.set_pose("cabinet_door", X_W_hinge @ Rz(90))
    X_WH = scene.X_WF("cabinet_door", "handle")
    assert X_WH.translation()[0] < X_W_hinge.translation()[0] - 0.4


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0])
def test_cereal_fits_on_shelf_inside_closed_cabinet(yaw_deg):
    scene = _cabinet_scene(extra=["cereal"])
    scene.set_pose("cabinet_door", scene.X_WF("cabinet", "door_hinge"))
    X_WS = scene.X_WF("cabinet", "shelf_center")
    scene.set_pose("cereal", X_WS @ Rz(yaw_deg))
    # Resting on the shelf (touching, no penetration), clear of the door.
    assert scene.min_distance("cabinet", "cereal") >= -1e-6
    assert scene.min_distance("cabinet", "cereal", exclude=("shelf",)) >= 0.02
    assert scene.min_distance("cabinet_door", "cereal") >= 0.02
    scene.set_pose("cereal", X_WS @ Rz(yaw_deg) @ RigidTransform([0, 0, 0.001]))
    assert not scene.query().HasCollisions()


# --------------------------------------------------------------------------------------------- room


def test_room_geometry():
    scene = Scene(["room"])
    lo, hi = body_collision_aabb(scene, "room")
    np.testing.assert_allclose(lo, [-0.05, -2.5, 0.0], atol=1e-9)
    np.testing.assert_allclose(hi, [0.05, 2.5, 2.2], atol=1e-9)
    X_H = scene.X_WF("room", "door_hinge")
    np.testing.assert_allclose(X_H.rotation().matrix(), np.eye(3), atol=1e-12)


def test_room_door_closed_and_open_clear_of_walls():
    scene = Scene(["room", "room_door"], welds={"room": RigidTransform()})
    X_W_hinge = scene.X_WF("room", "door_hinge")
    for deg in np.linspace(0.0, 90.0, 7):
        scene.set_pose("room_door", X_W_hinge @ Rz(deg))
        d = scene.min_distance("room", "room_door")
        assert d >= 0.003 - 1e-9, f"door at {deg} deg is {d} m from the wall"
        assert not scene.query().HasCollisions()
    scene.set_pose("room_door", X_W_hinge)
    # Fills the doorway: gaps at most 3 cm at the sides/top.
    assert scene.min_distance("room", "room_door") <= 0.03
    X_WH = scene.X_WF("room_door", "handle")
    assert X_WH.translation()[2] == pytest.approx(1.0, abs=0.05)
    assert X_WH.translation()[0] < -0.05  # reachable from the -x side of the wall
    np.testing.assert_allclose(X_WH.rotation().col(0), [-1, 0, 0], atol=1e-9)
    # Swinging it the wrong way (negative angle) makes the hinge-side edge dig into the wall.
    scene.set_pose("room_door", X_W_hinge @ Rz(-60))
    assert scene.query().HasCollisions()
    # Opened 90 deg the slab lies along -x in front of the wall.
    scene.set_pose("room_door", X_W_hinge @ Rz(90))
    assert scene.X_WF("room_door", "handle").translation()[0] < -0.7


# --------------------------------------------------------------------------------------------- bowl


def test_bowl_is_concave():
    scene = Scene(["bowl"], extra_spheres=[("probe", 0.02)])
    scene.set_pose("bowl", RigidTransform())
    # Inside the bowl, 3 cm above its inner floor: free.
    scene.set_pose("probe", RigidTransform([0, 0, 0.01 + 0.03]))
    assert not scene.query().HasCollisions()
    assert scene.min_distance("bowl", "probe") > 0.005
    # At radius 0.075 (in the wall) it hits the wall, for several azimuths.
    for az in np.radians([0, 17, 45, 100, 200, 315]):
        scene.set_pose("probe", RigidTransform([0.075 * math.cos(az), 0.075 * math.sin(az), 0.04]))
        assert scene.query().HasCollisions()
    lo, hi = body_collision_aabb(scene, "bowl")
    assert 0.075 <= hi[0] <= 0.085
    assert 0.065 <= hi[2] <= 0.08


# --------------------------------------------------------------------------------------------- grasps


@pytest.mark.parametrize("name,axis,width", [("small_box", 1, 0.08), ("cereal", 0, 0.07)])
def test_grasp_width_fits_gripper(name, axis, width):
    scene = Scene([name])
    lo, hi = body_collision_aabb(scene, name)
    assert hi[axis] - lo[axis] == pytest.approx(width, abs=1e-9)
    assert width < GRIPPER_MAX_OPENING
