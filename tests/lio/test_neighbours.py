"""The grid index answers as cKDTree does: the same neighbours, in the same order, at the same distances."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pierlio.core.errors import ConfigError, NavError, PierlioError
from pierlio.lio.neighbours import GridIndex


def _scene(rng: np.random.Generator) -> np.ndarray:
    """Surfaces and clutter as a local map holds them: a wall, a floor, piles, scattered points, all
    around negative and positive coordinates (cells on both sides of zero)."""
    wall = np.column_stack([rng.uniform(-20, 20, 3000), np.full(3000, 4.0), rng.uniform(-1, 3, 3000)])
    floor = np.column_stack([rng.uniform(-20, 20, 3000), rng.uniform(-10, 4, 3000), np.full(3000, -2.5)])
    piles = np.concatenate([np.column_stack([x + 0.2 * np.cos(a), -3 + 0.2 * np.sin(a), z])
                            for x in range(-15, 16, 5)
                            for a, z in [(rng.uniform(0, 2 * np.pi, 200), rng.uniform(-2.5, 2.5, 200))]])  # fmt: skip
    clutter = rng.uniform(-25, 25, (500, 3))
    return np.concatenate([wall, floor, piles, clutter])


@pytest.mark.parametrize(
    ("cell_m", "k", "bound_m"), [(1.5, 6, 1.5), (0.5, 6, 1.5), (0.25, 6, 1.9), (1.0, 1, 0.7), (2.0, 12, 3.0)]
)
def test_it_finds_what_the_kd_tree_finds(cell_m: float, k: int, bound_m: float) -> None:
    rng = np.random.default_rng(7)
    points = _scene(rng)
    queries = np.concatenate([points[rng.integers(0, len(points), 300)] + rng.normal(0, 0.1, (300, 3)),
                              rng.uniform(-30, 30, (300, 3))])  # fmt: skip
    want_d, want_i = cKDTree(points).query(queries, k=k, distance_upper_bound=bound_m)
    got_d, got_i = GridIndex(points, cell_m).query(queries, k, bound_m)
    want_d, want_i = want_d.reshape(len(queries), k), want_i.reshape(len(queries), k)
    assert np.array_equal(got_i, want_i)
    assert np.array_equal(np.isinf(got_d), np.isinf(want_d))
    assert np.allclose(got_d[np.isfinite(want_d)], want_d[np.isfinite(want_d)], rtol=0, atol=1e-12)
    assert np.isinf(want_d).any() and np.isfinite(want_d).any()  # both cases were exercised


def test_the_bound_is_strict_and_ties_come_in_index_order() -> None:
    points = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [-1.5, 0, 0], [0.5, 0, 0]])
    dist, idx = GridIndex(points, 1.5).query(np.zeros((1, 3)), 5, 1.5)
    assert idx.tolist() == [[4, 0, 1, 2, 5]]  # the three at 1 m by index; the one at exactly 1.5 m is out
    assert dist[0, :4].tolist() == [0.5, 1.0, 1.0, 1.0] and np.isinf(dist[0, 4])
    _, idx = GridIndex(points, 1.5).query(np.zeros((1, 3)), 3, 1.5)
    assert idx.tolist() == [[4, 0, 1]]  # of a tie at the k-th place, the lower index stays


def test_non_finite_queries_and_an_empty_map_find_nothing() -> None:
    grid = GridIndex(np.array([[0.0, 0, 0], [0.1, 0, 0]]), 1.0)
    dist, idx = grid.query(np.array([[np.nan, 0, 0], [np.inf, 0, 0], [0.0, 0, 0]]), 2, 1.0)
    assert np.isinf(dist[:2]).all() and (idx[:2] == 2).all()
    assert idx[2].tolist() == [0, 1]
    dist, idx = GridIndex(np.zeros((0, 3)), 1.0).query(np.zeros((3, 3)), 4, 1.0)
    assert dist.shape == (3, 4) and np.isinf(dist).all() and (idx == 0).all()


def test_far_from_the_origin_it_still_finds_its_neighbours() -> None:
    # Beyond 2^20 cells the cell keys wrap around: cells alias, and the distance test sorts them out.
    rng = np.random.default_rng(3)
    points = rng.uniform(-5, 5, (2000, 3)) + np.array([3.2e6, -2.9e6, 10.0])
    queries = points[:50] + 0.05
    want_d, want_i = cKDTree(points).query(queries, k=6, distance_upper_bound=1.5)
    got_d, got_i = GridIndex(points, 1.5).query(queries, 6, 1.5)
    assert np.array_equal(got_i, want_i) and np.allclose(got_d, want_d, atol=1e-9)


@pytest.mark.parametrize(
    ("points", "cell_m", "k", "bound_m", "match"),
    [
        (np.zeros((2, 3)), 0.0, 2, 1.0, "cell size"),
        (np.zeros((2, 3)), float("nan"), 2, 1.0, "cell size"),
        (np.array([[0.0, np.nan, 0.0]]), 1.0, 2, 1.0, "points must be finite"),
        (np.zeros((2, 3)), 1.0, 0, 1.0, "k must be"),
        (np.zeros((2, 3)), 1.0, 2, -1.0, "distance bound"),
        (np.zeros((2, 3)), 1.0, 2, float("inf"), "distance bound"),
        (np.zeros((2, 3)), 0.1, 2, 5.0, "larger cells"),
    ],
)
def test_bad_arguments_are_refused(points: np.ndarray, cell_m: float, k: int, bound_m: float, match: str) -> None:
    # A bad setting is a ConfigError; a non-finite map point is bad data, a NavError.
    expected: type[PierlioError] = NavError if "points" in match else ConfigError
    with pytest.raises(expected, match=match):
        GridIndex(points, cell_m).query(np.zeros((1, 3)), k, bound_m)
