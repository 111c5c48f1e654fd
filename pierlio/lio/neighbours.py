"""The k nearest map points of each query within a radius, from a hash grid of cubic cells (compiled).

What the plane fit asks of the local map: for each of a scan's few hundred points, its k nearest map points
within ``max_neighbour_distance_m``. scipy's cKDTree answered in ~2 us per query on this VM (~0.5 ms per scan,
most of it per-query overhead) and took 1.5-2.5 ms to build over the ~11k-point map. A grid whose cells are
as wide as the radius finds every point within it among the 27 cells around the query, and is built by one
sort of the cells' keys.

Answers are cKDTree's: distances ascending, a missing neighbour is distance inf and index ``len(points)``;
the points of each cell are kept in their input order, so equal distances come out in index order.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import numpy.typing as npt
from numba import njit

from pierlio.core.errors import ConfigError, NavError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_BITS = 21  # per axis in a cell key: +-2^20 cells of 1.5 m is +-1500 km, beyond any local map
_OFFSET = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1
_MAX_RINGS = 8  # cells searched on each side of the query's: (2 * 8 + 1)^3 offsets at most


@njit(cache=True, nogil=True)
def _key(ix: int, iy: int, iz: int) -> int:
    """One int64 for a cell's three indices."""
    return (((ix + _OFFSET) & _MASK) << (2 * _BITS)) | (((iy + _OFFSET) & _MASK) << _BITS) | ((iz + _OFFSET) & _MASK)


@njit(cache=True, nogil=True)
def _keys(points: FloatArray, inv_cell: float) -> IntArray:
    """Each point's cell key."""
    n = points.shape[0]
    keys = np.empty(n, dtype=np.int64)
    for i in range(n):
        keys[i] = _key(math.floor(points[i, 0] * inv_cell), math.floor(points[i, 1] * inv_cell),
                       math.floor(points[i, 2] * inv_cell))  # fmt: skip
    return keys


@njit(cache=True, nogil=True)
def _group(points: FloatArray, keys: IntArray, order: IntArray) -> tuple[IntArray, IntArray, FloatArray]:
    """(the occupied cells' keys ascending, where each cell's points start in ``order`` (one more entry: the
    end), the points in that order), from ``order`` sorting ``keys`` stably."""
    n = points.shape[0]
    sorted_points = np.empty((n, 3))
    cells = np.empty(n, dtype=np.int64)
    starts = np.empty(n + 1, dtype=np.int64)
    m = 0
    for j in range(n):
        i = order[j]
        sorted_points[j, 0], sorted_points[j, 1], sorted_points[j, 2] = points[i, 0], points[i, 1], points[i, 2]
        if j == 0 or keys[i] != cells[m - 1]:
            cells[m] = keys[i]
            starts[m] = j
            m += 1
    starts[m] = n
    return cells[:m].copy(), starts[: m + 1].copy(), sorted_points


def _build(points: FloatArray, inv_cell: float) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """(the occupied cells' keys ascending, where each cell's points start in the sorted order (one more
    entry: the end), the points' original indices in that order, the points in that order). The cells are
    ordered by key, so neighbouring cells lie near each other in memory; a cell's points keep their index
    order (a stable sort). numpy's stable argsort, not numba's mergesort: 0.44 against 1.17 ms on a 19k-point
    map, where the sort was most of a build."""
    keys = _keys(points, inv_cell)
    order = np.argsort(keys, kind="stable").astype(np.int64)
    cells, starts, sorted_points = _group(points, keys, order)
    return cells, starts, order, sorted_points


@njit(cache=True, nogil=True)
def _gap(c: int, d: int, x: float, cell: float) -> float:
    """How far ``x`` (in cell ``c``) is from cell ``c + d`` along one axis."""
    if d > 0:
        return (c + d) * cell - x
    if d < 0:
        return x - (c + d + 1) * cell
    return 0.0


@njit(cache=True, nogil=True)
def _before(d2: float, i: int, other_d2: float, other_i: int) -> bool:
    """Does (d2, i) come before (other_d2, other_i): nearer, or as near with a lower index?"""
    return d2 < other_d2 or (d2 == other_d2 and i < other_i)


