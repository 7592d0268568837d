# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 7. Closing the loop: a person moves the small box, the robot improvises again
#
# Tutorial 5 executed a plan open loop: the robot follows it whatever happens. Here a person pushes the small
# box 12 cm across the table just as the robot sets off toward it. Open loop, the robot reaches for where the
# box was. Closed loop (`tai_drake.execution.closed_loop`), the robot
#
# * **watches** the simulated plant through the same tracker noise the simulated teacher's demonstrations
#   have (`monitoring.Observer`), after each step and every 0.1 s during one, and compares what it sees with
#   what the plan expects (`ExecutionMonitor`: an object moved, a grasp lost, a place missed, beyond 3 cm or
#   8 deg);
# * **stops the step safely** (`recovery`: finish a place that is nearly done, undo a carry, or hold);
# * **plans again from the observed state** with the same learned models: first by *repairing* the old
#   plan's remaining steps (each goal kept in its template's frame, so "the small box into the box" still
#   means the box wherever it now is; a door's goal stays an angle about its hinge), else by the tree search
#   of tutorial 4; a state whose Psi already matches the demonstrations ends the episode.
#
# The ground-truth success relations, which the planner never sees, judge both runs. A run with random
# disturbances is `python -m tai_drake.run SCENARIO --disturb 1 --closed-loop`; the evaluation runs the same
# disturbed trials both ways (`python -m tai_drake.evaluate ... --disturb 1 --closed-loop` and `--open-loop`).

# %%
import math
import os
import sys
import time
from pathlib import Path

import matplotlib

if "ipykernel" not in sys.modules and "MPLBACKEND" not in os.environ:
    matplotlib.use("Agg")  # as a script: files only, never a window (Jupyter keeps its inline backend)

import matplotlib.pyplot as plt
from pydrake.geometry import Meshcat

import tai_drake as tai
from tai_drake.execution.closed_loop import execute_closed_loop
from tai_drake.execution.disturbances import Disturbance
from tai_drake.execution.monitoring import step_windows
from tai_drake.execution.plan_conversion import execution_plan_from
from tai_drake.execution.simulate import execute
from tai_drake.improvise import ScenarioReplanner
from tai_drake.success import check_success
from tai_drake.visualization.plan_drawing import write_replay
from tai_drake.visualization.replay import html_has_animation

T0 = time.perf_counter()
OUT = Path(os.environ.get("TAI_DRAKE_TUTORIAL_OUT", "out/tutorials"))
OUT.mkdir(parents=True, exist_ok=True)
SCENARIOS = Path(tai.__file__).resolve().parents[1] / "scenarios"
SEED = 0

# %% [markdown]
# ## The plan, and the push
# Task 1 from its start state: the lid onto the table, then the small box into the box. `step_windows` gives
# each step's times in the execution; the push comes 1 s into the small box's step, while the robot drives
# toward it. A `Disturbance` is data (kind, time, object, distance, direction, turn): the evaluation draws
# them from each trial's seed, here we choose one.

# %%
task = tai.load_task(SCENARIOS / "task1_box_lid.yaml")
scenario, world, learned = task.scenario, task.world, task.learned
plan = task.improvise(seed=SEED).plan
start = plan.steps[0].state_before
windows = step_windows(plan)
for i, (step, win) in enumerate(zip(plan.steps, windows, strict=True), 1):
    print(f"  {i}. move {step.action} relative to {step.template}: t = {win.t_start:.1f} .. {win.t_end:.1f} s")
push = Disturbance("displace", windows[1].t_start + 1.0, "small_box", distance=0.12, direction=math.pi / 2,
                   turn=math.radians(25.0))
print(f"the push: small_box 12 cm toward +y, turned 25 deg, at t = {push.time_s:.1f} s")

# %% [markdown]
# ## Open loop: the plan runs as if nothing happened

# %%
t = time.perf_counter()
open_loop = execute(scenario, execution_plan_from(plan, world), record=False, disturbances=[push],
                    planning_world=world)
