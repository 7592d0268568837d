"""RRT-Connect on toy configuration spaces with known free space (no robot needed)."""
import numpy as np
import pytest

from tai_drake.planning.joint_rrt import RrtConfig, densify, rrt_connect, shortcut


def _wall_with_gap(gap_halfwidth: float):
    """Unit-square world [-1, 1]^2 cut by a wall at x in [-0.05, 0.05] with a gap around y = 0.6."""
    def is_free(q):
        if abs(q[0]) < 0.05:
            return abs(q[1] - 0.6) < gap_halfwidth
        return True
    return is_free


def _path_is_free(path, is_free, resolution=0.005):
    return all(is_free(q) for q in densify(path, resolution))


@pytest.mark.parametrize("seed", range(5))
def test_finds_a_path_through_a_gap_and_every_point_on_it_is_free(seed):
    is_free = _wall_with_gap(0.08)
    cfg = RrtConfig(step=0.1, resolution=0.01, max_iterations=3000)
    res = rrt_connect(is_free, np.array([-0.8, -0.5]), np.array([0.8, -0.5]), -np.ones(2), np.ones(2),
                      np.random.default_rng(seed), cfg)
    assert res.path is not None
    np.testing.assert_allclose(res.path[0], [-0.8, -0.5])
    np.testing.assert_allclose(res.path[-1], [0.8, -0.5])
    assert _path_is_free(res.path, is_free)
    # it went through the gap: some point of the path crosses the wall near y = 0.6
    dense = densify(res.path, 0.005)
    crossing = dense[np.abs(dense[:, 0]) < 0.05]
    assert len(crossing) and np.all(np.abs(crossing[:, 1] - 0.6) < 0.08)


def test_same_seed_same_path():
    is_free = _wall_with_gap(0.08)
    run = [rrt_connect(is_free, np.array([-0.8, -0.5]), np.array([0.8, -0.5]), -np.ones(2), np.ones(2),
                       np.random.default_rng(3)).path for _ in range(2)]
    np.testing.assert_array_equal(run[0], run[1])


def test_straight_line_when_free_and_none_when_walled_off():
    free = rrt_connect(lambda q: True, np.zeros(3), np.ones(3), -2 * np.ones(3), 2 * np.ones(3),
                       np.random.default_rng(0))
    assert len(free.path) == 2 and free.iterations == 0
    closed = rrt_connect(_wall_with_gap(0.0), np.array([-0.8, 0.0]), np.array([0.8, 0.0]), -np.ones(2),
                         np.ones(2), np.random.default_rng(0), RrtConfig(max_iterations=300))
    assert closed.path is None and closed.iterations == 300


def test_seven_dimensional_narrow_passage():
    """A 7-D box split by a slab with one small window: the arm-sized problem the planner hands it."""
    def is_free(q):
        if abs(q[0]) < 0.1:
            return bool(np.all(np.abs(q[1:] - 0.5) < 0.6))
        return True
    a, b = np.full(7, -1.0), np.full(7, -1.0)
    a[0], b[0] = -1.5, 1.5
    res = rrt_connect(is_free, a, b, -2 * np.ones(7), 2 * np.ones(7), np.random.default_rng(0),
                      RrtConfig(max_iterations=3000))
    assert res.path is not None and _path_is_free(res.path, is_free, 0.01)


def test_shortcut_keeps_ends_and_never_lengthens():
    is_free = _wall_with_gap(0.1)
    zigzag = np.array([[-0.8, -0.5], [-0.5, 0.5], [-0.3, -0.4], [-0.1, 0.6], [0.1, 0.6], [0.5, -0.5], [0.8, -0.5]])
    assert _path_is_free(zigzag, is_free)
    short = shortcut(zigzag, is_free, np.random.default_rng(0), RrtConfig(resolution=0.01, shortcut_rounds=100))

    def length(p):
        return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))

    np.testing.assert_array_equal(short[0], zigzag[0])
    np.testing.assert_array_equal(short[-1], zigzag[-1])
    assert length(short) < length(zigzag) - 0.5
    assert _path_is_free(short, is_free)
