"""The evaluation protocol: reproducible per-trial draws, classification, resume, backends, files, CLI.

Most tests run the real machinery (real start-state sampler in a real Drake world, real worker processes,
real files) around a stub trial function, so they finish in seconds; one slow test runs the real search.
"""

import json
import math
import sys
import time

import numpy as np
import pytest
from conftest import scenario_path

from tai_drake.evaluation import (
    InlineBackend,
    OutputDirError,
    ProcessBackend,
    RayBackend,
    ResumeError,
    RunInfo,
    TrialLog,
    TrialResult,
    WorkerSetup,
    classify,
    draw_trial_start,
    evaluate,
    planning_seed,
    summarize,
)
from tai_drake.evaluation.report import TRIALS_FILE
from tai_drake.evaluation.trials import TrialSpec, rounded_state
from tai_drake.poses import yaw_of

TASK = "task1_box_lid"
RELS = ("inside(small_box, box)", "beside(lid, box)", "resting_on(lid, table)")


def stub_trial(ctx, spec: TrialSpec, start):
    """A deterministic stand-in for the search: the outcome follows from the start state and the seed. It takes
    a moment, as a trial does, so a second worker process gets trials before the first has drained the queue."""
    time.sleep(0.05)
    if spec.index == 5:
        raise RuntimeError("stub failure in trial 5")
    u = np.random.default_rng(spec.planning_seed).random(4)
    psi_start = round(float(start.pose("box").translation()[1]), 6)  # the start state flows into the row
    n_steps = 0 if u[0] > 0.8 else 2
    held = int(u[1] * 4)  # how many of the three relations hold
    relations = {k: i < held for i, k in enumerate(RELS)}
    psi_final = psi_start + (0.3 * held if u[2] > 0.3 else 0.0)
    outcome = classify(feasible=True, n_steps=n_steps, relations=relations, psi_start=psi_start,
                       psi_final=psi_final)
    return TrialResult(index=spec.index, outcome=outcome, planning_seed=spec.planning_seed,
                       plan=(("lid", "box"), ("small_box", "box"))[:n_steps], feasible=True,
                       psi_start=psi_start, psi_final_planned=psi_final, success_relations=relations,
                       plan_time_s=float(u[3] * 2.0),
                       plan_doc={"stub_plan_of": spec.index, "steps": n_steps} if n_steps else None)


def info(trials: int = 12, seed: int = 3, **kw) -> RunInfo:
    return RunInfo(scenario=TASK, scenario_file=str(scenario_path(TASK)), seed=seed, simulate=False,
                   iterations=5, time_budget_s=2.0, trials=trials, **kw)


SETUP = WorkerSetup(str(scenario_path(TASK)), None)


def table(result) -> list[dict]:
    return [r.table_row() for r in result.rows]


@pytest.fixture(scope="module")
def inline_run(tmp_path_factory):
    return evaluate(tmp_path_factory.mktemp("inline"), info(), InlineBackend(SETUP, stub_trial), progress=False)


# ------------------------------------------------------------------------------------ start states


def test_same_seed_same_start_states(scenarios, worlds):
    s, w = scenarios[TASK], worlds[TASK]
    a = [rounded_state(draw_trial_start(s, w, 11, i)) for i in range(6)]
    b = [rounded_state(draw_trial_start(s, w, 11, i)) for i in reversed(range(6))][::-1]  # other order
    assert a == b
    c = [rounded_state(draw_trial_start(s, w, 12, i)) for i in range(6)]
    assert all(x != y for x, y in zip(a, c, strict=True))
    assert len({json.dumps(x, sort_keys=True) for x in a}) == 6  # trials differ from each other
    assert planning_seed(11, 0) == planning_seed(11, 0) != planning_seed(11, 1)


def test_start_states_respect_the_sampling_ranges(scenarios, worlds):
    s, w = scenarios[TASK], worlds[TASK]
    ranges, robot = s.sampling.objects, s.sampling.robot
    init = s.initial()
    for i in range(10):
        st = draw_trial_start(s, w, 0, i)
        p = st.pose("box").translation()
        assert ranges["box"].x[0] <= p[0] <= ranges["box"].x[1]
        assert ranges["box"].y[0] <= p[1] <= ranges["box"].y[1]
        assert ranges["box"].yaw_deg[0] <= math.degrees(yaw_of(st.pose("box"))) <= ranges["box"].yaw_deg[1]
        X_rel = init.pose("box").inverse() @ init.pose("lid")  # the lid follows the box
        np.testing.assert_allclose((st.pose("box") @ X_rel).GetAsMatrix4(), st.pose("lid").GetAsMatrix4(), atol=1e-9)
        assert robot.x[0] <= st.base.x <= robot.x[1] and robot.y[0] <= st.base.y <= robot.y[1]
        assert robot.yaw_deg[0] <= math.degrees(st.base.yaw) <= robot.yaw_deg[1]
        assert st.torso == init.torso
        w.set_state(st)
        w.set_robot_positions(w.robot_q(st.base, st.torso))
        assert not w.object_contacts(list(s.movable_objects)) and not w.robot_contacts()


