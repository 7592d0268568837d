"""Motion-model timings: fitting one phase model and generating one full action (reach, manipulate, release).

Run: ``python benchmarks/bench_motion.py``.  Uses the synthetic demonstrations of ``tests/test_motion.py``
(5 demonstrations per phase, 30-60 nodes each, resampled to 60).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import test_motion as tm  # noqa: E402

from tai_drake.learning.motion import ActionMotionModel, PhaseMotionModel  # noqa: E402


def _time(fn, repeats: int) -> tuple[float, float]:
    """Median and min wall time (s) of ``repeats`` calls."""
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), float(np.min(ts))


def main() -> None:
    rng = np.random.default_rng(0)
    objs = tm.demo_objects(rng, 5)
    reaches = [tm.reach_demo(X, rng) for X in objs]
    man_demos, man_frames = tm.manipulate_demos(np.random.default_rng(5), 5)
    action_demos, starts, goals = tm.action_demos(np.random.default_rng(11), 5)

    rows = []
    med, best = _time(lambda: PhaseMotionModel().fit(reaches, objs, rng=np.random.default_rng(1)), 3)
    rows.append(("fit reach, 1 frame, K by BIC 5..10", med, best))
    med, best = _time(lambda: PhaseMotionModel(n_components=8).fit(reaches, objs, rng=np.random.default_rng(1)), 5)
    rows.append(("fit reach, 1 frame, K = 8", med, best))
    med, best = _time(lambda: PhaseMotionModel().fit(man_demos, man_frames, rng=np.random.default_rng(1)), 3)
    rows.append(("fit manipulate, 2 frames (TP-GMM), K by BIC", med, best))
    med, best = _time(lambda: ActionMotionModel().fit(action_demos, starts, goals, tm.GRASP,
                                                      rng=np.random.default_rng(1)), 2)
    rows.append(("fit action (3 phases)", med, best))

    model = ActionMotionModel().fit(action_demos, starts, goals, tm.GRASP, rng=np.random.default_rng(1))
    O_s = tm.pose([0.9, 0.4, 0.8], yaw=np.deg2rad(30))
    O_g = O_s @ tm.pose([0.2, 0.3, 0.0], yaw=0.2)
    start_g = O_s @ tm.REL_START
    start_b = tm.base_behind(start_g[None])[0]
    med, best = _time(lambda: model.generate_action(O_s, O_g, start_g, start_b), 10)
    rows.append(("generate action (3 phases, dt 0.05)", med, best))
    out = model.generate_action(O_s, O_g, start_g, start_b)
    pm = model.phases["manipulate"]
    med, best = _time(lambda: pm.attractor(np.stack([O_s, O_g]), np.linspace(0, 1, 500)), 20)
    rows.append(("TP-GMR attractor, 500 times, 2 frames", med, best))

    print(f"{'operation':48s} {'median ms':>10s} {'min ms':>8s}")
    for name, m, b in rows:
        print(f"{name:48s} {1e3 * m:10.1f} {1e3 * b:8.1f}")
    n_nodes = {p: len(t) for p, t in out.items()}
    durations = {p: round(t.duration, 2) for p, t in out.items()}
    ks = {p: [f.mixture.n_components for f in m.frame_models_] for p, m in model.phases.items()}
    print(f"generated nodes per phase: {n_nodes}; durations (s): {durations}; components per frame: {ks}")


if __name__ == "__main__":
    main()
