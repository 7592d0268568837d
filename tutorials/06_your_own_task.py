# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 6. Your own task, end to end
#
# A new task needs three things: a **scenario** file (the scene, a start state, sampling ranges), some
# **demonstrations** of it, and nothing else -- the intention and the actions are learned. Here we
#
# 1. write a new scenario as YAML: *put the small box next to the box* (models from
#    `package://tai_drake/models/objects/`),
# 2. record demonstrations with the simulated teacher (`teacher.generate_set`) -- it needs the scenario's
#    `success` and `teacher` sections; a real task would not,
# 3. convert *your own* tracked poses (plain arrays, as a tracker would give them) into the demonstration
#    format (`Demonstration` + `write_demonstration`),
# 4. learn (`pipeline.learn_or_load`), plan and execute from a new start state (`improvise.improvise`), and
#    save the replay.
#
# Budgets are small: three teacher demonstrations plus one "tracked" one, a short search.

# %%
import os
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

import tai_drake as tai
from tai_drake.demos.format import Demonstration, load_demonstration, write_demonstration
from tai_drake.demos.segmentation import segment_demonstration
from tai_drake.demos.teacher import generate_demonstration, generate_set
from tai_drake.demos.viewing import plot_demonstration
from tai_drake.poses import matrices_from_pq, quat_wxyz_from_matrices
from tai_drake.scenario import load_scenario
from tai_drake.world.planning_world import PlanningWorld

T0 = time.perf_counter()
OUT = Path(os.environ.get("TAI_DRAKE_TUTORIAL_OUT", "out/tutorials"))
TASK_DIR = OUT / "06_small_box_beside"
TASK_DIR.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## 1. The scenario file
# Same conventions as `scenarios/task1_box_lid.yaml`: the PR2 and the floor come in as Drake model
# directives, the task objects as `objects` (the table is fixed furniture). Poses are `xyz` in metres and
# `rpy` in degrees; object frames sit at the centre of their bottom face, so resting on the table is z = 0.72.
# `demonstrations.task` is a glob relative to the scenario file.

# %%
SCENARIO_YAML = textwrap.dedent("""\
    name: tutorial_small_box_beside
    description: Put the small box next to the box, on the robot's right of it.
    directives:
    - add_model: {name: pr2, file: package://tai_drake/models/pr2/pr2.urdf}
    - add_weld: {parent: world, child: pr2::base_origin}
    - add_model: {name: floor, file: package://tai_drake/models/objects/floor.sdf}
    - add_weld: {parent: world, child: floor::floor}
    objects:
    - {name: table, model: package://tai_drake/models/objects/table.sdf, fixed: true}
    - {name: box, model: package://tai_drake/models/objects/box.sdf}
    - {name: small_box, model: package://tai_drake/models/objects/small_box.sdf}
    initial_state:
      robot: {base: [0.0, 0.0, 0.0], torso: 0.2}
      objects:
        table: {xyz: [0.85, 0.0, 0.0], rpy: [0, 0, 0]}
        box: {xyz: [0.72, 0.12, 0.72], rpy: [0, 0, 0]}
        small_box: {xyz: [0.68, -0.40, 0.72], rpy: [0, 0, 10]}
    sampling:
      robot: {x: [-0.1, 0.05], y: [-0.1, 0.1], yaw_deg: [-10, 10]}
      objects:
        box: {x: [0.68, 0.78], y: [0.06, 0.18], yaw_deg: [-20, 20]}
        small_box: {x: [0.62, 0.76], y: [-0.46, -0.36], yaw_deg: [-30, 30]}
    demonstrations:
      task: [demos/*.json]
    success:  # the teacher's true intention: only the simulated teacher and evaluation read it
    - {kind: beside, object: small_box, reference: box, min_distance: 0.15, max_distance: 0.35}
    - {kind: resting_on, object: small_box, reference: table}
    teacher:  # how the simulated teacher moves things; never read by the learner
      actions:
      - object: small_box
        reference: box
        grasp: top
        modes:
        - {xyz: [0.0, -0.22, 0.0], rpy: [0, 0, 0]}
        jitter_xyz: [0.02, 0.02, 0.0]
        jitter_yaw_deg: 10
    planner: {iterations: 60, retrieve_attempts: 4, retrieve_attempts_max: 8, seed: 0, action_cost: 0.02, goal_samples: 20, arm: r, max_depth: 2}
    """)
scenario_file = TASK_DIR / "small_box_beside.yaml"
scenario_file.write_text(SCENARIO_YAML)
scenario = load_scenario(scenario_file)  # validated: a broken file stops with the file and the field
world = PlanningWorld(scenario)
print(f"{scenario.name}: {len(scenario.objects)} objects, movable {scenario.movable_objects}")

# %% [markdown]
# ## 2. Demonstrations from the simulated teacher
# File `i` is drawn from `default_rng([seed, 0, i])`: rerunning writes the same bytes, so the learned
# model is found in the cache the second time. (Same as `python -m tai_drake.demos generate`.)

# %%
demo_dir = TASK_DIR / "demos"
files = generate_set(scenario, demo_dir, count=3, seed=0, world=world)
print("wrote", [f.name for f in files], "(ground truth in demos/truth/)")

# %% [markdown]
# ## 3. Your own tracked poses -> a demonstration file
# Suppose your tracker gives, per stream (each object, the hand, the torso), an `(F, 7)` array of
# `[x, y, z, qw, qx, qy, qz]` in metres, world frame, with NaN rows where it lost the target, plus the
# frame times. Here a fourth teacher recording stands in for that tracker output; the conversion is what
# you would write for yours. Hand frame: palm centre, +z out of the palm, +x along the fingers; torso
# frame: chest height, upright, +x facing.