# ------------------------------------------------------------------------------------ classification


@pytest.mark.parametrize(("feasible", "steps", "rels", "psi0", "psi1", "expected"), [
    (True, 2, {"a": True, "b": True}, 0.1, 0.9, "success"),
    (True, 1, {"a": True, "b": False}, 0.1, 0.5, "partial"),
    (True, 1, {"a": True, "b": False}, 0.5, 0.5, "failure"),  # some hold, Psi did not improve
    (True, 1, {"a": False, "b": False}, 0.1, 0.9, "failure"),  # Psi improved, nothing holds
    (True, 0, {"a": True, "b": True}, 0.1, 0.1, "no_plan"),  # nothing to do is not a plan
    (False, 2, {"a": True, "b": True}, 0.1, 0.9, "no_plan"),
    (True, 2, {}, 0.1, 0.9, "success"),  # no relations: vacuously all hold
    (True, 1, {"a": True, "b": False}, None, 0.9, "failure"),
])
def test_classify(feasible, steps, rels, psi0, psi1, expected):
    assert classify(feasible=feasible, n_steps=steps, relations=rels, psi_start=psi0, psi_final=psi1) == expected


def test_psi_final_is_the_simulated_one_when_executed():
    r = TrialResult(index=0, outcome="partial", planning_seed=1, psi_final_planned=0.8, psi_final_simulated=0.4)
    assert r.psi_final == 0.4
    assert TrialResult.from_dict(r.to_dict()) == r


# ------------------------------------------------------------------------------------ runs and files


def test_report_files_and_summary(inline_run):
    res = inline_run
    rows = res.rows
    assert [r.index for r in rows] == list(range(12))
    assert rows[5].outcome == "error" and "stub failure in trial 5" in rows[5].error
    assert rows[5].start_state is not None  # the draw happened before the trial failed
    doc = json.loads(res.files.results_json.read_text())
    s = doc["summary"]
    for k in ("trials", "success", "partial", "failure", "no_plan", "error", "median_plan_time_s",
              "p90_plan_time_s", "relation_success_rate"):
        assert k in s
    assert s["trials"] == 12 and sum(s[o] for o in ("success", "partial", "failure", "no_plan", "error")) == 12
    assert s["error"] == 1
    assert {r.outcome for r in rows} == {"success", "partial", "failure", "no_plan", "error"}  # all exercised
    for o in ("success", "partial", "failure", "no_plan"):
        assert s[o] == sum(r.outcome == o for r in rows)
    times = [r.plan_time_s for r in rows if r.outcome != "error"]
    assert s["median_plan_time_s"] == pytest.approx(np.median(times))
    assert s["p90_plan_time_s"] == pytest.approx(np.percentile(times, 90))
    ran = [r for r in rows if r.outcome != "error"]
    for k in RELS:
        assert s["relation_success_rate"][k] == pytest.approx(np.mean([r.success_relations[k] for r in ran]))
    assert [t["index"] for t in doc["trials"]] == list(range(12))
    md = res.files.results_md.read_text()
    assert "| 5 | error |" in md and "median" in md
    assert res.files.figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = res.files.results_json.parent
    lines = (out / TRIALS_FILE).read_text().splitlines()
    assert len(lines) == 12 and all(json.loads(x)["index"] in range(12) for x in lines)
    # each trial's plan is saved beside the table (for ``run --plan``); the row names it, never holds it
    with_steps = [r for r in rows if r.plan]
    assert with_steps and all(r.plan_file == f"plans/trial_{r.index:03d}.json" for r in with_steps)
    assert all(r.plan_file is None for r in rows if not r.plan)
    for r in with_steps:
        assert json.loads((out / r.plan_file).read_text()) == {"stub_plan_of": r.index, "steps": len(r.plan)}
    assert sorted(p.name for p in (out / "plans").iterdir()) == [f"trial_{r.index:03d}.json" for r in with_steps]
    assert all("plan_doc" not in json.loads(x) and "plan_file" in json.loads(x) for x in lines)


