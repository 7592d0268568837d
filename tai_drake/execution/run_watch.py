"""What a simulated run watches as it goes: tracking error against the command, NaNs, unplanned contacts.

Contacts between the grasping gripper and its object near the grasp interval are planned; every other robot
contact, and a held object touching anything but the robot away from its grasp and release, is recorded.
A watch outlives one simulation world: ``rebind`` hands it the next world and plan of a closed-loop run (the
same scenario builds the same body indices), and what it saw so far is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import BodyIndex

from tai_drake.execution.trajectory import ExecutionPlan
from tai_drake.world.simulation_world import SIDES, SimulationWorld

CONTACT_GRACE_S = 0.3  # s round a grasp interval in which the gripper touching its object is planned
HELD_GRACE_S = 1.0  # s after a grasp and before a release in which a held object may touch its support


@dataclass(frozen=True)
class ContactEvent:
    """A robot body, or an object the robot holds (``"<object> (held)"``), touching something it was not meant
    to (aggregated over the run)."""

    robot_body: str
    other: str  # task object name or ``scene/<model>``
    t_first: float
    t_last: float
    max_force: float  # N
    samples: int


class RunWatch:
    """Per-segment checks: tracking error against the command, NaNs, and robot contacts."""

    def __init__(self, world: SimulationWorld, plan: ExecutionPlan, grace: float, held_grace: float):
        self.world = world
        self.plan = plan
        self.grace = grace
        self.held_grace = held_grace
        plant = world.plant
        lay = world.layout
        self._err = np.zeros(len(lay.act_q))
        self._finger_rows = np.array(list(lay.finger_act.values()))
        self._checked = np.ones(len(lay.act_q), bool)
        self._checked[self._finger_rows] = False
        robot = world.robot
        self._robot_bodies = {int(b) for b in plant.GetBodyIndices(robot)}
        self._gripper_bodies = {
            s: {int(plant.GetBodyByName(n, robot).index())
                for n in (f"{s}_gripper_palm_link", f"{s}_gripper_l_finger_link", f"{s}_gripper_r_finger_link")}
            for s in SIDES}
        owner_of_instance = {inst: name for name, inst in world.models.object_instances.items()}
        self._owner = {}
        for i in range(plant.num_bodies()):
            body = plant.get_body(BodyIndex(i))
            inst = body.model_instance()
            self._owner[i] = (f"pr2/{body.name()}" if i in self._robot_bodies
                              else owner_of_instance.get(inst, f"scene/{plant.GetModelInstanceName(inst)}"))
        self._events: dict[tuple[str, str], list] = {}

    def rebind(self, world: SimulationWorld, plan: ExecutionPlan) -> None:
        """Watch ``plan`` running in ``world`` from now on (a re-plan's segment), keeping what was seen."""
        self.world, self.plan = world, plan

    def check(self, context, t: float, max_err: float) -> str:
        w = self.world
        lay = w.layout
        pc = w.plant_context(context)
        x = w.plant.GetPositionsAndVelocities(pc)
        if not np.all(np.isfinite(x)):
            return f"non-finite state at t = {t:.3f} s"
        q = w.plant.GetPositions(pc, w.robot)
        err = q[lay.act_q] - w.desired_actuated(context)
        err = np.where(lay.continuous, (err + np.pi) % (2 * np.pi) - np.pi, err)
        err = np.abs(err)
        self._err = np.maximum(self._err, err)
        worst = int(np.argmax(np.where(self._checked, err, 0.0)))
        if err[worst] > max_err:
            return f"tracking error {err[worst]:.3f} on {lay.act_names[worst]} at t = {t:.3f} s"
        self._contacts(pc, t)
        return ""

    def _allowed(self, robot_body: int, other: str, t: float) -> bool:
        for g in self.plan.grasps:
            if (g.object == other and robot_body in self._gripper_bodies[g.side]
                    and g.t_grasp - self.grace <= t <= g.t_release + self.grace):
                return True
        return False

    def _contacts(self, pc, t: float) -> None:
        plant = self.world.plant
        results = plant.get_contact_results_output_port().Eval(pc)
        pairs = []
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            pairs.append((int(info.bodyA_index()), int(info.bodyB_index()), np.linalg.norm(info.contact_force())))
        if results.num_hydroelastic_contacts():
            inspector = self.world.scene_graph.model_inspector()
            for i in range(results.num_hydroelastic_contacts()):
                info = results.hydroelastic_contact_info(i)
                s = info.contact_surface()
                a, b = (int(plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index()) for g in (s.id_M(), s.id_N()))
                pairs.append((a, b, np.linalg.norm(info.F_Ac_W().translational())))
        held = {g.object for g in self.plan.grasps
                if g.t_grasp + self.held_grace < t < g.t_release - self.held_grace}
        for a, b, force in pairs:
            ra, rb = a in self._robot_bodies, b in self._robot_bodies
            if ra and rb:
                continue  # robot self-contact
            if not (ra or rb):  # between objects and scenery: unplanned only for what the robot holds
                name_a, name_b = self._owner[a], self._owner[b]
                if name_a == name_b or not ({name_a, name_b} & held):
                    continue
                obj, other_name = (name_a, name_b) if name_a in held else (name_b, name_a)
                key = (f"{obj} (held)", other_name)
            else:
                robot_body, other = (a, b) if ra else (b, a)
                other_name = self._owner[other]
                if self._allowed(robot_body, other_name, t):
                    continue
                key = (self._owner[robot_body], other_name)
            ev = self._events.setdefault(key, [t, t, 0.0, 0])
            ev[1] = t
            ev[2] = max(ev[2], float(force))
            ev[3] += 1

    def contact_events(self) -> tuple[ContactEvent, ...]:
        return tuple(ContactEvent(k[0], k[1], v[0], v[1], v[2], v[3]) for k, v in sorted(self._events.items()))

    def tracking_max(self) -> dict[str, float]:
        return {n: float(e) for n, e in zip(self.world.layout.act_names, self._err, strict=True)}

