# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 2. The task model: Psi, relation weights, templates and goals
#
# From the *final states* of the demonstrations tai_drake learns the intention likelihood (paper Sec. IV-A)
#
#     Psi(s) = eta * sum_{k != l} w_(k,l) * p(lT_k),        w = 1 / (eps_H + H)
#
# a kernel density per ordered object pair (k, l) over o_k's pose in o_l's frame, weighted by how
# *consistent* that relation was across demonstrations (low entropy H = high weight). From the segmented
# *actions* it learns, per action (= per manipulated object), one **template** per reference object: the
# demonstrated goal poses relative to that reference, from which the planner **samples goals** (Sec. IV-B1).
#
# Here we fit `TaskModel` on the five shipped Task 1 demonstrations and look inside it, then draw a
# relation's density like the paper's Fig. 3 (the lid relative to the box) and a map of Psi itself.

# %%
import os
import sys
import time
from pathlib import Path

import matplotlib

if "ipykernel" not in sys.modules and "MPLBACKEND" not in os.environ:
    matplotlib.use("Agg")  # as a script: files only, never a window (Jupyter keeps its inline backend)

import matplotlib.pyplot as plt
import numpy as np
from pydrake.math import RigidTransform

import tai_drake
from tai_drake.demos.format import load_demonstration
from tai_drake.demos.segmentation import segment_demonstration
from tai_drake.learning.task_model import TaskModel
from tai_drake.poses import relative
from tai_drake.scenario import load_scenario

T0 = time.perf_counter()
OUT = Path(os.environ.get("TAI_DRAKE_TUTORIAL_OUT", "out/tutorials"))
OUT.mkdir(parents=True, exist_ok=True)
SCENARIOS = Path(tai_drake.__file__).resolve().parents[1] / "scenarios"

# %% [markdown]
# ## Segment the demonstrations, fit the task model
# `TaskModel.fit` takes the final states (for Psi), the segmented actions (for the templates) and the
# initial states (to tell which objects moved: pairs of never-moved objects carry no information).

# %%
scenario = load_scenario(SCENARIOS / "task1_box_lid.yaml")
files = scenario.demonstration_files("task")
segmented = [segment_demonstration(load_demonstration(f)[0]) for f in files]
examples = [a for s in segmented for a in s.actions]
print(f"{len(files)} demonstrations, {len(examples)} actions: {[a.object for a in examples]}")
model = TaskModel().fit([s.final_state for s in segmented], examples,
                        initial_states=[s.initial_state for s in segmented], rng=np.random.default_rng(0))

# %% [markdown]
# ## Relations: entropy, weight, bandwidth
# The weights are the paper's: the most consistent relation dominates. Pairs where neither object moved
# in any demonstration (in Task 1 the table and the box) are excluded.

# %%
psi = model.intention
total = sum(psi.weights_.values())
print(f"{'relation (k in frame of l)':30s} {'H [nats]':>9s} {'weight':>8s} {'share':>6s} {'s_t [m]':>8s} {'s_r [deg]':>9s}")
for rel in sorted(psi.relations_, key=lambda r: -psi.weights_[r]):
    b = psi.bandwidths_[rel]
    print(f"{rel[0] + ' | ' + rel[1]:30s} {psi.entropies_[rel]:9.2f} {psi.weights_[rel]:8.2f} "
          f"{psi.weights_[rel] / total:6.1%} {b.translation:8.3f} {np.degrees(b.rotation):9.1f}")
print("excluded (never moved):", psi.excluded_ or "none")
print(f"Psi of the demonstrations' final states: {np.round(model.score_many([s.final_state for s in segmented]), 3)}")
print(f"Psi of their initial states:             {np.round(model.score_many([s.initial_state for s in segmented]), 3)}")

# %% [markdown]
# ## Actions, templates, goals
# One action per manipulated object plus the no-op. Sampling goals for "move the lid relative to the box"
# in the scenario's start state draws relative poses from the template's kernels, maps them through the
# box's current pose and clusters them: the lid left of the box or right of it.

# %%
state = scenario.initial()
print("actions:", model.actions)
for action in model.actions:
    if action == model.noop:
        continue
    print(f"  {action}: templates relative to {[t.reference for t in model.templates(action)]}")
