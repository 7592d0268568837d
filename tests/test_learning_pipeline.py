"""Learning from the shipped demonstrations reproduces the shipped model, and the cache follows its inputs."""

import numpy as np
import pytest

from tai_drake.learning.learned import LearnedTask
from tai_drake.learning.pipeline import learn_task, learning_inputs, shipped_models_dir


@pytest.mark.slow
def test_task1_learned_from_scratch_matches_the_shipped_model(scenarios, worlds):
    """The task model and the grasps come out as shipped to round-off. The adaptation is a nonconvex program
    (SNOPT, numpy's BLAS) whose last bits can differ from machine to machine: on 2026-12-17's machine (AMD
    EPYC, same packages) one node of the lid's fifth demonstration (of 40) adapted that had failed where the
    shipped model was made (share 1.0 vs 0.975), and the approach bases moved by up to 5 mm / 0.006 rad;
    on one machine the result is the same run to run. On 2026-12-21's packages (numpy 2.4.6, scipy 1.17.1)
    one node of the small box's third demonstration (of 26: share 1.0 vs 0.962) adapted that had failed.
    So those are compared to one node of the shortest demonstration (26 nodes) and 2 cm."""
    s, w = scenarios["task1_box_lid"], worlds["task1_box_lid"]
    shipped = shipped_models_dir(s) / f"{s.name}-{learning_inputs(s).digest()}.json"
    assert shipped.is_file(), "the shipped Task 1 model is stale: regenerate scenarios/models (see its README)"
    fresh = learn_task(s, w, rng=np.random.default_rng(0))
    ref = LearnedTask.load(shipped)
    assert set(fresh.skills) == set(ref.skills) == {"lid", "small_box"}
    start = s.initial()
    assert fresh.task.score(start) == pytest.approx(ref.task.score(start), abs=1e-9)
    assert fresh.task.reference_score() == pytest.approx(ref.task.reference_score(), abs=1e-9)
    for name in fresh.skills:
        assert np.allclose(fresh.skills[name].grasp, ref.skills[name].grasp, atol=1e-6)
        assert np.allclose(fresh.skills[name].approach_base, ref.skills[name].approach_base, atol=0.02)
    for name in fresh.skills:  # per demonstration, as the shipped model records them (issue 5: all >= 0.95)
        assert fresh.report["adaptation"][name]["shares"] == pytest.approx(
            ref.report["adaptation"][name]["shares"], abs=1.0 / 26 + 1e-9)
        assert min(fresh.report["adaptation"][name]["shares"]) >= 0.95


def test_digest_changes_with_a_demonstration(tmp_path, scenarios):
    import shutil

    import yaml

    s = scenarios["task1_box_lid"]
    src = s.demonstration_files("task")
    d = tmp_path / "demos"
    d.mkdir()
    for f in src:
        shutil.copy(f, d / f.name)
    raw = yaml.safe_load(open(s.source))
    raw["demonstrations"] = {"task": [str(d / "*.json")]}
    for o in raw["objects"]:
        o["model"] = o["model"]
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(raw))
    from tai_drake.scenario import load_scenario

    s2 = load_scenario(p)
    before = learning_inputs(s2).digest()
    assert before == learning_inputs(s).digest()  # same bytes, same digest
    f = sorted(d.glob("*.json"))[0]
    f.write_text(f.read_text().replace('"times"', '"times" ', 1))
    assert learning_inputs(s2).digest() != before


def test_code_fingerprint_ignores_docstrings_and_comments_but_not_code(tmp_path):
    """Explaining the learner keeps its models valid; changing what it computes does not."""
    from tai_drake.learning.pipeline import code_fingerprint

    def fp(src):
        f = tmp_path / "m.py"
        f.write_text(src)
        return code_fingerprint(f)

    base = fp("def f(x):\n    return x + 1\n\n\nclass A:\n    n: int = 2\n")
    explained = fp('"""Module."""\n# a comment\ndef f(x):\n    """Why."""\n    return x + 1  # note\n\n\n'
                   'class A:\n    """An A."""\n    n: int = 2\n')
    assert explained == base
    assert fp("def f(x):\n    return x + 2\n\n\nclass A:\n    n: int = 2\n") != base
    assert fp("def f(x):\n    return x + 1\n\n\nclass A:\n    n: int = 3\n") != base
    only_doc = fp('def g():\n    """Only a docstring."""\n')
    assert only_doc != fp("def g():\n    return None\n")


