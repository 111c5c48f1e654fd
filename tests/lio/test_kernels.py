"""The compiled front-end loops against numpy written straight from their formulas (the specification)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pierlio.lio import kernels, so3
from pierlio.lio.planes import PlaneMatches, PlaneParams, match_planes
from tests.lio.scenes import pose


def _map_and_scan(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A floor, a wall, a noisy box of clutter and a tight cluster of repeated points; a scan over them
    and some points far from anything (no neighbours)."""
    floor = np.column_stack([rng.uniform(-10, 10, 4000), rng.uniform(-10, 10, 4000), rng.normal(0, 0.005, 4000)])
    wall = np.column_stack([rng.uniform(-10, 10, 2000), np.full(2000, 6.0), rng.uniform(0, 4, 2000)])
    clutter = rng.uniform([-3, -3, 0], [3, 3, 3], (1500, 3))
    cluster = np.tile([[8.0, -8.0, 1.0]], (20, 1))
    map_points = np.vstack([floor, wall, clutter, cluster])
    scan = np.vstack([map_points[rng.choice(map_points.shape[0], 600)] + rng.normal(0, 0.02, (600, 3)),
                      rng.uniform(30, 40, (50, 3)), cluster[:5]])  # fmt: skip
    return map_points, scan, np.asarray(pose(0.02, -0.01, 0.05, 0.1, -0.2, 0.05))


def test_the_plane_fit_matches_numpy() -> None:
    rng = np.random.default_rng(11)
    map_points, scan, T = _map_and_scan(rng)
    q_L = scan @ T[:3, :3].T + T[:3, 3]
    params = PlaneParams()
    dist, idx = cKDTree(map_points).query(q_L, k=params.neighbours, distance_upper_bound=1.5)
    found, centroid, normal = kernels.fit_planes(idx, dist, map_points, 0.5, 0.05, 2.0, 1e-3)
    # The reference: every point with all its neighbours, fitted by LAPACK.
    ok = np.isfinite(dist[:, -1]) & (dist[:, 0] <= 0.5)
    nb = map_points[idx[ok]]
    c = nb.mean(axis=1)
    d = nb - c[:, None, :]
    evals, evecs = np.linalg.eigh(np.einsum("mki,mkj->mij", d, d) / params.neighbours)
    lam_min, lam_mid, n = np.maximum(evals[:, 0], 0.0), evals[:, 1], evecs[:, :, 0]
    plane = (np.sqrt(lam_min) <= 0.05) & (lam_mid >= 4.0 * lam_min) & (lam_mid >= 1e-6)
    expected = np.zeros(scan.shape[0], dtype=bool)
    expected[np.flatnonzero(ok)[plane]] = True
    np.testing.assert_array_equal(found, expected)
    assert 200 < found.sum() < ok.sum()  # planes found, clutter and the cluster refused, far points unmatched
    assert not found[-5:].any() and not found[-55:-5].any()
    np.testing.assert_allclose(centroid[found], c[plane], atol=1e-12)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", normal[found], n[plane])), 1.0, atol=1e-9)
    # match_planes keeps exactly these pairs, with their residuals at the pose.
    m = match_planes(scan, T, cKDTree(map_points), map_points, 0.5, params)
    np.testing.assert_array_equal(m.points_B, scan[found])
    np.testing.assert_allclose(m.residual_m, np.einsum("ij,ij->i", q_L[found] - c[plane], normal[found]), atol=1e-12)


def _geman_mcclure(residual_m: np.ndarray, scale_m: float) -> np.ndarray:
    return np.asarray(1.0 / (1.0 + (residual_m / scale_m) ** 2) ** 2)


def _matches(seed: int) -> PlaneMatches:
    rng = np.random.default_rng(seed)
    map_points, scan, T = _map_and_scan(rng)
    return match_planes(scan, T, cKDTree(map_points), map_points, 0.5, PlaneParams())