def test_interrupt_and_resume_gives_the_same_table(tmp_path, inline_run):
    backend = InlineBackend(SETUP, stub_trial)
    first = evaluate(tmp_path, info(), backend, indices=[0, 3, 6], progress=False)  # "interrupted" after 3
    assert [r.index for r in first.rows] == [0, 3, 6]
    with (tmp_path / TRIALS_FILE).open("a") as f:
        f.write('{"index": 7, "outcome": "succ')  # the run died mid-write
    seen = []
    resumed = evaluate(tmp_path, info(), backend, resume=True, progress=False, on_result=seen.append)
    assert sorted(r.index for r in seen) == [1, 2, 4, 5, 7, 8, 9, 10, 11]
    assert resumed.ran == 9
    assert table(resumed) == table(inline_run)
    assert resumed.summary == inline_run.summary  # the stub's planning times are deterministic
    again = evaluate(tmp_path, info(), backend, resume=True, progress=False)  # nothing left to do
    assert again.ran == 0 and table(again) == table(inline_run)
    with pytest.raises(ResumeError, match="seed"):
        evaluate(tmp_path, info(seed=4), backend, resume=True, progress=False)
    with pytest.raises(ResumeError, match="replan_iterations None -> 50"):  # another re-plan budget
        evaluate(tmp_path, info(replan_iterations=50), backend, resume=True, progress=False)


def test_process_backend_matches_inline(tmp_path, inline_run):
    res = evaluate(tmp_path, info(), ProcessBackend(SETUP, workers=2, trial_fn=stub_trial), progress=False)
    assert table(res) == table(inline_run)
    assert len({r.worker for r in res.rows}) == 2  # really two worker processes


@pytest.mark.slow
def test_ray_backend_matches_inline(tmp_path, inline_run):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install -e '.[ray]')")
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # Ray workers cannot import the tests
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        res = evaluate(tmp_path, info(), RayBackend(SETUP, workers=2, trial_fn=stub_trial), progress=False)
    finally:
        ray.shutdown()
    assert table(res) == table(inline_run)


def test_finished_trials_are_never_erased_by_a_fresh_run(tmp_path):
    backend = InlineBackend(SETUP, stub_trial)
    evaluate(tmp_path, info(), backend, indices=[0, 1], progress=False)
    before = (tmp_path / TRIALS_FILE).read_bytes()
    with pytest.raises(OutputDirError, match="2 finished trials .* --resume .* --overwrite"):
        evaluate(tmp_path, info(), backend, progress=False)
    assert (tmp_path / TRIALS_FILE).read_bytes() == before
    fresh = evaluate(tmp_path, info(), backend, indices=[5], overwrite=True, progress=False)
    assert [r.index for r in fresh.rows] == [5]  # started over, as asked


def test_a_damaged_run_file_is_a_clear_resume_error(tmp_path):
    backend = InlineBackend(SETUP, stub_trial)
    evaluate(tmp_path, info(), backend, indices=[0], progress=False)
    (tmp_path / "run.json").write_text('{"scenario": "task1_bo')
    before = (tmp_path / TRIALS_FILE).read_bytes()
    with pytest.raises(ResumeError, match="run.json: unreadable"):
        evaluate(tmp_path, info(), backend, resume=True, progress=False)
    assert (tmp_path / TRIALS_FILE).read_bytes() == before


def test_trial_log_ignores_torn_lines(tmp_path):
    log = TrialLog(tmp_path / TRIALS_FILE)
    log.start()
    log.append(TrialResult(index=2, outcome="failure", planning_seed=0))
    with log.path.open("a") as f:
        f.write("{not json\n")
    assert list(log.read()) == [2]
    assert summarize([])["trials"] == 0 and summarize([])["median_plan_time_s"] is None


# ------------------------------------------------------------------------------------ CLI


