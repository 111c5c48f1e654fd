"""Our voxel down-sampling answers as kiss-icp's does: the same voxels, each with its first point, in the same
order (the order decides which points the local map keeps)."""

from __future__ import annotations

import numpy as np
import pytest
from kiss_icp.voxelization import voxel_down_sample as kiss_voxel_down_sample

from pierlio.core.errors import ConfigError, NavError
from pierlio.lio.voxel_grid import voxel_down_sample


def _kiss(points: np.ndarray, voxel_m: float) -> np.ndarray:
    return np.asarray(kiss_voxel_down_sample(np.asarray(points, dtype=np.float64), voxel_m)).reshape(-1, 3)


def _sweep(rng: np.random.Generator, n: int) -> np.ndarray:
    """Points spread like a sweep's: dense near the sensor, on both sides of every axis, with runs of
    consecutive points in one voxel (as a laser's successive returns fall)."""
    r = rng.exponential(8.0, n) + 1.0
    az, el = rng.uniform(-np.pi, np.pi, n), rng.uniform(-0.26, 0.26, n)
    pts = np.column_stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)])
    return np.repeat(pts, rng.integers(1, 4, n), axis=0)


@pytest.mark.parametrize("voxel_m", [0.05, 0.2, 0.3, 1.0, 1.5, 7.0])
@pytest.mark.parametrize("n", [1, 2, 500, 20_000])
def test_it_keeps_the_voxels_and_points_kiss_icp_keeps(voxel_m: float, n: int) -> None:
    pts = _sweep(np.random.default_rng(n), n)
    assert np.array_equal(voxel_down_sample(pts, voxel_m), _kiss(pts, voxel_m))


def test_each_voxel_keeps_its_first_point_and_points_on_a_face_go_where_kiss_icp_puts_them() -> None:
    pts = np.array([[0.1, 0.1, 0.1], [0.15, 0.1, 0.1], [0.2, 0.0, 0.0], [-0.2, 0.0, 0.0], [0.4, 0.0, 0.0],
                    [0.6000000000000001, 0.0, 0.0], [0.6, 0.0, 0.0], [-1e-300, 0.0, 0.0]])  # fmt: skip
    got = voxel_down_sample(pts, 0.2)
    assert np.array_equal(got, _kiss(pts, 0.2))
    assert [0.15, 0.1, 0.1] not in got.tolist()  # the voxel's second point
    assert [0.2, 0.0, 0.0] in got.tolist()  # 0.2 / 0.2 is exactly 1: the next voxel


def test_the_output_is_the_same_on_every_call_and_not_in_input_order() -> None:
    pts = _sweep(np.random.default_rng(3), 5000)
    a, b = voxel_down_sample(pts, 0.2), voxel_down_sample(pts.copy(), 0.2)
    assert np.array_equal(a, b)
    # The table's order scatters the voxels: a map filling each voxel from the first points it is given
    # would otherwise fill it ring by ring.
    first_index = {tuple(p): i for i, p in reversed(list(enumerate(pts.tolist())))}
    order = np.array([first_index[tuple(p)] for p in a.tolist()])
    assert not np.all(np.diff(order) > 0)


def test_a_grid_of_occupied_voxels_in_any_input_order() -> None:
    grid = np.stack(np.meshgrid(np.arange(40), np.arange(-20, 20), np.arange(20), indexing="ij"), -1)
    pts = (grid.reshape(-1, 3) + 0.5) * 0.2  # 32 000 voxels, one point each: long runs of colliding hashes
    for ordered in (pts, pts[::-1], pts[np.random.default_rng(1).permutation(len(pts))]):
        assert np.array_equal(voxel_down_sample(ordered, 0.2), _kiss(ordered, 0.2))


def test_float32_and_non_contiguous_input_and_an_empty_sweep() -> None:
    pts = _sweep(np.random.default_rng(5), 3000)
    as32 = pts.astype(np.float32)
    assert np.array_equal(voxel_down_sample(as32, 0.3), _kiss(as32, 0.3))
    wide = np.column_stack([pts, np.ones(len(pts))])[:, :3]  # a strided view
    assert np.array_equal(voxel_down_sample(wide, 0.3), _kiss(pts, 0.3))
    assert voxel_down_sample(np.zeros((0, 3)), 0.3).shape == (0, 3)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e9])
def test_a_point_without_a_voxel_is_an_error_not_a_wrong_voxel(bad: float) -> None:
    pts = np.array([[0.0, 0.0, 0.0], [1.0, bad, 0.0]])
    with pytest.raises(NavError, match="not finite or lies beyond"):
        voxel_down_sample(pts, 0.2)


@pytest.mark.parametrize("shape", [(12,), (3, 4), (2, 3, 3)])
def test_points_not_in_rows_of_three_are_an_error_not_reshaped(shape: tuple[int, ...]) -> None:
    with pytest.raises(NavError, match=r"\(n, 3\) array"):
        voxel_down_sample(np.zeros(shape), 0.2)


@pytest.mark.parametrize("voxel_m", [0.0, -0.2, np.nan, np.inf])
def test_a_voxel_size_that_is_not_a_positive_length_is_a_setting_error(voxel_m: float) -> None:
    with pytest.raises(ConfigError, match="voxel size"):
        voxel_down_sample(np.zeros((3, 3)), voxel_m)