open_relations = check_success(scenario, open_loop.final_state, start, world=world)
print(f"open loop (simulated in {time.perf_counter() - t:.0f} s): {open_loop.summary().splitlines()[0]}")
print("  success relations:", open_relations)

# %% [markdown]
# ## Closed loop: watch, stop, plan again
# `ScenarioReplanner` is the loop's planner: the scenario's problem from an observed state and the robot's
# joints, solved with the scenario's budgets (they count iterations, so the re-plan is the same on any
# machine) and a random stream of its own. Each `Replan` records what deviated, how the step was stopped,
# the state planned from, how the new plan was found (`repair` or `search`) and how long that took.

# %%
meshcat = Meshcat()
meshcat.SetCameraPose([1.9, -1.9, 1.7], [0.55, 0.0, 0.75])
t = time.perf_counter()
run = execute_closed_loop(scenario, world, plan, ScenarioReplanner(scenario, world, learned, SEED), seed=SEED,
                          disturbances=[push], meshcat=meshcat, status=lambda message: print(f"  [{message}]"))
closed_relations = check_success(scenario, run.execution.final_state, start, world=world)
print(f"closed loop (simulated and re-planned in {time.perf_counter() - t:.0f} s): {run.summary()}")
for r in run.replans:
    print(f"  at t = {r.t:.1f} s: {r.deviation.summary()}; {r.outcome}"
          + (f" by {r.method} in {r.planning_s:.1f} s: {', '.join(r.steps)}" if r.steps else ""))
print("  success relations:", closed_relations)

# %% [markdown]
# ## Where the small box went, and the robot's paths
# Top view of the small box's step: the first plan's base and gripper paths (grey), the re-plan's (orange),
# the small box where it started, where the push left it (where the open loop, grasping at the old place,
# left it too), and where the closed loop put it. The replay page shows the closed-loop run in 3-D: the
# push, the stop and the re-planned motion.

# %%
fig, ax = plt.subplots(figsize=(6.4, 6.4))
for p, colour, label in [(plan, "0.6", "first plan"), *[(q, "tab:orange", "re-plan") for q in run.plans[:1]]]:
    for step in p.steps:
        if step.action != "small_box":
            continue
        m = step.payload
        ax.plot(m.base_path[:, 0], m.base_path[:, 1], "--", color=colour, lw=1, label=f"{label}: base")
        ax.plot(m.gripper_path[:, 0], m.gripper_path[:, 1], "-", color=colour, lw=1.5, label=f"{label}: gripper")
(pushed,) = run.execution.disturbances
points = {"small box at the start": (start.pose("small_box"), "k", "o", 10),
          "open loop: ended": (open_loop.final_state.pose("small_box"), "tab:purple", "s", 14),
          "pushed to": (pushed.after, "tab:red", "x", 10),
          "closed loop: ended": (run.execution.final_state.pose("small_box"), "tab:green", "*", 14),
          "the box": (run.execution.final_state.pose("box"), "tab:blue", "+", 16)}
for label, (X, colour, marker, size) in points.items():
    p = X.translation()
    ax.plot(p[0], p[1], marker, color=colour, ms=size, mew=2, label=label)
ax.set_aspect("equal")
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
ax.set_title("Task 1, the small box pushed 12 cm: open loop vs closed loop")
ax.legend(loc="best", fontsize=7)
fig.tight_layout()
fig.savefig(OUT / "07_closed_loop.png", dpi=120)
print(f"wrote {OUT / '07_closed_loop.png'}")

# %% [markdown]
# ## Save the replay

# %%
html = write_replay(meshcat, OUT / "07_closed_loop.html")
print(f"wrote {html} ({html.stat().st_size / 1024:.0f} kB, animation: {html_has_animation(html.read_text())})")
print(f"open loop: {sum(open_relations.values())} of {len(open_relations)} success relations; "
      f"closed loop: {sum(closed_relations.values())} of {len(closed_relations)}")
print(f"tutorial 07 done in {time.perf_counter() - T0:.1f} s")