@njit(cache=True, nogil=True)
def _query(
    cells: IntArray, starts: IntArray, order: IntArray, sorted_points: FloatArray, cell: float, offsets: IntArray,
    nearest: IntArray, queries: FloatArray, k: int, radius: float,
) -> tuple[FloatArray, IntArray]:  # fmt: skip
    """The cells around each query are visited nearest first (``offsets``), and a cell farther than the k-th
    best so far is skipped: in a dense map the six nearest are found in the query's own cell."""
    n_q, n = queries.shape[0], sorted_points.shape[0]
    dist = np.full((n_q, k), np.inf)  # squared until the end
    idx = np.full((n_q, k), n, dtype=np.int64)
    r2 = radius * radius
    inv = 1.0 / cell
    for q in range(n_q):
        x, y, z = queries[q, 0], queries[q, 1], queries[q, 2]
        cx, cy, cz = math.floor(x * inv), math.floor(y * inv), math.floor(z * inv)
        found = 0
        for o in range(offsets.shape[0]):
            dx, dy, dz = offsets[o, 0], offsets[o, 1], offsets[o, 2]
            bound = dist[q, k - 1] if found == k else r2
            if nearest[o] * cell * cell > bound:
                break  # this cell and all after it are farther than the k-th best from anywhere in the query's
            gx, gy, gz = _gap(cx, dx, x, cell), _gap(cy, dy, y, cell), _gap(cz, dz, z, cell)
            if gx * gx + gy * gy + gz * gz > bound:
                continue
            key = _key(cx + dx, cy + dy, cz + dz)
            c = np.searchsorted(cells, key)
            if c == cells.shape[0] or cells[c] != key:
                continue
            for j in range(starts[c], starts[c + 1]):
                ex, ey, ez = sorted_points[j, 0] - x, sorted_points[j, 1] - y, sorted_points[j, 2] - z
                d2 = ex * ex + ey * ey + ez * ez
                if d2 >= r2:
                    continue
                i_orig = order[j]
                if found == k and not _before(d2, i_orig, dist[q, k - 1], idx[q, k - 1]):
                    continue
                # Insert into the sorted k best; among equal distances the lower index first.
                slot = min(found, k - 1)
                while slot > 0 and _before(d2, i_orig, dist[q, slot - 1], idx[q, slot - 1]):
                    dist[q, slot], idx[q, slot] = dist[q, slot - 1], idx[q, slot - 1]
                    slot -= 1
                dist[q, slot], idx[q, slot] = d2, i_orig
                found = min(found + 1, k)
        for s in range(found):
            dist[q, s] = math.sqrt(dist[q, s])
    return dist, idx


@functools.cache
def _offsets(rings: int) -> tuple[IntArray, IntArray]:
    """(every cell offset within ``rings``, the squared distance in cells between the nearest points of
    that cell and the query's), ordered by that distance."""
    r = np.arange(-rings, rings + 1)
    grid = np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
    nearest = (np.maximum(np.abs(grid) - 1, 0) ** 2).sum(axis=1)
    order = np.lexsort((np.abs(grid).sum(axis=1), nearest))  # by that distance, then the nearer by steps
    return np.ascontiguousarray(grid[order], dtype=np.int64), np.ascontiguousarray(nearest[order], dtype=np.int64)


class GridIndex:
    """The points (n, 3), finite, in cells of ``cell_m``; queries within a radius up to a few cells."""

    def __init__(self, points: FloatArray, cell_m: float) -> None:
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        if not cell_m > 0 or not math.isfinite(cell_m):
            raise ConfigError(f"grid index: the cell size must be a positive number of metres, got {cell_m}")
        if not np.isfinite(pts.sum()):
            raise NavError("grid index: the points must be finite")
        self.cell_m = float(cell_m)
        self.n = pts.shape[0]
        self._inv = 1.0 / self.cell_m
        self._cells, self._starts, self._order, self._sorted = _build(pts, self._inv)

    def query(self, queries: FloatArray, k: int, distance_upper_bound: float) -> tuple[FloatArray, IntArray]:
        """(distances (m, k) ascending, indices (m, k)) of each query's k nearest points closer than the
        bound (strictly, as cKDTree); inf and ``n`` where fewer were found. A non-finite query finds nothing."""
        q = np.ascontiguousarray(queries, dtype=np.float64).reshape(-1, 3)
        if k < 1:
            raise ConfigError(f"grid index: k must be at least 1, got {k}")
        if not 0 <= distance_upper_bound < math.inf:
            raise ConfigError(f"grid index: the distance bound must be a finite, non-negative number of metres, "
                              f"got {distance_upper_bound}")  # fmt: skip
        rings = max(1, math.ceil(distance_upper_bound * self._inv))
        if rings > _MAX_RINGS:
            raise ConfigError(f"grid index: a bound of {distance_upper_bound} m spans {rings} cells of {self.cell_m} m "
                              f"(at most {_MAX_RINGS}); index with larger cells")  # fmt: skip
        finite = np.asarray(np.isfinite(q).all(axis=1), dtype=np.bool_)
        q = np.where(finite[:, None], q, 0.0)
        dist, idx = _query(self._cells, self._starts, self._order, self._sorted, self.cell_m, *_offsets(rings), q, k,
                           float(distance_upper_bound))  # fmt: skip
        dist[~finite], idx[~finite] = np.inf, self.n
        return dist, idx


def warm_up() -> None:
    """Load (or compile) the kernels for the types the front end passes (see kernels.warm_up)."""
    GridIndex(np.zeros((1, 3)), 1.0).query(np.zeros((1, 3)), 2, 1.0)
