"""The front end's per-point loops, compiled (numba): the plane fit of every matched scan point, the
residuals, weights and normal equations of the point-to-plane matches, the localizability count, the deskew
blend and the range crop of a sweep. (The map's neighbour search is compiled too, in ``neighbours``, and the
small fixed-size maths in ``fixed_size``; ``warm_up`` loads all three.)

They were numpy already, but on arrays of a few hundred rows (the matches) numpy's fixed cost per call is most
of the time: fitting 230 points cost 1.25 ms per scan on top of the KD-tree query, in ~50 array calls of 20-30
us each; the same arithmetic in one compiled pass takes microseconds. Over a 28k-point sweep (the deskew
blend, the crop) one pass per point replaces several memory-bound passes and their temporaries.

Their specification is LAPACK for the eigen solution and numpy written from the same formulas for the rest
(``PlaneMatches.jacobian``, the references in tests/lio/test_kernels.py): the tests hold the kernels to
rounding (1e-9 to 1e-12).

``cache=True`` stores the machine code beside this file (or in numba's user cache where the package is not
writable): the first run on a fresh machine compiles for about 16 s (with ``neighbours`` and ``fixed_size``), later
runs load it.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from pierlio.lio import fixed_size, neighbours, voxel_grid

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@njit(cache=True, nogil=True)
def smallest_eigen(
    c00: float, c11: float, c22: float, c01: float, c02: float, c12: float
) -> tuple[float, float, float, float, float]:
    """(smallest eigenvalue, middle eigenvalue, unit eigenvector of the smallest) of one symmetric 3x3
    matrix, in closed form (LAPACK spends microseconds per matrix, and a scan has hundreds).

    Eigenvalues by the trigonometric solution of the characteristic cubic; the eigenvector as the largest
    cross product of two rows of C - lambda_min I (those rows span the other two eigenvectors). Accurate
    when lambda_min is separated from lambda_mid, which the plane test requires anyway. With all three
    eigenvalues equal (a cluster of one repeated point) any angle will do."""
    q = (c00 + c11 + c22) / 3.0
    p1 = c01 * c01 + c02 * c02 + c12 * c12
    d0, d1, d2 = c00 - q, c11 - q, c22 - q
    p = math.sqrt(max((d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1) / 6.0, 0.0))
    det = d0 * (d1 * d2 - c12 * c12) - c01 * (c01 * d2 - c12 * c02) + c02 * (c01 * c12 - d1 * c02)
    phi = 0.0
    if p > 1e-12:
        phi = math.acos(min(max(det / (2.0 * p**3), -1.0), 1.0)) / 3.0
    lam_max = q + 2.0 * p * math.cos(phi)
    lam_min = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    lam_mid = 3.0 * q - lam_max - lam_min
    # Rows of C - lam_min I; the largest of their three cross products is the eigenvector.
    r0 = (c00 - lam_min, c01, c02)
    r1 = (c01, c11 - lam_min, c12)
    r2 = (c02, c12, c22 - lam_min)
    best, bx, by, bz = -1.0, 0.0, 0.0, 0.0
    for a, b in ((r0, r1), (r0, r2), (r1, r2)):
        x = a[1] * b[2] - a[2] * b[1]
        y = a[2] * b[0] - a[0] * b[2]
        z = a[0] * b[1] - a[1] * b[0]
        n = math.sqrt(x * x + y * y + z * z)
        if n > best:
            best, bx, by, bz = n, x, y, z
    s = 1.0 / max(best, 1e-300)
    return max(lam_min, 0.0), lam_mid, bx * s, by * s, bz * s


@njit(cache=True, nogil=True)
def fit_planes(
    idx: IntArray,
    dist: FloatArray,
    map_points: FloatArray,
    max_distance_m: float,
    max_rms_m: float,
    min_spread_ratio: float,
    min_spread_m: float,
) -> tuple[BoolArray, FloatArray, FloatArray]:
    """For each placed scan point, given its k nearest map points (``idx``, ``dist`` (n, k) as a KD-tree
    query returns them, a missing neighbour at infinite distance): (found a plane, centroid, unit normal).
    A plane needs all k neighbours found, the nearest within ``max_distance_m``, a patch thinner than
    ``max_rms_m`` and spread in two directions (see ``planes.match_planes``)."""
    n, k = idx.shape
    ok = np.zeros(n, dtype=np.bool_)
    centroid = np.zeros((n, 3))
    normal = np.zeros((n, 3))
    for i in range(n):
        if not (math.isfinite(dist[i, k - 1]) and dist[i, 0] <= max_distance_m):
            continue
        cx = cy = cz = 0.0
        for j in range(k):
            m = idx[i, j]
            cx += map_points[m, 0]
            cy += map_points[m, 1]
            cz += map_points[m, 2]
        cx, cy, cz = cx / k, cy / k, cz / k
        s00 = s11 = s22 = s01 = s02 = s12 = 0.0
        for j in range(k):
            m = idx[i, j]
            x, y, z = map_points[m, 0] - cx, map_points[m, 1] - cy, map_points[m, 2] - cz
            s00 += x * x
            s11 += y * y
            s22 += z * z
            s01 += x * y
            s02 += x * z
            s12 += y * z
        lam_min, lam_mid, nx, ny, nz = smallest_eigen(s00 / k, s11 / k, s22 / k, s01 / k, s02 / k, s12 / k)
        thin = math.sqrt(lam_min) <= max_rms_m
        spread = lam_mid >= min_spread_ratio * min_spread_ratio * lam_min and lam_mid >= min_spread_m * min_spread_m
        if not (thin and spread):
            continue
        ok[i] = True
        centroid[i, 0], centroid[i, 1], centroid[i, 2] = cx, cy, cz
        normal[i, 0], normal[i, 1], normal[i, 2] = nx, ny, nz
    return ok, centroid, normal


@njit(cache=True, nogil=True)
def blend(
    points: FloatArray, time_ns: IntArray, t0_ns: int, t1_ns: int, A: FloatArray, offset: FloatArray
) -> FloatArray:
    """(n, 3) each point moved by the affine maps of the two knots around its time, blended linearly:
    (1 - f) (A_j p + o_j) + f (A_j+1 p + o_j+1), with ``A`` (g + 1, 3, 3) and ``offset`` (g + 1, 3) at g + 1
    knots evenly spread over [t0, t1] (see ``deskew.deskew``)."""
    gaps = A.shape[0] - 1
    scale = gaps / max(t1_ns - t0_ns, 1)
    out = np.empty((points.shape[0], 3))
    for i in range(points.shape[0]):
        u = (time_ns[i] - t0_ns) * scale
        j = min(int(u), gaps - 1)
        f = u - j
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        for r in range(3):
            a = A[j, r, 0] * x + A[j, r, 1] * y + A[j, r, 2] * z + offset[j, r]
            b = A[j + 1, r, 0] * x + A[j + 1, r, 1] * y + A[j + 1, r, 2] * z + offset[j + 1, r]
            out[i, r] = a + f * (b - a)
    return out


@njit(cache=True, nogil=True)
def plane_residuals(
    points_B: FloatArray, centroid_L: FloatArray, normal_L: FloatArray, T_L_B: FloatArray, scale_m: float
) -> tuple[FloatArray, FloatArray]:
    """(signed point-to-plane residual n_L . (T_L_B p - c), its Geman-McClure weight at ``scale_m``) per
    point-plane pair: 1 at zero, 1/4 at one scale, ~0 for a far outlier."""
    n = points_B.shape[0]
    residual = np.empty(n)
    weight = np.empty(n)
    for i in range(n):
        r = 0.0
        for a in range(3):
            q = T_L_B[a, 0] * points_B[i, 0] + T_L_B[a, 1] * points_B[i, 1] + T_L_B[a, 2] * points_B[i, 2]
            r += (q + T_L_B[a, 3] - centroid_L[i, a]) * normal_L[i, a]
        residual[i] = r
        u = r / scale_m
        weight[i] = 1.0 / (1.0 + u * u) ** 2
    return residual, weight


@njit(cache=True, nogil=True)
def _jacobian_row(
    points_B: FloatArray, normal_L: FloatArray, R_L_B: FloatArray, i: int
) -> tuple[float, float, float, float, float, float]:
    """Pair i's row J = [(p x n_B)^T, n_B^T], n_B = R_L_B^T n_L."""
    nx = R_L_B[0, 0] * normal_L[i, 0] + R_L_B[1, 0] * normal_L[i, 1] + R_L_B[2, 0] * normal_L[i, 2]
    ny = R_L_B[0, 1] * normal_L[i, 0] + R_L_B[1, 1] * normal_L[i, 1] + R_L_B[2, 1] * normal_L[i, 2]
    nz = R_L_B[0, 2] * normal_L[i, 0] + R_L_B[1, 2] * normal_L[i, 1] + R_L_B[2, 2] * normal_L[i, 2]
    px, py, pz = points_B[i, 0], points_B[i, 1], points_B[i, 2]
    return py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx, nx, ny, nz