def test_the_residuals_and_normal_equations_match_the_jacobian() -> None:
    m = _matches(12)
    T = np.asarray(pose(0.03, 0.0, -0.04, 0.12, -0.15, 0.02))
    at = m.at(T, 0.03)
    q_L = m.points_B @ T[:3, :3].T + T[:3, 3]
    r = np.einsum("ij,ij->i", q_L - m.centroid_L, m.normal_L)
    np.testing.assert_allclose(at.residual_m, r, atol=1e-12)
    np.testing.assert_allclose(at.weight, _geman_mcclure(r, 0.03), atol=1e-12)
    J = at.jacobian()
    np.testing.assert_allclose(at.hessian_w, (J * at.weight[:, None]).T @ J, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(at.gradient_w, J.T @ (at.weight * at.residual_m), rtol=1e-12, atol=1e-12)
    none = PlaneMatches.none(10)
    assert np.all(none.hessian_w == 0.0) and np.all(none.gradient_w == 0.0)


def test_the_localizability_matches_its_formula() -> None:
    m = _matches(13)
    rng = np.random.default_rng(1)
    axes_r, axes_t = (np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(2))
    got = kernels.localizability(m.points_B, m.normal_L, m.R_L_B, m.weight, axes_r, axes_t, 0.2)
    J = m.jacobian()
    moments = J[:, :3] / np.linalg.norm(J[:, :3], axis=1, keepdims=True)
    expected = []
    for c, axes in ((moments, axes_r), (J[:, 3:], axes_t)):
        along = np.abs(c @ axes)
        expected.append(m.weight @ np.where(along > 0.2, along, 0.0))
    np.testing.assert_allclose(got, np.concatenate(expected), rtol=1e-12)


@pytest.mark.parametrize("ordered", [True, False])
def test_the_deskew_blend_matches_per_point_interpolation(ordered: bool) -> None:
    rng = np.random.default_rng(14)
    n, gaps = 5000, 20
    t0, t1 = 1_700_000_000_000_000_000, 1_700_000_000_100_000_000
    time_ns = np.sort(rng.integers(t0, t1 + 1, n)) if ordered else rng.integers(t0, t1 + 1, n)
    time_ns[:2] = [t0, t1]
    points = rng.uniform(-50, 50, (n, 3))
    A = np.stack([so3.exp_so3(rng.normal(0, 0.05, 3)) for _ in range(gaps + 1)])
    offset = rng.normal(0, 0.3, (gaps + 1, 3))
    got = kernels.blend(points, time_ns, t0, t1, A, offset)
    u = (time_ns - t0) * (gaps / (t1 - t0))
    j = np.minimum(u.astype(np.int64), gaps - 1)
    f = (u - j)[:, None]
    a = np.einsum("nij,nj->ni", A[j], points) + offset[j]
    b = np.einsum("nij,nj->ni", A[j + 1], points) + offset[j + 1]
    np.testing.assert_allclose(got, a + f * (b - a), atol=1e-9)
    np.testing.assert_allclose(got[0], A[0] @ points[0] + offset[0], atol=1e-9)  # the ends land on their knots
    np.testing.assert_allclose(got[1], A[-1] @ points[1] + offset[-1], atol=1e-9)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_range_crop_matches_numpy_and_drops_non_finite_points(dtype: type) -> None:
    rng = np.random.default_rng(15)
    xyz: np.ndarray = rng.uniform(-80, 80, (3000, 3)).astype(dtype)
    xyz[:5] = [[np.nan, 0, 0], [0, np.inf, 0], [0, 0, -np.inf], [0.3, 0.2, 0.1], [59.9, 0, 0]]
    keep, kept = kernels.within_range(xyz, 1.0, 60.0)
    r2 = np.einsum("ij,ij->i", xyz.astype(np.float64), xyz.astype(np.float64))
    expected = (r2 >= 1.0) & (r2 <= 3600.0)
    np.testing.assert_array_equal(keep, expected)
    assert not keep[:4].any() and keep[4]
    assert kept.dtype == np.float64
    np.testing.assert_array_equal(kept, xyz[expected].astype(np.float64))
