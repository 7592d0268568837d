"""The demonstration file format: round trip, and every bad-file case names file, frame and field."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")

from tai_drake.demos.format import (  # noqa: E402
    FORMAT,
    Demonstration,
    DemonstrationError,
    load_demonstration,
    write_demonstration,
)
from tai_drake.poses import matrices_from_pq  # noqa: E402


def _demo(n: int = 40) -> Demonstration:
    rng = np.random.default_rng(0)
    t = np.arange(n) / 30.0
    q = rng.normal(size=(n, 4))
    T = matrices_from_pq(rng.uniform(-1, 1, (n, 3)), q)
    yaw = np.linspace(0, 1, n)
    torso = matrices_from_pq(rng.uniform(-1, 1, (n, 3)), np.column_stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw,
                                                                          np.sin(yaw / 2)]))
    return Demonstration("t", ("a", "b"), {"a": "package://x/a.sdf", "b": "package://x/b.sdf"}, t,
                         {"a": T, "b": T[::-1].copy()}, T.copy(), torso, {"hand": np.full(n, 0.9)},
                         {"source": "unit test", "frame_rate": 30.0})


def _write(tmp_path, doc, name="d.json"):
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


def test_round_trip_keeps_values(tmp_path):
    demo = _demo()
    path = tmp_path / "demo.json"
    write_demonstration(path, demo)
    back, report = load_demonstration(path)
    assert back.object_names == demo.object_names and back.models == demo.models
    assert report.dropouts == ()
    np.testing.assert_allclose(back.times, demo.times, atol=1e-6)
    for n in demo.object_names:
        np.testing.assert_allclose(back.objects[n][:, :3, 3], demo.objects[n][:, :3, 3], atol=1e-5)
        np.testing.assert_allclose(back.objects[n][:, :3, :3], demo.objects[n][:, :3, :3], atol=5e-6)
    np.testing.assert_allclose(back.hand, demo.hand, atol=1e-5)
    np.testing.assert_allclose(back.torso, demo.torso, atol=1e-5)
    np.testing.assert_allclose(back.confidence["hand"], 0.9)
    assert back.meta["source"] == "unit test"
    assert json.loads(path.read_text())["format"] == FORMAT


@pytest.fixture
def doc(tmp_path):
    path = tmp_path / "good.json"
    write_demonstration(path, _demo())
    return json.loads(path.read_text())


def _expect(tmp_path, doc, *words):
    p = _write(tmp_path, doc)
    with pytest.raises(DemonstrationError) as e:
        load_demonstration(p)
    msg = str(e.value)
    assert str(p) in msg
    for w in words:
        assert w in msg, msg
    return e.value


def test_non_monotonic_time(tmp_path, doc):
    doc["times"][7] = doc["times"][6]
    err = _expect(tmp_path, doc, "frame 7", "times", "non-monotonic")
    assert err.frame == 7


def test_nan_value(tmp_path, doc):
    doc["streams"]["hand"][12][0] = float("nan")  # json.dumps writes NaN
    p = _write(tmp_path, doc)
    with pytest.raises(DemonstrationError, match=r"frame 12: streams.hand: .*NaN"):
        load_demonstration(p)


def test_quaternion_norm(tmp_path, doc):
    doc["streams"]["objects"]["b"][3][3:] = [2.0, 0.0, 0.0, 0.0]
    assert isinstance(_expect(tmp_path, doc, "frame 3", "streams.objects.b", "quaternion norm"), DemonstrationError)


def test_near_unit_quaternion_is_normalised(tmp_path, doc):
    doc["streams"]["objects"]["a"][4][3:] = [v * 1.02 for v in doc["streams"]["objects"]["a"][4][3:]]
    demo, report = load_demonstration(_write(tmp_path, doc))
    assert report.normalised == 1
    R = demo.objects["a"][4, :3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)


def test_missing_object_stream(tmp_path, doc):
    del doc["streams"]["objects"]["b"]
    assert isinstance(_expect(tmp_path, doc, "streams.objects.b", "missing object"), DemonstrationError)


def test_unequal_lengths(tmp_path, doc):
    doc["streams"]["hand"] = doc["streams"]["hand"][:-3]
    assert isinstance(_expect(tmp_path, doc, "frame 37", "streams.hand", "unequal length"), DemonstrationError)


def test_unknown_version(tmp_path, doc):
    doc["format"] = "tai_drake.demonstration/9"
    assert isinstance(_expect(tmp_path, doc, "format", "unknown format version"), DemonstrationError)


def test_short_dropout_is_interpolated_and_reported(tmp_path, doc):
    truth = np.array(doc["streams"]["objects"]["a"][10:16], float)
    for i in range(11, 16):
        doc["streams"]["objects"]["a"][i] = None
    demo, report = load_demonstration(_write(tmp_path, doc))
    assert [(d.stream, d.start, d.stop) for d in report.dropouts] == [("a", 11, 16)]
    p = demo.objects["a"][11:16, :3, 3]
    p0, p1 = np.array(doc["streams"]["objects"]["a"][10][:3]), np.array(doc["streams"]["objects"]["a"][16][:3])
    s = (np.arange(11, 16) - 10) / 6.0
    np.testing.assert_allclose(p, p0 + s[:, None] * (p1 - p0), atol=1e-9)
    assert truth.shape == (6, 7)


def test_long_dropout_is_rejected(tmp_path, doc):
    for i in range(20, 26):
        doc["streams"]["torso"][i] = None
    assert isinstance(_expect(tmp_path, doc, "frame 20", "streams.torso", "6 consecutive untracked"), DemonstrationError)


def test_missing_file(tmp_path):
    with pytest.raises(DemonstrationError, match="not found"):
        load_demonstration(tmp_path / "nope.json")