lid_box = next(t for t in model.templates("lid") if t.reference == "box")
goals = model.sample_goals(state, "lid", lid_box, 60, rng=np.random.default_rng(1))
X_box = state.pose("box")
for g in goals:
    rel = X_box.inverse() @ g.pose
    print(f"  goal p={g.probability:.2f} ({g.n_members} samples): lid at "
          f"{np.round(rel.translation(), 3)} m in the box frame, Psi after = {model.score(g.state):.3f}")

# %% [markdown]
# ## A relation's density, like the paper's Fig. 3
# Left: the (lid | box) relation -- the lid's position in the box frame at the end of each demonstration
# (dots) and the position part of its kernel density (the rotation part is evaluated at each demonstration's
# own rotation), on a grid at the demonstrations' mean height. Right: Psi itself, moving only the lid over
# the table in the first demonstration's final state; crosses are the goals sampled above.

# %%
names = psi.names_
T = np.stack([s.final_state.matrices(names) for s in segmented])
k, ref = names.index("lid"), names.index("box")
rel = relative(T[:, ref], T[:, k])  # (N, 4, 4): lid in the box frame
p = rel[:, :3, 3]
s_t = psi.bandwidths_[("lid", "box")].translation
xs = np.linspace(-0.35, 0.35, 141)
ys = np.linspace(-0.55, 0.55, 221)
X, Y = np.meshgrid(xs, ys)
grid = np.stack([X.ravel(), Y.ravel(), np.full(X.size, p[:, 2].mean())], axis=1)
density = np.exp(-0.5 * ((grid[:, None, :] - p[None]) ** 2).sum(-1) / s_t**2).mean(axis=1).reshape(X.shape)

final0 = segmented[0].final_state
X_lid0 = final0.pose("lid")
wx = np.linspace(0.35, 1.25, 91)
wy = np.linspace(-0.6, 0.6, 121)
WX, WY = np.meshgrid(wx, wy)
states = [final0.with_object("lid", RigidTransform(X_lid0.rotation(), [x, y, X_lid0.translation()[2]]))
          for x, y in zip(WX.ravel(), WY.ravel(), strict=True)]
psi_map = model.score_many(states).reshape(WX.shape)

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 6), constrained_layout=True)
im = ax1.contourf(X, Y, density, levels=20, cmap="viridis")
ax1.plot(p[:, 0], p[:, 1], "o", color="w", mec="k", label="demonstrations")
ax1.plot(0, 0, "s", color="tab:red", ms=10, label="box origin")
ax1.set(xlabel="x in box frame [m]", ylabel="y in box frame [m]", aspect="equal",
        title=f"p(lid | box), position part (s_t = {s_t * 100:.1f} cm)")
ax1.legend(loc="lower left", fontsize=8)
fig.colorbar(im, ax=ax1, shrink=0.8)
im2 = ax2.contourf(WX, WY, psi_map, levels=20, cmap="magma")
for name in ("box", "small_box"):
    xy = final0.pose(name).translation()[:2]
    ax2.plot(*xy, "s", ms=9, label=name)
gxy = np.array([g.pose.translation()[:2] for g in goals]) if goals else np.zeros((0, 2))
X_box0 = final0.pose("box")
# goals were sampled in the start state; map them into this state's box frame to overlay them
gxy = np.array([(X_box0 @ X_box.inverse() @ g.pose).translation()[:2] for g in goals]) if goals else gxy
ax2.plot(gxy[:, 0], gxy[:, 1], "x", color="c", ms=9, mew=2, label="sampled goals")
ax2.set(xlabel="world x [m]", ylabel="world y [m]", aspect="equal", title="Psi(s) moving only the lid")
ax2.legend(loc="lower left", fontsize=8)
fig.colorbar(im2, ax=ax2, shrink=0.8)
png = OUT / "02_relation_density.png"
fig.savefig(png, dpi=110)
plt.show()  # inline in Jupyter; nothing as a script
print(f"wrote {png} ({png.stat().st_size / 1024:.0f} kB)")
print(f"tutorial 02 done in {time.perf_counter() - T0:.1f} s")
