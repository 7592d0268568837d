"""Every tutorial runs to completion as a script and writes its figures and replays.

The tutorials share one output directory (tutorial 5 executes the plan tutorial 4 saved), so they run in
file order. They use the shared learned-model cache: the first one needing Task 1's model learns it (or
finds it from the rest of the suite), the others load it. Whether the planner finds a plan is not asserted
here -- the tutorials print what happened either way -- except in tutorial 7, whose text tells what a push
does open loop and closed loop: its run must still show it. Tutorial 7 runs two whole disturbed
simulations, so it is an ``episode`` test (CI's step of its own), not part of the suite's ten minutes.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

TUTORIALS = ROOT / "tutorials"
PNG_MIN, HTML_MIN, OTHER_MIN = 10_000, 100_000, 100

# tutorial -> files it must write into TAI_DRAKE_TUTORIAL_OUT
EXPECTED = {
    "01_demonstrations.py": ["01_demonstration.png", "01_demonstration.json"],
    "02_task_model.py": ["02_relation_density.png"],
    "03_action_models.py": ["03_action_model.html"],
    "04_planning.py": ["04_search.png", "04_plan.json", "04_tree.txt"],
    "05_simulation_replay.py": ["05_replay.html"],
    "06_your_own_task.py": ["06_small_box_beside/small_box_beside.yaml", "06_tracked_demo.png", "06_replay.html"],
    "07_closed_loop.py": ["07_closed_loop.png", "07_closed_loop.html"],
}
SLOW = {"03_action_models.py", "04_planning.py", "05_simulation_replay.py", "06_your_own_task.py"}
EPISODES = {"07_closed_loop.py"}  # two whole disturbed simulations: CI's ``-m episode`` step


@pytest.fixture(scope="module")
def out_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("tutorials")


def test_every_tutorial_is_listed():
    assert sorted(p.name for p in TUTORIALS.glob("[0-9][0-9]_*.py")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_tutorial_is_jupytext_percent(name):
    text = (TUTORIALS / name).read_text()
    assert "format_name: percent" in text
    assert text.count("# %% [markdown]") >= 2 and "\n# %%\n" in text


def test_notebooks_keep_their_inline_figures():
    """Jupyter's inline backend is left alone: the tutorials pick Agg only as a plain script without an
    MPLBACKEND, never close a figure before the cell shows it, and the package never switches backends."""
    guard = 'if "ipykernel" not in sys.modules and "MPLBACKEND" not in os.environ:\n    matplotlib.use("Agg")'
    for name in EXPECTED:
        text = (TUTORIALS / name).read_text()
        assert text.count("matplotlib.use(") == text.count(guard), name
        assert "plt.close(" not in text, name
    for f in (ROOT / "tai_drake").rglob("*.py"):
        assert "matplotlib.use(" not in f.read_text(), f


def _size_floor(name: str) -> int:
    return PNG_MIN if name.endswith(".png") else HTML_MIN if name.endswith(".html") else OTHER_MIN


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else
                                  pytest.param(n, marks=pytest.mark.episode) if n in EPISODES else n
                                  for n in sorted(EXPECTED)])
def test_tutorial_runs(name, out_dir):
    # a script's sys.path starts at tutorials/: put this checkout first, not whichever tai_drake is installed
    path = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    env = dict(os.environ, TAI_DRAKE_TUTORIAL_OUT=str(out_dir), DRAKE_ALLOW_NETWORK="meshcat", MPLBACKEND="Agg",
               PYTHONPATH=path)
    proc = subprocess.run([sys.executable, str(TUTORIALS / name)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, f"{name} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    assert "done in" in proc.stdout
    for rel in EXPECTED[name]:
        f = out_dir / rel
        assert f.is_file(), f"{name} did not write {rel}"
        assert f.stat().st_size > _size_floor(rel), f"{rel} is only {f.stat().st_size} bytes"
    if name == "07_closed_loop.py":  # its text says what happens: the push costs the open loop, not the closed
        m = re.search(r"open loop: (\d+) of (\d+) success relations; closed loop: (\d+) of (\d+)", proc.stdout)
        assert m, proc.stdout[-3000:]
        open_met, total, closed_met, _ = (int(g) for g in m.groups())
        assert open_met < total and closed_met == total, m.group(0)
