# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 3. Action models: from a human demonstration to a PR2 trajectory
#
# A human's hand and torso path cannot be replayed on a PR2 (other reach, other hand, a base that drives
# instead of walks). For every demonstrated action tai_drake
#
# 1. **adapts** the demonstration to the robot (`learning.adaptation.adapt_action`, the paper's graph
#    optimisation): per node a gripper position and a base pose that follow the human as closely as the
#    robot's reach, base speed and grasp allow, checked node by node with IK and collision queries on the
#    real PR2 model; the robot grasp is chosen among `learning.grasps.grasp_candidates`;
# 2. **fits motion models** to the adapted demonstrations (`learning.motion.ActionMotionModel`): per phase
#    (reach, manipulate, release) a task-parameterised GMM over time, gripper and base in the frames of the
#    object's start and goal pose;
# 3. **generates** a new trajectory for new object poses by Gaussian mixture regression in each frame,
#    fused by a product of Gaussians and followed by an attractor.
#
# We do this for the lid of Task 1 and show the result in Meshcat (saved as a self-contained HTML page).

# %%
import os
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, Rgba, Role
from pydrake.math import RigidTransform, RotationMatrix

import tai_drake
from tai_drake.demos.format import load_demonstration
from tai_drake.demos.segmentation import segment_demonstration
from tai_drake.learning.adaptation import adapt_action
from tai_drake.learning.grasps import grasp_candidates
from tai_drake.learning.learned import ActionSkill, LearnedTask, base_in_object, base_in_world
from tai_drake.learning.motion import ActionMotionModel
from tai_drake.learning.task_model import TaskModel
from tai_drake.planning.plan import PlanStep
from tai_drake.scenario import load_scenario
from tai_drake.state import BasePose
from tai_drake.visualization.plan_drawing import PHASE_RGBA, mixture_centres
from tai_drake.visualization.replay import draw_ghost, draw_path, draw_spheres, object_shapes, write_html
from tai_drake.world.kinematics import Kinematics
from tai_drake.world.planning_world import PlanningWorld
from tai_drake.world.simulation_world import build_simulation

T0 = time.perf_counter()
OUT = Path(os.environ.get("TAI_DRAKE_TUTORIAL_OUT", "out/tutorials"))
OUT.mkdir(parents=True, exist_ok=True)
SCENARIOS = Path(tai_drake.__file__).resolve().parents[1] / "scenarios"
OBJECT = "lid"
N_ADAPT = 3  # the learner uses all of them; three are enough to see what happens

# %% [markdown]
# ## The demonstrated lid actions

# %%
scenario = load_scenario(SCENARIOS / "task1_box_lid.yaml")
world = PlanningWorld(scenario)
segmented = [segment_demonstration(load_demonstration(f)[0]) for f in scenario.demonstration_files("task")]
actions = [a for s in segmented for a in s.actions if a.object == OBJECT]
print(f"{len(actions)} demonstrations of moving the {OBJECT}; we adapt {N_ADAPT} of them to keep this quick")
actions = actions[:N_ADAPT]

# %% [markdown]
# ## Adapt them to the PR2
# The first demonstration picks the robot grasp among the candidates nearest the human's grasp; the others
# reuse it (one motion model needs one grasp), as `learning.pipeline.learn_task` does.

# %%
candidates = grasp_candidates(world, OBJECT)
print(f"{len(candidates)} grasp candidates for the {OBJECT}")
adapted, chosen = [], None
for i, a in enumerate(actions):
    res = adapt_action(world, a, candidates=candidates if chosen is None else [chosen])
    if chosen is None:
        chosen = min(candidates, key=lambda c: float(np.abs(c.matrix() - res.X_OG).max()))
    adapted.append(res)
    failed = [r for r in res.node_reports if not r.feasible]
    print(f"  demo {i}: {res.feasible_share:.0%} of {len(res.node_reports)} nodes feasible after {res.rounds} "
          f"tightening rounds, torso {res.torso:.2f} m, {res.solve_time:.1f} s"
          + (f"; first failure: {failed[0].phase} node {failed[0].index}: {failed[0].reason}" if failed else ""))
X_OG = adapted[0].X_OG
print("robot grasp X_OG (tool frame in the lid frame):\n", np.round(X_OG, 3))

# %% [markdown]
# ## Fit the motion models
# Object start and goal poses are the task parameters (the frames each phase's GMM is expressed in).

# %%
starts = np.stack([a.state_before.pose(OBJECT).GetAsMatrix4() for a in actions])
goals = np.stack([a.state_after.pose(OBJECT).GetAsMatrix4() for a in actions])
motion = ActionMotionModel().fit([r.phases for r in adapted], starts, goals, X_OG, rng=np.random.default_rng(0))
for phase, m in motion.phases.items():
    print(f"  {phase:10s}: {len(m.frame_models_)} frames x {m.frame_models_[0].mixture.n_components} Gaussians")
approach = np.mean([base_in_object(r.phases["reach"].base[0], s) for r, s in zip(adapted, starts, strict=True)],
                   axis=0)
torso = float(np.median([r.torso for r in adapted]))
skill = ActionSkill(OBJECT, motion, approach, float(np.mean([r.feasible_share for r in adapted])), len(actions),
                    torso)

