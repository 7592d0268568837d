# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # 4. Teach and improvise: the tree search
#
# From a start state the robot has never seen, the planner searches for a sequence of actions whose final
# state maximises Psi minus a cost per action (paper Sec. IV-C, Algorithm 1). The tree has three node kinds:
#
# * **action selection** (a state): one child per action (= object to move) plus the **no-op** (stop here,
#   value Psi of the state);
# * **template selection** (one action): one child per template (reference object);
# * **goal selection** (action + template): one action-selection child per clustered goal sampled from the
#   template, with the goal's probability.
#
# Each iteration descends by **Boltzmann exploration** (temperature falling with the visits), runs the
# *lazy* feasibility check (`check_goal`: collision-free, supported goal; grasp and place reachable by IK)
# only on the leaf it selected, expands it and backs the **max** value up. At the end the best branch is
# **realised** (drive, reach, carry, release trajectories from the action models, tracked with IK on the
# PR2); a step that fails is pruned and the next best plan is retrieved, so the result is the best
# *feasible* plan -- possibly partial, possibly empty.
#
# Budgets here are small (a few dozen iterations) so the tutorial runs in about a minute.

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

import tai_drake as tai
from tai_drake.improvise import make_problem
from tai_drake.planning.search import NodeKind, SearchConfig, TreeSearch
from tai_drake.success import check_success

T0 = time.perf_counter()
OUT = Path(os.environ.get("TAI_DRAKE_TUTORIAL_OUT", "out/tutorials"))
OUT.mkdir(parents=True, exist_ok=True)
SCENARIOS = Path(tai.__file__).resolve().parents[1] / "scenarios"
ITERATIONS = 60

# %% [markdown]
# ## The learned task (from the shared model cache)
# `tai.load_task` (the Python API) loads the scenario, builds its Drake world and learns the models with
# `learning.pipeline.learn_or_load`, which keys the cache by the demonstration files and the learner's
# code: the first run learns (about a minute), later runs load. We use its parts directly below.

# %%
task = tai.load_task(SCENARIOS / "task1_box_lid.yaml")
scenario, world, learned = task.scenario, task.world, task.learned
print(f"model {'loaded from the cache' if task.model_cached else 'learned'} in {task.timings['learn_s']:.1f} s; "
      f"skills: {list(learned.skills)}; Psi of a demonstration-like final state ~ {learned.task.reference_score():.3f}")

# %% [markdown]
# ## A new start state
# Evaluation trials draw start states from the scenario's `sampling` ranges (collision-free, supported);
# trial `i` of seed `s` is reproducible from `(s, i)` alone. You can also move objects by hand:
# `state.with_object("small_box", RigidTransform(...))`.

# %%
start = task.start_state(trial=3)  # evaluation.sampling.draw_trial_start(scenario, world, planner.seed, 3)
init = scenario.initial()
for name in scenario.movable_objects:
    d = start.pose(name).translation() - init.pose(name).translation()
    print(f"  {name:10s} moved by {np.round(d, 3)} m from the scenario's initial state")
print(f"  robot base {np.round(start.base.as_array(), 3)}; Psi(start) = {learned.task.score(start):.3f}")

# %% [markdown]
# ## Grow the tree
# `TreeSearch` is Algorithm 1 as an object: run some iterations, look, run more, retrieve.

# %%
problem = make_problem(scenario, learned, world, start)
search = TreeSearch(problem, rng=np.random.default_rng(1), config=SearchConfig(max_depth=scenario.planner.max_depth))
t = time.perf_counter()
stats = search.run(ITERATIONS)
print(f"{stats.iterations} iterations in {time.perf_counter() - t:.1f} s (stopped by {stats.stop_reason}); "
      f"root value {search.tree.root.value:.3f}")
tree = search.tree
print("nodes:", tree.counts(), "| check_goal calls:", stats.check_goal_calls)

# %% [markdown]
# ## Inspect the tree
# The best stop-here candidates (objective = Psi - cost per action; goals not yet checked included), the
# pruned nodes with the stage and the reason, and the top of the tree as text.