def test_the_model_key_follows_everything_learning_reads(tmp_path, scenarios):
    """The learner's code is found from its import graph (the IK solvers and the world are in it), and the key
    changes with the scenario's world: furniture moved, a model file's bytes, an object renamed."""
    import shutil

    import yaml

    from tai_drake.learning.pipeline import import_closure
    from tai_drake.scenario import load_scenario

    files = {p.as_posix().split("tai_drake/", 1)[1] for p in import_closure(("tai_drake.learning.pipeline",))}
    assert {"world/kinematics.py", "world/arm_ik.py", "world/closed_form_ik.py", "world/drake_ik.py",
            "world/shapes.py", "poses.py", "state.py", "learning/adaptation/driver.py"} <= files
    assert not any(f.startswith("planning/search/") for f in files) and "run.py" not in files

    s = scenarios["task1_box_lid"]
    raw = yaml.safe_load(open(s.source))
    demos = tmp_path / "demos"
    demos.mkdir()
    for f in s.demonstration_files("task"):
        shutil.copy(f, demos / f.name)
    raw["demonstrations"] = {"task": [str(demos / "*.json")]}

    def key(edit=lambda r: None, name="t.yaml"):
        r = yaml.safe_load(yaml.safe_dump(raw))
        edit(r)
        p = tmp_path / name
        p.write_text(yaml.safe_dump(r))
        return learning_inputs(load_scenario(p)).digest()

    base = key()
    assert key() == base
    assert key(lambda r: r["initial_state"]["objects"]["table"].update(xyz=[0.9, 0.0, 0.0])) != base
    lid = next(o for o in raw["objects"] if o["name"] == "lid")
    from tai_drake.scenario import resolve_model_url
    shutil.copy(resolve_model_url(lid["model"], s.directory), tmp_path / "lid.sdf")

    def local_lid(r):
        next(o for o in r["objects"] if o["name"] == "lid")["model"] = "lid.sdf"

    same_bytes = key(local_lid)
    assert same_bytes == key(local_lid)
    (tmp_path / "lid.sdf").write_text((tmp_path / "lid.sdf").read_text().replace("<mass>", "<mass> "))
    assert key(local_lid) != same_bytes


def test_demonstrations_naming_an_object_the_scenario_lacks_are_refused(tmp_path, scenarios, worlds):
    """The scenario calls the lid ``cover``; its demonstrations still say ``lid``: one message naming the
    demonstration file and its ``objects`` field, before anything is learned."""
    import yaml

    from tai_drake.learning.pipeline import learn_task
    from tai_drake.scenario import ScenarioError, load_scenario

    s = scenarios["task1_box_lid"]
    raw = yaml.safe_load(open(s.source))
    for o in raw["objects"]:
        if o["name"] == "lid":
            o["name"] = "cover"
    raw["initial_state"]["objects"]["cover"] = raw["initial_state"]["objects"].pop("lid")
    raw["sampling"]["objects"]["cover"] = raw["sampling"]["objects"].pop("lid")
    raw["success"] = [r for r in raw["success"] if r["object"] != "lid"]
    raw["teacher"]["actions"] = [a for a in raw["teacher"]["actions"] if a["object"] != "lid"]
    raw["teacher"]["orders"] = [["small_box"]]
    raw["demonstrations"] = {"task": [str(p) for p in s.demonstration_files("task")]}
    p = tmp_path / "renamed.yaml"
    p.write_text(yaml.safe_dump(raw))
    renamed = load_scenario(p)
    with pytest.raises(ScenarioError) as e:
        learn_task(renamed, worlds["task1_box_lid"], rng=np.random.default_rng(0))
    assert e.value.field == "objects" and e.value.file.endswith(".json")
    assert "lid not among the objects of scenario" in e.value.problem


