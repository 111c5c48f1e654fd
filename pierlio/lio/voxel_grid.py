"""One point per voxel, the first that falls in it (compiled): kiss-icp's ``voxel_down_sample``, faster.

The front end voxelizes every sweep twice (the map's share of a voxel, then 1.5 voxels for ICP). kiss-icp's
function took ~0.3 ms on a 15k-point up20 sweep on this VM (its best of 500), of which ~30 us is copying the
points into its vector type and much of the rest a fresh 1.3 MB hash table per call; this takes ~0.13 ms.

The answer is kiss-icp's, in kiss-icp's order. A point's voxel is ``floor(p / voxel_size)`` per axis (a
division, as there, so a point on a voxel face lands where kiss-icp puts it); each occupied voxel keeps the
first point that fell in it; and the voxels come out in the order of kiss-icp's table (tsl::robin_map with
its voxel hash, reserved for every point: the next power of two at or above twice their number, robin-hood
insertion). The order is not cosmetic: the local map keeps the first ``max_points_per_voxel`` points it is
given in each voxel, so another order is another map, and another trajectory. kiss-icp's table would grow,
and reorder, only after a probe of 128 buckets, which its half-empty table does not reach on sweeps.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from pierlio.core.errors import ConfigError, NavError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

# Voxel indices are kept in 21 bits each of one int64 key: +-2^20 voxels (+-210 km at 0.2 m), far beyond any
# range a sweep is cropped to. kiss-icp casts them to 32-bit ints, which agree with these inside that range.
_BITS = 21
_LIMIT = float(1 << (_BITS - 1))
_U32 = 0xFFFFFFFF


@njit(cache=True, nogil=True)
def _kiss_hash(ix: int, iy: int, iz: int) -> int:
    """kiss-icp's std::hash of a voxel: the indices as uint32, times three primes, xor-ed, in 32 bits."""
    return (((ix & _U32) * 73856093) ^ ((iy & _U32) * 19349669) ^ ((iz & _U32) * 83492791)) & _U32


@njit(cache=True, nogil=True)
def _first_per_voxel(points: FloatArray, voxel_m: float) -> IntArray:
    """Indices of the kept points in kiss-icp's table order; [-1] when a voxel index is out of range."""
    n = points.shape[0]
    buckets = 1
    while buckets < 2 * n:
        buckets *= 2
    mask = buckets - 1
    key = np.empty(buckets, dtype=np.int64)
    owner = np.empty(buckets, dtype=np.int32)
    dist = np.full(buckets, -1, dtype=np.int32)  # from the key's home bucket; -1: empty
    off, kept = 1 << (_BITS - 1), 0
    for i in range(n):
        fx, fy, fz = points[i, 0] / voxel_m, points[i, 1] / voxel_m, points[i, 2] / voxel_m
        if not (abs(fx) < _LIMIT and abs(fy) < _LIMIT and abs(fz) < _LIMIT):
            return np.full(1, -1, dtype=np.int64)  # also NaN, which fails every comparison
        ix, iy, iz = math.floor(fx), math.floor(fy), math.floor(fz)
        k = ((ix + off) << (2 * _BITS)) | ((iy + off) << _BITS) | (iz + off)
        b, d = _kiss_hash(ix, iy, iz) & mask, 0
        while d <= dist[b] and key[b] != k:
            b, d = (b + 1) & mask, d + 1
        if d <= dist[b]:
            continue  # the voxel is held
        # Robin hood: take the bucket from an entry nearer its home, and carry that one on.
        k_c, o_c, d_c = k, i, d
        while dist[b] >= 0:
            if d_c > dist[b]:
                k_c, key[b] = key[b], k_c
                o_c, owner[b] = owner[b], o_c
                d_c, dist[b] = dist[b], d_c
            b, d_c = (b + 1) & mask, d_c + 1
        key[b], owner[b], dist[b] = k_c, o_c, d_c
        kept += 1
    out = np.empty(kept, dtype=np.int64)
    j = 0
    for b in range(buckets):
        if dist[b] >= 0:
            out[j] = owner[b]
            j += 1
    return out


def voxel_down_sample(points: npt.ArrayLike, voxel_m: float) -> FloatArray:
    """(m, 3) float64: the first point of ``points`` (n, 3) in each voxel of side ``voxel_m``."""
    if not (math.isfinite(voxel_m) and voxel_m > 0.0):
        raise ConfigError(f"voxel size must be a positive number of metres, got {voxel_m}")
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise NavError(f"points to voxelize must be an (n, 3) array, got shape {pts.shape}")
    index = _first_per_voxel(pts, float(voxel_m))
    if index.shape[0] == 1 and index[0] < 0:
        raise NavError(
            f"a point is not finite or lies beyond {_LIMIT:.0f} voxels of {voxel_m} m from the origin; "
            "such points must be dropped before voxelization"
        )
    return pts[index]


def warm_up() -> None:
    """Load (or compile) the kernel for the argument types the front end passes."""
    voxel_down_sample(np.zeros((0, 3)), 1.0)