# %%
print("best branches:")
for b in tree.best_branches(5):
    print(f"  objective {b.objective:+.3f}  Psi {b.psi:.3f}  "
          + (" -> ".join(f"{a} rel {t}" for a, t in b.steps) or "(empty plan)"))
pruned = tree.pruned()
print(f"{len(pruned)} pruned nodes; reasons:")
reasons: dict[str, int] = {}
for p in pruned:
    key = f"{p.stage}: {p.reason.split(' (')[0]}"
    reasons[key] = reasons.get(key, 0) + 1
for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]):
    print(f"  {v:3d} x {k}")
for p in pruned[:3]:
    print(f"  e.g. {p.node.label}: {p.reason}")
text = tree.format(max_depth=1)
(OUT / "04_tree.txt").write_text(text + "\n")
print("\n".join(text.splitlines()[:20]) + ("\n  ..." if text.count("\n") >= 20 else ""))

# %% [markdown]
# ## Retrieve the best feasible plan
# Realisation runs now, only along the recommended branch (and its replacements when a step fails).

# %%
t = time.perf_counter()
plan = search.retrieve()
print(f"retrieval: {time.perf_counter() - t:.1f} s, {search.stats.retrievals} recommendation(s), "
      f"{search.stats.realize_step_calls} step realisations")
if plan.steps:
    print(f"plan ({'complete' if plan.complete else 'partial'}): Psi {plan.psi_start:.3f} -> {plan.psi_final:.3f}, "
          f"objective {plan.objective:.3f}")
    for i, s in enumerate(plan.steps, 1):
        motion = f" ({s.payload.duration:.1f} s of motion)" if s.payload is not None else ""
        print(f"  {i}. move {s.action} relative to {s.template} to {np.round(s.goal_pose.translation(), 3)}{motion}")
else:
    print("no plan: the best feasible plan is the empty one (no-op from the start) -- with more iterations or "
          "better action models the search may find one")
final = plan.steps[-1].state_after if plan.steps else start
print("success relations (evaluation only; the planner never sees them):",
      check_success(scenario, final, start, world=world))
print("realisation failures:", dict(problem.counts.realize_failed) or "none",
      "| goal check failures:", dict(problem.counts.goal_infeasible) or "none")
plan.save(OUT / "04_plan.json")

# %% [markdown]
# ## Where the search looked
# The moved object's position in every action-selection node (colour: Psi of the node's state), pruned
# nodes crossed out, the start poses as squares.

# %%
fig, ax = plt.subplots(figsize=(7, 7), constrained_layout=True)
nodes = [n for n in tree.nodes(NodeKind.ACTION) if n.parent is not None]
vmax = max([n.psi for n in nodes] + [1e-3])
for obj, marker in (("lid", "o"), ("small_box", "^")):
    sel = sorted((n for n in nodes if n.action == obj), key=lambda n: n.psi)  # best drawn on top
    if not sel:
        continue
    xy = np.array([n.state.pose(obj).translation()[:2] for n in sel])
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=[n.psi for n in sel], cmap="viridis", vmin=0, vmax=vmax, marker=marker,
                    s=40, label=f"{obj} goals")
    bad = np.array([n.pruned is not None for n in sel])
    if bad.any():
        ax.plot(xy[bad, 0], xy[bad, 1], "x", color="tab:red", ms=9)
    if obj == "lid":
        fig.colorbar(sc, ax=ax, shrink=0.6, label="Psi")
for name in scenario.movable_objects:
    ax.plot(*start.pose(name).translation()[:2], "s", ms=10, mfc="none", label=f"{name} (start)")
ax.plot(start.base.x, start.base.y, "k*", ms=12, label="robot base")
ax.set(aspect="equal", xlabel="x [m]", ylabel="y [m]",
       title=f"{len(nodes)} action-selection nodes, {sum(n.pruned is not None for n in nodes)} pruned (x)")
ax.legend(fontsize=8, loc="upper left")
png = OUT / "04_search.png"
fig.savefig(png, dpi=110)
plt.show()  # inline in Jupyter; nothing as a script
print(f"wrote {png} ({png.stat().st_size / 1024:.0f} kB)")
print(f"tutorial 04 done in {time.perf_counter() - T0:.1f} s")
