"""The planning world: one Drake diagram per scenario, reused for every query.

Every movable task object is a free body whose pose comes from a ``State``; the PR2's base (x, y, theta)
and torso come from the state too, its arms from a joint vector. The diagram and its contexts are built once;
a query only writes positions into the context and asks SceneGraph, so thousands of checks stay cheap.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from scipy.spatial import ConvexHull, QhullError

from tai_drake.scenario import Scenario
from tai_drake.state import BasePose, State
from tai_drake.world import pr2
from tai_drake.world.assembly import ScenarioModels, add_scenario_models
from tai_drake.world.collision_filters import filter_hinged_pairs
from tai_drake.world.contacts import OBJECT, ROBOT, SCENE, SELF_TOLERANCE, Contact, Interrupted, QueryCounts


class PlanningWorld:
    """A kinematic Drake world of a scenario: the PR2, the scenery and the task objects as free bodies."""

    def __init__(self, scenario: Scenario, *, arm: str | None = None):
        self._interrupt: Callable[[], bool] | None = None
        self.scenario = scenario
        self.arm = arm or scenario.planner.arm
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
        self.models: ScenarioModels = add_scenario_models(plant, scenario, hinged=False)
        plant.Finalize()
        self.hinged = filter_hinged_pairs(plant, scene_graph, scenario, self.models)
        self.plant: MultibodyPlant = plant
        self.scene_graph: SceneGraph = scene_graph
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self.sg_context = scene_graph.GetMyMutableContextFromRoot(self.context)
        self.counts = QueryCounts()
        self.robot = self.models.robot
        self.object_names = scenario.object_names
        self.movable = scenario.movable_objects
        self._index_robot()
        self._index_geometry()
        self._pair_roots: list = []
        self._make_pair_contexts()
        q = pr2.named_positions(plant, "ready", side_active=self.arm)
        self.q_nominal = q[self._robot_offset:self._robot_offset + len(self._robot_slice_all)].copy()
        self.q_nominal[self.gripper_indices[self.arm]] = 0.5 * pr2.GRIPPER_MAX_OPENING  # planning: hand open
        idle = "l" if self.arm == "r" else "r"
        self.q_nominal[self.arm_indices[idle]] = pr2.PARKED_ARM[idle]
        self.set_robot_positions(self.q_nominal)
        self.set_state(scenario.initial())

    # ------------------------------------------------------------------------------ indexing

    def _index_robot(self) -> None:
        plant = self.plant
        start = plant.GetJointByName(pr2.BASE_JOINTS[0], self.robot).position_start()
        n = plant.num_positions(self.robot)
        self._robot_slice_all = np.arange(n)  # robot-instance position vector indexing
        self._robot_offset = start

        def idx(name: str) -> int:
            return plant.GetJointByName(name, self.robot).position_start() - start

        self.base_indices = np.array([idx(j) for j in pr2.BASE_JOINTS])
        self.torso_index = idx(pr2.TORSO_JOINT)
        self.arm_indices = {s: np.array([idx(j) for j in pr2.arm_joints(s)]) for s in ("r", "l")}
        self.gripper_indices = {s: np.array([idx(j) for j in pr2.gripper_joints(s)]) for s in ("r", "l")}
        self.q_lower = plant.GetPositionLowerLimits()[start:start + n]
        self.q_upper = plant.GetPositionUpperLimits()[start:start + n]
        self.tool_frames = {s: plant.GetFrameByName(pr2.tool_frame(s), self.robot) for s in ("r", "l")}
        self.gripper_bodies = {
            s: [b for b in plant.GetBodiesWeldedTo(plant.GetBodyByName(f"{s}_gripper_palm_link", self.robot))]
            + [plant.get_joint(plant.GetJointByName(j, self.robot).index()).child_body()
               for j in pr2.gripper_joints(s)]
            for s in ("r", "l")
        }

    def _index_geometry(self) -> None:
        inspector = self.scene_graph.model_inspector()
        plant = self.plant
        object_of_instance = {inst: name for name, inst in self.models.object_instances.items()}
        self._owner: dict = {}
        self._kind: dict = {}
        self._geoms_of_object: dict[str, list] = {n: [] for n in self.object_names}
        self._robot_geoms: list = []
        for gid in inspector.GetAllGeometryIds(Role.kProximity):
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(gid))
            inst = body.model_instance()
            if inst == self.robot:
                self._owner[gid], self._kind[gid] = f"pr2/{body.name()}", ROBOT
                self._robot_geoms.append(gid)
            elif inst in object_of_instance:
                name = object_of_instance[inst]
                self._owner[gid], self._kind[gid] = name, OBJECT
                self._geoms_of_object[name].append(gid)
            else:
                self._owner[gid], self._kind[gid] = f"scene/{plant.GetModelInstanceName(inst)}", SCENE
        self._gripper_geoms = {
            s: GeometrySet(
                [g for b in self.gripper_bodies[s] for g in plant.GetCollisionGeometriesForBody(b)])
            for s in ("r", "l")
        }

    def geometry_owner(self, gid) -> str:
        return self._owner[gid]

    @property
    def robot_position_slice(self) -> slice:
        """Where the robot's positions sit in the plant's full position vector."""
        return slice(self._robot_offset, self._robot_offset + len(self._robot_slice_all))

    def arm_velocity_indices(self, side: str) -> np.ndarray:
        """The arm joints' indices in the plant's full velocity vector (Jacobian columns)."""
        return np.array([self.plant.GetJointByName(j, self.robot).velocity_start() for j in pr2.arm_joints(side)])

    def robot_geometries(self) -> list:
        """The robot's proximity geometries."""
        return list(self._robot_geoms)

    def object_geometries(self, name: str) -> list:
        """A task object's proximity geometries."""
        return list(self._geoms_of_object[name])

    def non_robot_geometries(self) -> list:
        """Every proximity geometry that is not the robot's: task objects and scenery."""
        return [g for g, k in self._kind.items() if k != ROBOT]

    def geometry_kind(self, gid) -> str:
        """``ROBOT``, ``OBJECT`` or ``SCENE``."""
        return self._kind[gid]

    # ------------------------------------------------------------------------------ state in/out

    def set_state(self, state: State, *, robot_base: bool = True) -> None:
        """Write object poses (movable objects) and the base/torso of ``state`` into the context."""
        for name in self.movable:
            self.plant.SetFreeBodyPose(self.plant_context, self.models.object_bodies[name], state.pose(name))
        if robot_base:
            q = self.robot_positions()
            q[self.base_indices] = state.base.as_array()
            q[self.torso_index] = state.torso
            self.set_robot_positions(q)

    def set_object_pose(self, name: str, X_WO: RigidTransform) -> None:
        self.plant.SetFreeBodyPose(self.plant_context, self.models.object_bodies[name], X_WO)

    def object_pose(self, name: str) -> RigidTransform:
        return self.plant.EvalBodyPoseInWorld(self.plant_context, self.models.object_bodies[name])

    def current_state(self) -> State:
        q = self.robot_positions()
        objects = {n: self.object_pose(n) for n in self.object_names}
        return State(objects, BasePose.from_array(q[self.base_indices]), float(q[self.torso_index]))

    def robot_positions(self) -> np.ndarray:
        return self.plant.GetPositions(self.plant_context, self.robot).copy()

    def set_robot_positions(self, q: np.ndarray) -> None:
        self.plant.SetPositions(self.plant_context, self.robot, np.asarray(q, float))

    def robot_q(self, base: BasePose, torso: float, arm_q: np.ndarray | None = None,
                side: str | None = None, template: np.ndarray | None = None) -> np.ndarray:
        """A robot position vector from base, torso and (optionally) one arm's joints."""
        q = (self.q_nominal if template is None else template).copy()
        q[self.base_indices] = base.as_array()
        q[self.torso_index] = torso
        if arm_q is not None:
            q[self.arm_indices[side or self.arm]] = arm_q
        return q

    def tool_pose(self, side: str | None = None, q: np.ndarray | None = None) -> RigidTransform:
        if q is not None:
            self.set_robot_positions(q)
        frame = self.tool_frames[side or self.arm]
        return frame.CalcPoseInWorld(self.plant_context)

    # ------------------------------------------------------------------------------ collisions

    def _query(self, pairs: str = "all"):
        """The query object of one of the world's contexts: ``"all"`` pairs (the main context), ``"robot"``
        (the robot against itself and everything; object and scenery pairs filtered), ``"objects"`` (objects
        and scenery among themselves; the robot filtered) or ``"base"`` (the base link against everything but
        the robot). The filtered contexts get the main context's positions first: a query computes only the
        pairs it is asked about, and no caller sorts through the rest. Held objects (``carrying``) are
        filtered against their grippers in every context that has robot pairs."""
        port = self.scene_graph.get_query_output_port()
        if pairs == "all":
            self.sync_filters()
            return port.Eval(self.sg_context)
        if pairs in ("robot", "robot_env"):
            plant_ctx, sg_ctx = self._robot_context(frozenset(self._held), pairs == "robot_env")
        else:
            plant_ctx, sg_ctx = self._pair_contexts[pairs]
        self.plant.SetPositions(plant_ctx, self.plant.GetPositions(self.plant_context))
        return port.Eval(sg_ctx)

    def _new_context(self, decl: CollisionFilterDeclaration):
        ctx = self.diagram.CreateDefaultContext()
        sg_ctx = self.scene_graph.GetMyMutableContextFromRoot(ctx)
        self.scene_graph.collision_filter_manager(sg_ctx).Apply(decl)
        self._pair_roots.append(ctx)
        return self.plant.GetMyMutableContextFromRoot(ctx), sg_ctx

    def _make_pair_contexts(self) -> None:
        robot = GeometrySet(self._robot_geoms)
        rest = GeometrySet(self.non_robot_geometries())
        base = [g for g in self._robot_geoms if self._owner[g] == "pr2/base_link"]
        not_base = GeometrySet([g for g in self._robot_geoms if self._owner[g] != "pr2/base_link"])
        self._pair_contexts = {"objects": self._new_context(
            CollisionFilterDeclaration().ExcludeWithin(robot).ExcludeBetween(robot, rest))}
        if base:
            self._pair_contexts["base"] = self._new_context(
                CollisionFilterDeclaration().ExcludeWithin(rest).ExcludeWithin(robot).ExcludeBetween(not_base, rest))
        self._robot_contexts: dict[tuple[frozenset, bool], tuple] = {}
        self._held: list[tuple[str, str]] = []  # objects in a gripper (``carrying``), innermost last
        self._main_held: dict[tuple[str, str], object] = {}  # their transient filters on the main context

    def _held_filter(self, held) -> CollisionFilterDeclaration:
        decl = CollisionFilterDeclaration()
        for name, side in held:
            decl.ExcludeBetween(self._gripper_geoms[side], GeometrySet(self._geoms_of_object[name]))
        return decl

    def _robot_context(self, held: frozenset, env_only: bool = False):
        """The robot-pairs context with these (object, side) grasps filtered (``env_only``: the robot's own
        pairs too), made on first use and kept."""
        ctx = self._robot_contexts.get((held, env_only))
        if ctx is None:
            decl = self._held_filter(held).ExcludeWithin(GeometrySet(self.non_robot_geometries()))
            if env_only:
                decl.ExcludeWithin(GeometrySet(self._robot_geoms))
            ctx = self._robot_contexts[(held, env_only)] = self._new_context(decl)
        return ctx

    def sync_filters(self) -> None:
        """The main context's collision filters brought in line with the objects held now (``carrying``), for
        queries that read it directly (Drake's IK constraints): transient filters added or removed."""
        manager = self.scene_graph.collision_filter_manager(self.sg_context)
        want = set(self._held)
        for key in [k for k in self._main_held if k not in want]:
            manager.RemoveDeclaration(self._main_held.pop(key))
        for key in want - set(self._main_held):
            self._main_held[key] = manager.ApplyTransient(self._held_filter([key]))

    def set_interrupt(self, interrupt: Callable[[], bool] | None) -> None:
        """From now on every geometry query raises ``Interrupted`` when ``interrupt()`` is true (None: never),
        so a caller's deadline ends a long computation at its next query."""
        self._interrupt = interrupt

    def check_interrupt(self) -> None:
        if self._interrupt is not None and self._interrupt():
            raise Interrupted("interrupted by the caller")

    def has_collisions(self) -> bool:
        """Any penetration at all (robot, objects, scenery)."""
        self.check_interrupt()
        self.counts.collision += 1
        t = time.perf_counter()
        out = self._query().HasCollisions()
        self.counts.collision_s += time.perf_counter() - t
        return out

    def _penetrations(self, pairs: str) -> list:
        self.check_interrupt()
        self.counts.collision += 1
        t = time.perf_counter()
        query = self._query(pairs)
        out = [] if pairs == "robot" and not query.HasCollisions() else query.ComputePointPairPenetration()
        self.counts.collision_s += time.perf_counter() - t
        return out

    def _as_contacts(self, pairs, object_tolerance: float) -> list[Contact]:
        out: list[Contact] = []
        for pair in pairs:
            ka, kb = self._kind[pair.id_A], self._kind[pair.id_B]
            if ROBOT not in (ka, kb) and pair.depth < object_tolerance:
                continue
            if ka == ROBOT and kb == ROBOT and pair.depth < SELF_TOLERANCE:
                continue
            out.append(Contact(self._owner[pair.id_A], self._owner[pair.id_B], float(pair.depth), ka, kb))
        return out

    def contacts(self, *, object_tolerance: float = 1e-3) -> list[Contact]:
        """Penetrating pairs. Object-object and object-scenery touches shallower than ``object_tolerance``
        are resting contact, not collisions; anything touching the robot counts at any depth (the robot's
        own links only beyond ``SELF_TOLERANCE``)."""
        return self._as_contacts(self._penetrations("all"), object_tolerance)

    def robot_contacts(self, *, ignore_objects: Sequence[str] = (), ignore_depth: float = 1e-2) -> list[Contact]:
        """Robot contacts; touching an object in ``ignore_objects`` (the one being grasped) is allowed up to
        ``ignore_depth`` of penetration — a pushing gripper is still a collision."""
        ignore = set(ignore_objects)
        return [c for c in self._as_contacts(self._penetrations("robot"), 0.0)
                if not ({c.a, c.b} & ignore and c.depth < ignore_depth)]

    def object_contacts(self, names: Sequence[str] | None = None, *, tolerance: float = 1e-3) -> list[Contact]:
        """Collisions of the given objects (default all) with anything but the robot."""
        wanted = set(self.object_names if names is None else names)
        return [c for c in self._as_contacts(self._penetrations("objects"), tolerance) if {c.a, c.b} & wanted]

    def _distances(self, pairs: str, max_distance: float) -> list:
        self.check_interrupt()
        self.counts.distance += 1
        t = time.perf_counter()
        out = self._query(pairs).ComputeSignedDistancePairwiseClosestPoints(max_distance)
        self.counts.distance_s += time.perf_counter() - t
        return out

    def robot_min_distance(self, max_distance: float = 0.1) -> float:
        """Smallest signed distance between the robot and anything else (or itself), capped at max_distance."""
        return min([d.distance for d in self._distances("robot", max_distance)] + [max_distance])

    def robot_clearance(self, max_distance: float) -> float:
        """Smallest signed distance between the robot and anything not the robot (held objects' grasps
        filtered), capped at ``max_distance``."""
        return min([d.distance for d in self._distances("robot_env", max_distance)] + [max_distance])

    def body_clearance_of_arm(self, side: str, max_distance: float) -> float:
        """Smallest signed distance between the robot without the hand of ``side`` (its forearm, wrist and
        gripper, which go where the task is) and anything not the robot, capped at ``max_distance``: the room
        the base, the torso and the upper arm have where the hand works."""
        key = f"body_{side}"
        if key not in self._pair_contexts:
            hand = GeometrySet([g for g in self._robot_geoms if self._owner[g].startswith(
                (f"pr2/{side}_forearm", f"pr2/{side}_wrist", f"pr2/{side}_gripper"))])
            decl = (CollisionFilterDeclaration().ExcludeWithin(GeometrySet(self._robot_geoms))
                    .ExcludeWithin(GeometrySet(self.non_robot_geometries()))
                    .ExcludeBetween(hand, GeometrySet(self.non_robot_geometries())))
            self._pair_contexts[key] = self._new_context(decl)
        return min([d.distance for d in self._distances(key, max_distance)] + [max_distance])

    def object_clearance(self, name: str, max_distance: float) -> tuple[float, str]:
        """Smallest signed distance from object ``name`` to anything but the robot, capped at ``max_distance``,
        and what it is closest to ("" beyond the cap): a carried box must keep clear of the furniture by
        more than the arm's tracking error, not merely not touch it."""
        best, what = max_distance, ""
        for d in self._distances("objects", max_distance):
            a, b = self._owner[d.id_A], self._owner[d.id_B]
            if name in (a, b) and a != b and d.distance < best:
                best, what = float(d.distance), b if a == name else a
        return best, what

    def body_clearance(self, body: str, max_distance: float, *, ignore: Sequence[str] = ("scene/floor",)
                       ) -> tuple[float, str]:
        """Smallest signed distance from a robot body (``"pr2/base_link"``) to anything not the robot and
        not in ``ignore``, capped at ``max_distance``, and what it is closest to ("" beyond the cap): a base
        the simulator drives a few cm off its path must not be planned to brush a door frame."""
        best, what = max_distance, ""
        skip = set(ignore)
        pairs = "base" if body == "pr2/base_link" and "base" in self._pair_contexts else "robot"
        for d in self._distances(pairs, max_distance):
            a, b = self._owner[d.id_A], self._owner[d.id_B]
            if body not in (a, b):
                continue
            other, kind = (b, self._kind[d.id_B]) if a == body else (a, self._kind[d.id_A])
            if kind != ROBOT and other not in skip and d.distance < best:
                best, what = float(d.distance), other
        return best, what

    def robot_reach(self, q: np.ndarray, carried: str | None = None) -> float:
        """Radius (m) of the vertical cylinder round the base centre that holds all of the robot at ``q``, and
        the object ``carried`` where it is: whatever stays farther from the base centre cannot touch them."""
        from tai_drake.world.shapes import shape_points

        self.set_robot_positions(q)
        inspector = self.scene_graph.model_inspector()
        query = self._query()
        centre = np.asarray(q, float)[self.base_indices[:2]]
        gids = self._robot_geoms + (self._geoms_of_object[carried] if carried is not None else [])
        pts = np.vstack([shape_points(inspector.GetShape(g), query.GetPoseInWorld(g)) for g in gids])
        return float(np.max(np.linalg.norm(pts[:, :2] - centre, axis=1)))

    def object_footprint(self, name: str) -> tuple[np.ndarray, float]:
        """Centre (x, y) and radius (m) of a disc on the floor holding the object's geometry where it is now."""
        from tai_drake.world.shapes import shape_points

        inspector = self.scene_graph.model_inspector()
        query = self._query()
        pts = np.vstack([shape_points(inspector.GetShape(g), query.GetPoseInWorld(g))
                         for g in self._geoms_of_object[name]])[:, :2]
        c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        return c, float(np.max(np.linalg.norm(pts - c, axis=1)))

    def is_supported(self, name: str, *, gap: float = 0.015) -> bool:
        """Rests on something, stably: another body (not the robot) within ``gap`` at or below its centre,
        and under its centre of mass -- the point just below the contact right under the centre of mass is
        inside a support, or the centre of mass lies within the hull of three or more contacts (a lid
        across a box's rim). A box set down on the rim of a bowl beside it touches something below its
        centre but falls over. A door hangs on its hinge."""
        if name in self.hinged:
            return True
        self.check_interrupt()
        self.counts.distance += 1
        body = self.models.object_bodies[name]
        com = self.plant.EvalBodyPoseInWorld(self.plant_context, body) @ body.default_com()
        mine = set(self._geoms_of_object[name])
        t = time.perf_counter()
        query = self._query("objects")
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(gap)
        self.counts.distance_s += time.perf_counter() - t
        below = []
        for d in pairs:
            if (d.id_A in mine) == (d.id_B in mine):
                continue
            other, p_other = (d.id_B, d.p_BCb) if d.id_A in mine else (d.id_A, d.p_ACa)
            if self._kind[other] == ROBOT:
                continue
            p_W = query.GetPoseInWorld(other) @ p_other
            if p_W[2] <= com[2] + 1e-6:
                below.append((other, p_W))
        if not below:
            return False
        for other, p_W in below:
            probe = np.array([com[0], com[1], p_W[2] - 0.002])
            try:
                near = query.ComputeSignedDistanceToPoint(probe, 0.004)
            except RuntimeError:  # a shape the point query does not support: trust the contact
                return True
            if any(sd.id_G == other and sd.distance <= 0.003 for sd in near):
                return True
        return _within_hull(com[:2], np.array([p[:2] for _, p in below]))

    @contextmanager
    def carrying(self, name: str, side: str | None = None) -> Iterator[None]:
        """While the gripper holds ``name``: the gripper-object contact is the grasp, not a collision.

        Cheap to enter and leave: the robot queries go to a context kept per set of held objects, and the
        main context's transient filter is applied only when something reads the main context."""
        key = (name, side or self.arm)
        self._held.append(key)
        try:
            yield
        finally:
            del self._held[len(self._held) - 1 - self._held[::-1].index(key)]
            if key in self._main_held and key not in self._held:
                self.scene_graph.collision_filter_manager(self.sg_context).RemoveDeclaration(
                    self._main_held.pop(key))

    # ------------------------------------------------------------------------------ summaries

    def object_geometry_extent(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (min, max) of an object's collision geometry in its body frame."""
        from tai_drake.world.shapes import geometry_bounds_in_body

        return geometry_bounds_in_body(self, name)

    def summary(self) -> str:
        plant = self.plant
        lines = [
            f"scenario {self.scenario.name!r}: {plant.num_bodies()} bodies, {plant.num_positions()} positions "
            f"({plant.num_positions(self.robot)} robot), {len(self._owner)} collision geometries",
            f"task objects: {', '.join(self.object_names)} (movable: {', '.join(self.movable)})",
        ]
        state = self.current_state()
        for n in self.object_names:
            p = state.pose(n).translation()
            lines.append(f"  {n:14s} at ({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f})"
                         + ("  fixed" if n not in self.movable else ""))
        b = state.base
        lines.append(f"robot base at ({b.x:+.3f}, {b.y:+.3f}, yaw {np.degrees(b.yaw):+.1f} deg), torso {state.torso:.3f} m")
        return "\n".join(lines)


def _within_hull(p: np.ndarray, points: np.ndarray) -> bool:
    """Is the 2-D point inside the convex hull of three or more points (False when they are collinear)?"""
    if len(points) < 3:
        return False
    try:
        hull = ConvexHull(points)
    except QhullError:
        return False
    return bool(np.all(hull.equations[:, :2] @ p + hull.equations[:, 2] <= 1e-9))