# %% [markdown]
# ## Generate a trajectory for a new situation
# Move the box (with the lid on it) 12 cm to the right and turn it by 20 degrees; take the most likely goal
# the task model proposes for "lid relative to box"; start the robot where the skill says it starts
# (its base pose relative to the object, averaged over the demonstrations).

# %%
task = TaskModel().fit([s.final_state for s in segmented], [a for s in segmented for a in s.actions],
                       initial_states=[s.initial_state for s in segmented], rng=np.random.default_rng(0))
init = scenario.initial()
X_box = RigidTransform(RotationMatrix.MakeZRotation(np.radians(20)), [0.70, -0.04, 0.72])
X_lid = X_box @ (init.pose("box").inverse() @ init.pose("lid"))
state = init.with_object("box", X_box).with_object("lid", X_lid)
template = next(t for t in task.templates(OBJECT) if t.reference == "box")
goal = max(task.sample_goals(state, OBJECT, template, 30, rng=np.random.default_rng(2)), key=lambda g: g.probability)
print(f"goal: lid at {np.round(goal.pose.translation(), 3)} (p = {goal.probability:.2f}); "
      f"Psi {task.score(state):.3f} -> {task.score(goal.state):.3f}")

O_s, O_g = X_lid.GetAsMatrix4(), goal.pose.GetAsMatrix4()
base0 = base_in_world(approach, O_s)
q0 = world.robot_q(BasePose(*base0), torso)
g0 = world.tool_pose(q=q0).GetAsMatrix4()
traj = motion.generate_action(O_s, O_g, g0, base0)
for phase, p in traj.items():
    print(f"  {phase:10s}: {len(p)} waypoints, {p.duration:.1f} s, base moves "
          f"{np.linalg.norm(p.base[-1, :2] - p.base[0, :2]):.2f} m")
err_grasp = np.linalg.norm(traj["reach"].gripper[-1, :3, 3] - (O_s @ X_OG)[:3, 3])
err_place = np.linalg.norm(traj["manipulate"].gripper[-1, :3, 3] - (O_g @ X_OG)[:3, 3])
print(f"reach ends {err_grasp * 1000:.1f} mm from the grasp, manipulation ends {err_place * 1000:.1f} mm "
      "from the place pose")

# %% [markdown]
# ## Is the reach feasible on the real robot?
# Track the generated reach with IK on the PR2 model (base along the generated base path, joint limits,
# collisions with the scene), as the planner does when it realises a plan step (we check every 4th waypoint).
# The planner first retracts the arm; here the reach starts from the nominal arm posture.

# %%
world.set_state(state)
reach = traj["reach"]
idx = np.unique(np.append(np.arange(0, len(reach), 4), len(reach) - 1))
kin = Kinematics(world)
tracked = kin.track([RigidTransform(reach.gripper[i]) for i in idx], [BasePose(*reach.base[i]) for i in idx],
                    torso, q0, ignore_collisions_with=[OBJECT])
bad = tracked.first_failure
print(f"reach: {int(tracked.feasible.sum())}/{len(idx)} checked waypoints feasible"
      + (f"; first failure at waypoint {idx[bad]}: {tracked.reasons[bad]}" if bad >= 0 else ""))

# %% [markdown]
# ## Show it in Meshcat
# The scene in the new state with the robot at the end of the tracked reach, the generated gripper path per
# phase (yellow reach, red manipulate, green release), the base path (blue), the GMM centres of each phase
# re-anchored to the new frames (spheres), the goal as a ghost, and the adapted demonstrations (grey).
# `write_html` saves Meshcat's StaticHtml: open it in any browser, no server needed.

# %%
meshcat = Meshcat()
sim = build_simulation(scenario, state, (), meshcat=meshcat)
q_show = tracked.q[bad - 1] if bad > 0 else tracked.q[-1] if bad < 0 else q0
context = sim.new_context(q_show, state)
sim.visualizer.ForcedPublish(sim.visualizer.GetMyContextFromRoot(context))
for phase, p in traj.items():
    draw_path(meshcat, f"/action/{phase}", p.gripper[:, :3, 3].T, PHASE_RGBA[phase], 5.0)
base_path = np.vstack([p.base for p in traj.values()])
draw_path(meshcat, "/action/base", np.column_stack([base_path[:, :2], np.full(len(base_path), 0.02)]).T,
          Rgba(0.1, 0.45, 0.95, 1.0), 5.0)
step = PlanStep(OBJECT, "box", goal.pose, state, goal.state)
for phase, c in mixture_centres(LearnedTask(task, {OBJECT: skill}), step).items():
    draw_spheres(meshcat, f"/action/gmm_{phase}", c, 0.012, PHASE_RGBA[phase])
draw_ghost(meshcat, "/action/goal", object_shapes(world, OBJECT, Role.kProximity), goal.pose)
for i, r in enumerate(adapted):
    g = np.vstack([r.phases[p].gripper[:, :3, 3] for p in ("reach", "manipulate", "release")])
    draw_path(meshcat, f"/adapted_demos/{i}", g.T, Rgba(0.5, 0.5, 0.5, 0.8), 2.0)
html = write_html(meshcat, OUT / "03_action_model.html")
print(f"wrote {html} ({html.stat().st_size / 1024:.0f} kB)")
print(f"tutorial 03 done in {time.perf_counter() - T0:.1f} s")