def test_cli_bad_input_exits_2(tmp_path, capsys):
    from tai_drake.cli.evaluate import main

    assert main([str(tmp_path / "missing.yaml"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "missing.yaml" in err and "not found" in err and len(err.strip().splitlines()) == 1
    for bad in (["--trials", "0"], ["--trials", "-3"], ["--trials", "many"], ["--workers", "0"],
                ["--time-budget", "nan"], ["--ray-address", "auto"]):
        assert main([str(scenario_path(TASK)), *bad, "--out", str(tmp_path)]) == 2, bad
        assert "error" in capsys.readouterr().err, bad


def test_cli_refuses_output_it_cannot_use_before_any_work(tmp_path, capsys):
    """Each refused in well under the time learning would take, one line naming the option, nothing changed."""
    from tai_drake.cli.evaluate import main

    a_file = tmp_path / "a_file"
    a_file.write_text("keep")
    done = tmp_path / "done"
    done.mkdir()
    log = done / TRIALS_FILE
    log.write_text(json.dumps(TrialResult(index=0, outcome="success", planning_seed=1).to_dict()) + "\n")
    before = log.read_bytes()
    cases = [(["--out", str(a_file)], "is a file"), (["--out", str(a_file / "sub")], "not writable"),
             (["--out", str(done)], "1 finished trials"), (["--out", str(done), "--resume", "--overwrite"],
                                                           "not with --resume")]
    for args, message in cases:
        t = time.perf_counter()
        assert main([str(scenario_path(TASK)), *args, "--quiet"]) == 2, args
        assert time.perf_counter() - t < 5.0, args
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, (args, err)
    assert a_file.read_text() == "keep" and log.read_bytes() == before


def test_cli_only_names_the_trials_it_runs_and_refuses_others_before_any_work(tmp_path, capsys):
    """``--only`` takes indices below ``--trials`` (sorted, repeats dropped); anything else is one line naming
    the option, exit 2, before any work and with nothing written."""
    from tai_drake.cli.evaluate import main, trial_indices

    assert trial_indices("14,4,17,4", 50) == (4, 14, 17) and trial_indices(None, 50) is None
    assert trial_indices("0, 49", 50) == (0, 49)
    for bad, message in (("50", "run from 0 to 49"), ("-1", "run from 0 to 49"), ("4,x", "not a list"),
                         (",", "run from 0 to 49")):
        t = time.perf_counter()
        assert main([str(scenario_path(TASK)), "--only", bad, "--out", str(tmp_path / "o")]) == 2, bad
        assert time.perf_counter() - t < 5.0, bad
        err = capsys.readouterr().err
        assert "--only" in err and message in err and len(err.strip().splitlines()) == 1, (bad, err)
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_cli_only_runs_those_trials_and_a_resume_the_rest(tmp_path):
    """Two of three trials by ``--only``, the third by a ``--resume``; each row as the whole run draws it."""
    from tai_drake.cli.evaluate import main

    args = [str(scenario_path(TASK)), "--trials", "3", "--seed", "2", "--iterations", "3", "--workers", "1",
            "--out", str(tmp_path), "--quiet"]
    assert main([*args, "--only", "2,0"]) == 0
    rows = [json.loads(line) for line in (tmp_path / TRIALS_FILE).read_text().splitlines()]
    assert sorted(r["index"] for r in rows) == [0, 2]
    assert main([*args, "--resume"]) == 0
    again = {json.loads(line)["index"]: json.loads(line) for line in (tmp_path / TRIALS_FILE).read_text().splitlines()}
    assert sorted(again) == [0, 1, 2]
    for r in rows:  # kept, not run again
        assert again[r["index"]]["planning_seed"] == r["planning_seed"] == planning_seed(2, r["index"])
        assert again[r["index"]]["plan_time_s"] == r["plan_time_s"]


# ------------------------------------------------------------------------------------ the real thing


@pytest.mark.slow
def test_real_trial_with_a_tiny_budget(scenarios, worlds):
    """A real search (cached model, or about 100 s of learning on the first run) yields a complete row."""
    from tai_drake.evaluation import WorkerContext, run_trial
    from tai_drake.learning.pipeline import learn_or_load

    s, w = scenarios[TASK], worlds[TASK]
    learned, _ = learn_or_load(s, w)
    ctx = WorkerContext(s, w, learned)
    spec = TrialSpec(0, seed=1, iterations=3, time_budget=5.0)
    a = run_trial(ctx, spec)
    assert a.error is None, a.error
    relations = a.success_relations.values()
    expected = ("no_plan" if not (a.feasible and a.plan) else "success" if all(relations) else
                "partial" if any(relations) and a.psi_final > a.psi_start else "failure")
    assert a.outcome == expected, (a.outcome, a.plan, a.success_relations, a.psi_start, a.psi_final)
    assert set(a.success_relations) == set(RELS)
    assert a.plan_time_s is not None and a.queries["collision"] > 0 and a.start_state is not None
    assert a.start_state == rounded_state(draw_trial_start(s, w, 1, 0))


def test_the_re_plan_budget_is_recorded_and_stated_only_when_set():
    """run.json and results.md name the scenario's re-plan search budget when it sets one; a run that sets
    none writes run.json as before it existed (so such a directory stays resumable)."""
    from tai_drake.evaluation.report import markdown

    plain, set_ = info(closed_loop=True), info(closed_loop=True, replan_iterations=50)
    assert "replan_iterations" not in plain.to_dict() and set_.to_dict()["replan_iterations"] == 50
    assert "per re-plan search" not in markdown(plain, [])
    assert "closed loop (re-planned after deviations, 50 iterations per re-plan search)." in markdown(set_, [])
