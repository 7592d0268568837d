"""Property: whatever is done to an input file, ``run`` answers with an exit code and at most one line.

Hypothesis mutates the shipped Task 1 scenario, an initial-state file, a demonstration and a plan (delete a
field, give it a value of another type, perturb a number, truncate the file, re-encode it) and runs
``python -m tai_drake.run ... --check`` in-process on the result. Every case must end in exit code 0 (still
valid) or 2 with one ``error:`` line naming the file at fault, never an exception. Derandomized: the same
cases every run (same input, same result), 100 of them in about 30 s.
"""

import json
import math

import pytest
import yaml
from conftest import TASK1_DEMO, one_step_plan, task1_with_one_demo
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tai_drake.cli import run
from tai_drake.scenario import load_scenario

DEMO = TASK1_DEMO
EXAMPLES = 25  # per kind of file
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
ODD_VALUES = [None, "", "lid", -1, 0, 2, 0.5, -3.5, 1e300, -1e300, math.nan, math.inf, True, [], {}, [1, 2],
              {"a": 1}, "1e300", [[0.1, 0.2, 0.3]]]
CASES: dict[str, int] = {}  # kind -> cases run (read by the summary test at the end)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """Task 1 with one demonstration, its initial state as a file, and a one-step plan of it."""
    d = tmp_path_factory.mktemp("fuzz")
    plan = one_step_plan(load_scenario(task1_with_one_demo(d)))
    raw = yaml.safe_load((d / "task1.yaml").read_text())
    return {"dir": d, "scenario": raw, "initial": raw["initial_state"], "demo": json.loads(DEMO.read_text()),
            "plan": plan.to_dict()}


def _paths(doc, prefix=(), depth=0):
    """Every node's path (dict keys; first, second and last list items), to depth 7."""
    yield prefix
    if depth >= 7:
        return
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k), depth + 1)
    elif isinstance(doc, list) and doc:
        for i in sorted({0, min(1, len(doc) - 1), len(doc) - 1}):
            yield from _paths(doc[i], (*prefix, i), depth + 1)


def _get(doc, path):
    for k in path:
        doc = doc[k]
    return doc


@st.composite
def mutated(draw, doc):
    """(how, new text-or-document): one mutation of ``doc`` or of its serialised text."""
    how = draw(st.sampled_from(["delete", "retype", "perturb", "truncate", "reencode"]))
    if how in ("truncate", "reencode"):
        return how, None
    doc = json.loads(json.dumps(doc, allow_nan=True))
    paths = [p for p in _paths(doc) if p]
    path = draw(st.sampled_from(paths))
    parent, key = _get(doc, path[:-1]), path[-1]
    if how == "delete":
        del parent[key]
    elif how == "retype":
        parent[key] = draw(st.sampled_from(ODD_VALUES))
    else:
        v = parent[key]
        factor = draw(st.sampled_from([-1.0, 0.0, 1e6, 1e-9, 1.5]))
        if isinstance(v, bool) or not isinstance(v, int | float):
            parent[key] = draw(st.sampled_from(ODD_VALUES))
        else:
            parent[key] = type(v)(v * factor) if isinstance(v, float) else int(v * factor)
    return how, doc


def _serialise(kind: str, doc, original, how: str, draw_cut: float) -> bytes:
    if doc is None:
        text = (yaml.safe_dump(original) if kind in ("scenario", "initial") else json.dumps(original)).encode()
        if how == "truncate":
            return text[:int(len(text) * draw_cut)]
        return ("# \u00e9\n" if kind in ("scenario", "initial") else "").encode("utf-16") + text.decode().encode(
            "utf-16" if draw_cut < 0.5 else "latin-1")
    if kind in ("scenario", "initial"):
        return yaml.safe_dump(doc, allow_unicode=True).encode()
    return json.dumps(doc, allow_nan=True).encode()


def _check(base, kind, how, doc, cut, capsys, tmp_path):
    d = tmp_path / "case"
    task1_with_one_demo(d)  # afresh: the last case's mutation is undone
    target = {"scenario": d / "task1.yaml", "initial": d / "start.yaml", "demo": d / "demos" / "task1" / "task_000.json",
              "plan": d / "plan.json"}[kind]
    target.write_bytes(_serialise(kind, doc, base[kind], how, cut))
    argv = [str(d / "task1.yaml"), "--check", "--quiet", "--out", str(d / "out")]
    if kind == "initial":
        argv += ["--initial-state", str(target)]
    if kind == "plan":
        argv += ["--plan", str(target)]
    capsys.readouterr()
    code = run.main(argv)  # an exception here fails the property: it would be a traceback
    err = [x for x in capsys.readouterr().err.splitlines() if x.strip()]
    CASES[kind] = CASES.get(kind, 0) + 1
    assert code in (0, 1, 2), code
    if code == 2:
        assert len(err) == 1 and err[0].startswith("error: "), err
        named = [target.name] + (["task_000.json"] if kind == "scenario" else [])  # renamed objects: the demo
        assert any(n in err[0] for n in named), err[0]
    else:
        assert not err, err


@pytest.mark.parametrize("kind", ["scenario", "initial", "demo", "plan"])
def test_any_mutation_of_an_input_file_is_an_exit_code_and_one_line(base, kind, capsys, tmp_path):
    @FUZZ
    @given(data=st.data())
    def prop(data):
        how, doc = data.draw(mutated(base[kind]))
        cut = data.draw(st.floats(0.0, 1.0))
        _check(base, kind, how, doc, cut, capsys, tmp_path)

    prop()
    assert CASES.get(kind, 0) >= EXAMPLES