# %%
rec = generate_demonstration(scenario, np.random.default_rng(1000), world=world).demonstration


def as_tracker_arrays(T: np.ndarray, lost: np.ndarray) -> np.ndarray:
    rows = np.column_stack([T[:, :3, 3], quat_wxyz_from_matrices(T[:, :3, :3])])
    rows[lost] = np.nan
    return rows


rng = np.random.default_rng(5)
times = rec.times.copy()
raw = {**rec.objects, "hand": rec.hand, "torso": rec.torso}  # (F, 4, 4) each
tracked = {name: as_tracker_arrays(T, rng.random(len(times)) < 0.005) for name, T in raw.items()}


def demonstration_from_arrays(task: str, times: np.ndarray, streams: dict[str, np.ndarray],
                              models: dict[str, str], source: str):
    """(F, 7) pose rows (NaN = not tracked) per stream -> a Demonstration and the dropped-frame masks."""
    poses, dropped = {}, {}
    for name, rows in streams.items():
        rows = np.asarray(rows, float)
        lost = np.isnan(rows).any(axis=1)
        filled = np.where(lost[:, None], [0, 0, 0, 1, 0, 0, 0], rows)  # placeholders; written as null
        poses[name], dropped[name] = matrices_from_pq(filled[:, :3], filled[:, 3:]), lost
    objects = tuple(n for n in streams if n not in ("hand", "torso"))
    demo = Demonstration(task, objects, models, np.asarray(times, float), {n: poses[n] for n in objects},
                         poses["hand"], poses["torso"], None,
                         {"source": source, "frame_rate": float(round(1.0 / np.median(np.diff(times)), 3))})
    return demo, dropped


models = {o.name: o.model for o in scenario.objects}
own, dropped = demonstration_from_arrays(scenario.name, times, tracked, models, "my tracker, take 1")
own_file = demo_dir / "tracked_000.json"
write_demonstration(own_file, own, dropped)
loaded, report = load_demonstration(own_file)  # strict: file, frame and field in every error message
print(report.summary())
seg = segment_demonstration(loaded)
print("segmented:", [(a.object, round(a.grasp, 2), round(a.release, 2)) for a in seg.actions])
png = plot_demonstration(loaded, seg, OUT / "06_tracked_demo.png")
print(f"wrote {png}")
if "ipykernel" in sys.modules:  # in Jupyter, show the figure inline too
    from IPython.display import Image, display

    display(Image(filename=str(png)))

# %% [markdown]
# ## 4. Learn, plan, execute -- with the Python API
# `tai.load_task` loads the scenario, builds its Drake world and calls `learning.pipeline.learn_or_load`:
# it segments every file matching `demonstrations.task`, fits Psi and the templates, adapts every
# demonstrated action to the PR2 and fits its motion models (this is the slow part: some seconds per
# demonstration), then caches the result keyed by the files' content.

# %%
task = tai.load_task(scenario_file)
learned = task.learned
print(f"model {'loaded from the cache' if task.model_cached else 'learned'} in {task.timings['learn_s']:.1f} s: "
      f"actions {learned.task.actions}, skills {list(learned.skills)}")
psi = learned.task.intention
for rel in sorted(psi.relations_, key=lambda r: -psi.weights_[r])[:3]:
    print(f"  relation {rel[0]} | {rel[1]}: weight {psi.weights_[rel]:.2f}")

# %% [markdown]
# New start states come from the scenario's `sampling` ranges (`task.start_state(trial=i)`, as the
# evaluation draws them). We try up to three of them and execute the first plan found (a small search
# budget each; a start whose every goal fails its checks ends quickly). Every random choice is seeded:
# the start state by `(seed, trial)`, the search by `seed`.

# %%
for index in range(3):
    episode = task.improvise(seed=index, start=task.start_state(trial=index, seed=0))
    plan = episode.plan
    print(f"start state {index}: plan of {len(plan.steps)} steps, Psi {plan.psi_start:.3f} -> {plan.psi_final:.3f} "
          f"({'complete' if plan.complete else 'partial' if plan.partial else 'no improvement'}), "
          f"search {episode.timings['plan_s']:.1f} s")
    if plan.steps:
        break
    reasons: dict[str, int] = {}
    for p in episode.outcome.search.tree.pruned():
        key = f"{p.stage}: {p.reason.split(' (')[0]}"
        reasons[key] = reasons.get(key, 0) + 1
    print(f"  no plan ({episode.outcome.search.stats.iterations} iterations); pruned: {reasons or 'nothing'}")
for i, s in enumerate(plan.steps, 1):
    print(f"  {i}. move {s.action} relative to {s.template} to {np.round(s.goal_pose.translation(), 3)}")

# %% [markdown]
# Execute it in Drake's simulator and save the replay. Without a plan (or should the simulation fail) the
# replay shows the plan kinematically: the start state when the plan is empty. `episode.meshcat.web_url()`
# is the live view of the same scene.

# %%
try:
    execution = episode.simulate()  # None when the plan has no steps
    if execution is not None:
        print(execution.summary())
except (RuntimeError, ValueError) as e:  # report a simulator failure, replay the plan kinematically
    print(f"execution in the simulator failed: {e}; saving the kinematic replay of the plan instead")
print(episode.summary())
html = episode.save_replay(OUT / "06_replay.html")
print(f"wrote {html} ({html.stat().st_size / 1024:.0f} kB)")
print(f"tutorial 06 done in {time.perf_counter() - T0:.1f} s")
