# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 1. Demonstrations: record, write, load, segment, plot
#
# Everything tai_drake learns comes from *demonstrations*: per frame, the 6-DoF poses of every task object,
# of the teacher's hand and of the teacher's torso, as a markerless tracker would record them. Here we
#
# 1. let the **simulated teacher** (`tai_drake.demos.teacher`) demonstrate Task 1 of the paper (take the lid
#    off the box, put it beside the box, put the small box into the box),
# 2. **write** it in the versioned file format and **load** it back (`tai_drake.demos.format`): loading
#    validates every frame and interpolates short tracking dropouts,
# 3. **segment** it into actions and their reach / manipulate / release phases
#    (`tai_drake.demos.segmentation`), without labels, and compare with the generator's ground truth,
# 4. **plot** it (`tai_drake.demos.viewing.plot_demonstration`).
#
# Outputs go to `$TAI_DRAKE_TUTORIAL_OUT` (default `out/tutorials`).

# %%
import os
import sys
import time
from pathlib import Path

import numpy as np

import tai_drake
from tai_drake.demos.format import load_demonstration, write_demonstration
from tai_drake.demos.segmentation import segment_demonstration
from tai_drake.demos.teacher import generate_demonstration
from tai_drake.demos.viewing import plot_demonstration
from tai_drake.scenario import load_scenario
from tai_drake.world.planning_world import PlanningWorld

T0 = time.perf_counter()
OUT = Path(os.environ.get("TAI_DRAKE_TUTORIAL_OUT", "out/tutorials"))
OUT.mkdir(parents=True, exist_ok=True)
SCENARIOS = Path(tai_drake.__file__).resolve().parents[1] / "scenarios"

# %% [markdown]
# ## The scenario and its Drake world
# A scenario file describes the scene (Drake model directives + task objects), the start state, the
# sampling ranges for new start states and -- for the simulated teacher only -- the true intention.
# The teacher uses the planning world to reject colliding or unsupported goal poses.

# %%
scenario = load_scenario(SCENARIOS / "task1_box_lid.yaml")
world = PlanningWorld(scenario)
print(f"{scenario.name}: {scenario.description.strip()}")
print("objects:", ", ".join(f"{o.name}{' (fixed)' if o.fixed else ''}" for o in scenario.objects))
print("teacher actions:", [(a.object, a.reference, len(a.modes)) for a in scenario.teacher.actions])

# %% [markdown]
# ## Record one demonstration with the simulated teacher
# Every random choice (start state, goal mode, human motion, tracker noise) comes from the generator we pass.

# %%
gen = generate_demonstration(scenario, np.random.default_rng(7), world=world, kind="task",
                             source="tutorial 01, seed 7")
demo = gen.demonstration
lost = {k: int(v.sum()) for k, v in gen.dropped.items() if v.any()}
print(f"{demo.num_frames} frames over {demo.duration:.1f} s at {demo.meta['frame_rate']} Hz; "
      f"frames lost by the 'tracker': {lost}")

# %% [markdown]
# ## Write it, load it back
# Dropped frames are written as `null`; loading interpolates runs of at most 5 and reports them.

# %%
demo_file = OUT / "01_demonstration.json"
write_demonstration(demo_file, demo, gen.dropped)
loaded, report = load_demonstration(demo_file)
print(report.summary())
print(f"{demo_file.stat().st_size / 1024:.0f} kB; objects {loaded.object_names}; "
      f"max position change from rounding + repair: "
      f"{max(np.abs(loaded.objects[n][:, :3, 3] - demo.objects[n][:, :3, 3]).max() for n in demo.object_names):.4f} m")

# %% [markdown]
# ## Segment it
# An action on object o is an interval where o moves *together with* the hand; the reach starts with the
# hand's motion toward o, the release phase ends when the hand has retreated. The generator's ground
# truth (never seen by the segmenter) tells us how well that worked.

# %%
seg = segment_demonstration(loaded)
print("segmented                         ground truth")
for a, t in zip(seg.actions, gen.truth, strict=False):
    print(f"  {a.object:10s} grasp {a.grasp:5.2f} s  release {a.release:5.2f} s"
          f"    {t.object:10s} grasp {t.grasp:5.2f} s  release {t.release:5.2f} s")
if len(seg.actions) != len(gen.truth):
    print(f"  (found {len(seg.actions)} actions, the teacher did {len(gen.truth)})")
for a in seg.actions:
    moved = np.linalg.norm(a.state_after.pose(a.object).translation() - a.state_before.pose(a.object).translation())
    print(f"  {a.object}: moved {moved:.2f} m; phases "
          + ", ".join(f"{p} {len(d.times)} frames" for p, d in a.phases.items()))

# %% [markdown]
# ## Plot it
# Object and hand speeds, the hand-object distances with the phases shaded, and a top view.

# %%
png = plot_demonstration(loaded, seg, OUT / "01_demonstration.png")
print(f"wrote {png} ({png.stat().st_size / 1024:.0f} kB)")
if "ipykernel" in sys.modules:  # in Jupyter, show the figure inline too
    from IPython.display import Image, display

    display(Image(filename=str(png)))
print(f"tutorial 01 done in {time.perf_counter() - T0:.1f} s")
