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
    on one machine the result is the same run to run. So those are compared to one node and 2 cm."""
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
            ref.report["adaptation"][name]["shares"], abs=0.026)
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
    from tai_drake.learning.pipeline import _code_fingerprint

    def fp(src):
        f = tmp_path / "m.py"
        f.write_text(src)
        return _code_fingerprint(f)

    base = fp("def f(x):\n    return x + 1\n\n\nclass A:\n    n: int = 2\n")
    explained = fp('"""Module."""\n# a comment\ndef f(x):\n    """Why."""\n    return x + 1  # note\n\n\n'
                   'class A:\n    """An A."""\n    n: int = 2\n')
    assert explained == base
    assert fp("def f(x):\n    return x + 2\n\n\nclass A:\n    n: int = 2\n") != base
    assert fp("def f(x):\n    return x + 1\n\n\nclass A:\n    n: int = 3\n") != base
    only_doc = fp('def g():\n    """Only a docstring."""\n')
    assert only_doc != fp("def g():\n    return None\n")
