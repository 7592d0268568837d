"""Looking at a demonstration: speeds, hand-object distances and the segmented phases, plus a top view.

The figure is the quickest check that segmentation found what a person would: each action's reach,
manipulate and release are shaded over the object and hand speed curves they were derived from.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tai_drake.demos.format import Demonstration
from tai_drake.demos.segmentation import SegmentedDemonstration

PHASE_COLOURS = {"reach": "tab:blue", "manipulate": "tab:green", "release": "tab:orange"}


def _speed(T: np.ndarray, t: np.ndarray) -> np.ndarray:
    v = np.gradient(T[:, :3, 3], t, axis=0)
    k = np.ones(9) / 9.0
    return np.convolve(np.linalg.norm(v, axis=1), k, mode="same")


def plot_demonstration(demo: Demonstration, segmented: SegmentedDemonstration | None, out: str | Path) -> Path:
    """Save a PNG: object speeds, hand speed, hand-object distance (phases shaded) and the top view.

    Drawn on a bare ``Figure`` (no pyplot): the caller's matplotlib backend, a notebook's inline one
    included, is left as it is."""
    from matplotlib.figure import Figure

    t = demo.times
    fig = Figure(figsize=(13, 8), layout="constrained")
    axes = fig.subplots(2, 2)
    ax_o, ax_top, ax_h, ax_d = axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1]
    for name in demo.object_names:
        ax_o.plot(t, _speed(demo.objects[name], t), label=name, lw=1)
        ax_d.plot(t, np.linalg.norm(demo.hand[:, :3, 3] - demo.objects[name][:, :3, 3], axis=1), label=name, lw=1)
    ax_h.plot(t, _speed(demo.hand, t), color="k", lw=1, label="hand")
    ax_h.plot(t, _speed(demo.torso, t), color="grey", lw=1, label="torso")
    for ax, title, unit in ((ax_o, "object speed (origin)", "m/s"), (ax_h, "hand / torso speed", "m/s"),
                            (ax_d, "hand to object origin", "m")):
        ax.set_title(title)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(unit)
        ax.legend(fontsize=7, loc="upper right")
        if segmented is not None:
            for a in segmented.actions:
                for phase, (t0, t1) in zip(PHASE_COLOURS, ((a.reach_start, a.grasp), (a.grasp, a.release),
                                                         (a.release, a.retreat_end)), strict=True):
                    ax.axvspan(t0, t1, color=PHASE_COLOURS[phase], alpha=0.15, lw=0)
                ax.text(a.grasp, ax.get_ylim()[1] * 0.95, a.object, fontsize=7, va="top")
    ax_top.plot(demo.hand[:, 0, 3], demo.hand[:, 1, 3], "k-", lw=0.8, label="hand")
    ax_top.plot(demo.torso[:, 0, 3], demo.torso[:, 1, 3], "-", color="grey", lw=1.5, label="torso")
    for name in demo.object_names:
        p = demo.objects[name][:, :3, 3]
        ax_top.plot(p[:, 0], p[:, 1], lw=1)
        ax_top.plot(*p[0, :2], "o", ms=4)
        ax_top.annotate(name, p[0, :2], fontsize=7)
    ax_top.set_aspect("equal")
    ax_top.set_title("top view (x, y) [m]; dots: start poses")
    ax_top.legend(fontsize=7)
    fig.suptitle(f"{demo.task}: {demo.meta.get('source', '')} (shaded: reach / manipulate / release)")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    return out