def test_a_cache_miss_learns_from_the_learning_seed_whatever_the_run(monkeypatch, scenarios, worlds):
    """The cache names a model by its inputs' digest, so the model must not depend on who learned it first:
    every cache miss learns from ``default_rng(LEARNING_SEED)`` (a run's planning seed once leaked in)."""
    import numpy as np

    from tai_drake.learning import pipeline

    seen = []

    def fake_learn(scenario, world, *, rng, progress=None):
        seen.append(rng.integers(2**62, size=4).tolist())
        raise RuntimeError("stop after the draw")

    monkeypatch.setattr(pipeline, "learn_task", fake_learn)
    for _ in range(2):
        with pytest.raises(RuntimeError, match="stop after the draw"):
            pipeline.learn_or_load(scenarios["task1_box_lid"], worlds["task1_box_lid"], cache=False)
    expected = np.random.default_rng(pipeline.LEARNING_SEED).integers(2**62, size=4).tolist()
    assert seen == [expected, expected]


def test_the_model_key_follows_the_adaptation_section_only_when_set(scenarios):
    """A scenario that sets ``learning.adaptation`` values learns (and caches) another model; one that sets none
    keeps the name it had, whatever the section's mere presence."""
    import dataclasses

    from tai_drake.learning.pipeline import adaptation_key
    from tai_drake.scenario import AdaptationSpec, LearningSpec

    s = scenarios["task1_box_lid"]

    def with_adaptation(**values):
        return dataclasses.replace(s, learning=LearningSpec(AdaptationSpec(**values)))

    base = learning_inputs(s).digest()
    assert adaptation_key(s) == "" and learning_inputs(s).adaptation == ""
    assert learning_inputs(with_adaptation()).digest() == base
    spaced = learning_inputs(with_adaptation(node_spacing=0.2))
    assert spaced.adaptation == '{"node_spacing": 0.2}'
    assert spaced.digest() != base
    both = learning_inputs(with_adaptation(w_follow=50.0, node_spacing=0.2))
    assert both.adaptation == '{"node_spacing": 0.2, "w_follow": 50.0}'  # sorted: the order written is no matter
    assert len({base, spaced.digest(), both.digest(), learning_inputs(with_adaptation(node_spacing=0.3)).digest()}) == 4
    assert learning_inputs(with_adaptation(node_spacing=0.2)).digest() == spaced.digest()


def test_rekeying_keeps_the_shipped_model_under_the_current_digest(scenarios, tmp_path, monkeypatch):
    """``--rekey`` renames the one shipped model of a scenario to the learner's current digest and records it;
    every number stays as shipped. Without exactly one shipped model it refuses with a message naming the file."""
    import json
    import shutil

    from tai_drake.learning import pipeline
    from tai_drake.scenario import ScenarioError

    s = scenarios["task1_box_lid"]
    (shipped,) = sorted(shipped_models_dir(s).glob(f"{s.name}-*.json"))
    old = tmp_path / f"{s.name}-0123456789abcdef.json"
    shutil.copy(shipped, old)
    monkeypatch.setattr(pipeline, "shipped_models_dir", lambda scenario: tmp_path)
    (out,) = pipeline.rekey([str(s.source)], log=lambda _: None)
    assert out.name == f"{s.name}-{learning_inputs(s).digest()}.json" and not old.exists()
    a, b = json.loads(shipped.read_text()), json.loads(out.read_text())
    assert b["extras"]["report"].pop("digest") == learning_inputs(s).digest()
    a["extras"]["report"].pop("digest")
    assert a == b
    out.unlink()
    with pytest.raises(ScenarioError, match="0 shipped models"):
        pipeline.rekey([str(s.source)], log=lambda _: None)
