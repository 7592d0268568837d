# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 5. Executing a plan in Drake's simulator, and the HTML replay
#
# A plan is only a promise: the planner checked kinematics and collisions, not physics. Execution
# (`tai_drake.execution`) turns the plan's step motions into one joint trajectory with grasp events
# (`plan_conversion.execution_plan_from`) and runs it in a discrete SAP `MultibodyPlant`: PD-controlled
# joints with gravity counterbalance, a weld constraint switched on at each grasp and off at each release.
# The outcome is read from the simulated plant only: final object poses against the plan, unplanned robot
# contacts, objects knocked over, tracking errors.
#
# `visualization.replay.record_execution` records the run into Meshcat; `write_replay` saves it as one
# self-contained HTML page with the animation (play it with the controls at the top right).
#
# We execute the plan of tutorial 4 (`04_plan.json` in the output directory) if it is there; otherwise we
# plan the same problem here. If the best feasible plan is empty, we say so and save a replay of the
# start state instead (the robot holding still for a second in the simulator). Should the simulation itself
# fail, the error is printed and the plan is replayed kinematically (`plan_drawing.kinematic_playback`).

# %%
import os
import time
from pathlib import Path

from pydrake.geometry import Meshcat

import tai_drake as tai
from tai_drake.execution.plan_conversion import execution_plan_from
from tai_drake.execution.trajectory import ExecutionPlan, JointTrajectory
from tai_drake.planning.motion_plan import StepMotion
from tai_drake.planning.plan import Plan
from tai_drake.success import check_success
from tai_drake.visualization.plan_drawing import draw_plan, kinematic_playback, write_replay
from tai_drake.visualization.replay import html_has_animation, record_execution

T0 = time.perf_counter()
OUT = Path(os.environ.get("TAI_DRAKE_TUTORIAL_OUT", "out/tutorials"))
OUT.mkdir(parents=True, exist_ok=True)
SCENARIOS = Path(tai.__file__).resolve().parents[1] / "scenarios"
ITERATIONS = 60

# %% [markdown]
# ## The plan
# Saved plans keep each step's motion as a plain dict; `StepMotion.from_dict` turns it back.

# %%
task = tai.load_task(SCENARIOS / "task1_box_lid.yaml")  # scenario, Drake world, learned models (cached)
scenario, world, learned = task.scenario, task.world, task.learned
start = task.start_state(trial=3)  # tutorial 4's start state
plan_file = OUT / "04_plan.json"
if plan_file.is_file():
    plan = Plan.load(plan_file, payload_loader=StepMotion.from_dict)
    print(f"loaded {plan_file}: {len(plan.steps)} steps")
else:
    episode = task.improvise(seed=1, start=start, iterations=ITERATIONS)
    plan = episode.plan
    print(f"planned here: {len(plan.steps)} steps ({episode.timings['plan_s']:.1f} s)")
if plan.steps:
    start = plan.steps[0].state_before
for i, s in enumerate(plan.steps, 1):
    print(f"  {i}. move {s.action} relative to {s.template} ({s.payload.duration:.1f} s of motion)")

# %% [markdown]
# ## Execute it (or show the start state)

# %%
meshcat = Meshcat()
meshcat.SetCameraPose([1.9, -1.9, 1.7], [0.55, 0.0, 0.75])
t = time.perf_counter()
if plan.steps:
    exec_plan = execution_plan_from(plan, world)
    print(f"execution plan: {exec_plan.trajectory.duration:.1f} s, grasps "
          + ", ".join(f"{g.object} [{g.t_grasp:.1f}, {g.t_release:.1f}] s" for g in exec_plan.grasps))
    try:
        result = record_execution(scenario, exec_plan, meshcat, overlays=True)
        print(result.summary())
        final = result.final_state
        print(f"Psi: start {learned.task.score(start):.3f}, planned final {plan.psi_final:.3f}, "
              f"simulated final {learned.task.score(final):.3f}")
        print("success relations of the simulated final state:", check_success(scenario, final, start, world=world))
    except (RuntimeError, ValueError) as e:  # report a simulator failure, replay the plan kinematically
        print(f"execution in the simulator failed: {e}; saving the kinematic replay of the plan instead")
        kinematic_playback(scenario, plan, meshcat)
    draw_plan(meshcat, world, plan, learned)
else:
    print("no plan was found (the best feasible plan is empty): saving a replay of the start state instead")
    q0 = world.robot_q(start.base, start.torso)
    hold = ExecutionPlan(JointTrajectory([0.0, 1.0], [q0, q0]), (), start, start)
    result = record_execution(scenario, hold, meshcat)
    print(result.summary().splitlines()[0])
print(f"simulation took {time.perf_counter() - t:.1f} s")

# %% [markdown]
# ## Save the replay

# %%
html = write_replay(meshcat, OUT / "05_replay.html")  # compacted animation, legend, controls open
print(f"wrote {html} ({html.stat().st_size / 1024:.0f} kB, animation: {html_has_animation(html.read_text())})")
print(f"tutorial 05 done in {time.perf_counter() - T0:.1f} s")

# %% [markdown]
# ## The same in three lines of the Python API
# `Task.execute_plan` loads and checks a saved plan, executes it from its first step's start state and
# measures the result as above; `Episode.save_replay` draws the plan over the recording and writes the page:
#
#     episode = task.execute_plan(OUT / "04_plan.json")   # simulates (simulate=False: plan only)
#     print(episode.summary())                            # what python -m tai_drake.run prints
#     episode.save_replay(OUT / "05_replay_api.html")