@njit(cache=True, nogil=True)
def plane_normal_equations(
    points_B: FloatArray, normal_L: FloatArray, R_L_B: FloatArray, weight: FloatArray, residual: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(sum w J^T J (6, 6), sum w r J (6,)) over the pairs, J = [(p x n_B)^T, n_B^T] with n_B = R_L_B^T n_L
    (``planes.PlaneMatches.jacobian``'s rows)."""
    H = np.zeros((6, 6))
    g = np.zeros(6)
    J = np.empty(6)
    for i in range(points_B.shape[0]):
        J[0], J[1], J[2], J[3], J[4], J[5] = _jacobian_row(points_B, normal_L, R_L_B, i)
        w = weight[i]
        wr = w * residual[i]
        for a in range(6):
            wa = w * J[a]
            g[a] += wr * J[a]
            for b in range(a, 6):
                H[a, b] += wa * J[b]
    for a in range(6):
        for b in range(a):
            H[a, b] = H[b, a]
    return H, g


@njit(cache=True, nogil=True)
def localizability(
    points_B: FloatArray,
    normal_L: FloatArray,
    R_L_B: FloatArray,
    weight: FloatArray,
    rotation_axes: FloatArray,
    translation_axes: FloatArray,
    alignment_min: float,
) -> FloatArray:
    """(6,) per principal axis (columns of the two (3, 3) blocks' axes): the weighted sum of |c . d| over
    the pairs whose |c . d| exceeds ``alignment_min``, c the unit moment (p x n_B) / |p x n_B| for a
    rotation axis and n_B for a translation axis (see ``degeneracy.analyse``)."""
    out = np.zeros(6)
    for i in range(points_B.shape[0]):
        mx, my, mz, nx, ny, nz = _jacobian_row(points_B, normal_L, R_L_B, i)
        s = 1.0 / max(math.sqrt(mx * mx + my * my + mz * mz), 1e-9)
        mx, my, mz = mx * s, my * s, mz * s
        w = weight[i]
        for a in range(3):
            along = abs(mx * rotation_axes[0, a] + my * rotation_axes[1, a] + mz * rotation_axes[2, a])
            if along > alignment_min:
                out[a] += w * along
            along = abs(nx * translation_axes[0, a] + ny * translation_axes[1, a] + nz * translation_axes[2, a])
            if along > alignment_min:
                out[3 + a] += w * along
    return out


@njit(cache=True, nogil=True)
def within_range(xyz: FloatArray, min_range_m: float, max_range_m: float) -> tuple[BoolArray, FloatArray]:
    """(which points lie within [min, max] range of the origin, those points (m, 3) as float64): one pass
    over a sweep. A non-finite point fails both comparisons and is dropped."""
    n = xyz.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    lo, hi = min_range_m * min_range_m, max_range_m * max_range_m
    m = 0
    for i in range(n):
        r2 = float(xyz[i, 0]) ** 2 + float(xyz[i, 1]) ** 2 + float(xyz[i, 2]) ** 2
        if r2 >= lo and r2 <= hi:
            keep[i] = True
            m += 1
    kept = np.empty((m, 3))
    j = 0
    for i in range(n):
        if keep[i]:
            kept[j, 0], kept[j, 1], kept[j, 2] = xyz[i, 0], xyz[i, 1], xyz[i, 2]
            j += 1
    return keep, kept


def warm_up() -> None:
    """Load (or, on a fresh machine, compile) every kernel for the argument types the front end passes.
    The first call into numba costs ~0.6 s of its own start-up even with the machine code cached; an
    estimator pays it when it is built, as kiss-icp pays its own set-up, not inside its first scan."""
    z3, z1 = np.zeros((0, 3)), np.zeros(0)
    within_range(z3, 0.0, 1.0)
    within_range(z3.astype(np.float32), 0.0, 1.0)  # sweeps decoded as float32
    fit_planes(np.zeros((0, 6), dtype=np.int64), np.zeros((0, 6)), z3, 1.0, 1.0, 1.0, 1.0)
    blend(z3, np.zeros(0, dtype=np.int64), 0, 1, np.zeros((2, 3, 3)), np.zeros((2, 3)))
    plane_residuals(z3, z3, z3, np.eye(4), 1.0)
    plane_normal_equations(z3, z3, np.eye(3), z1, z1)
    localizability(z3, z3, np.eye(3), z1, np.eye(3), np.eye(3), 0.5)
    neighbours.warm_up()
    fixed_size.warm_up()
    voxel_grid.warm_up()
