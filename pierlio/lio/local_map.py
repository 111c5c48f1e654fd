"""The local map in L: kiss-icp's voxel hash map, plus a cached array copy and neighbour index for plane fitting.

kiss-icp's map keeps at most ``max_points_per_voxel`` points per voxel (spread at least
voxel_size / sqrt(max_points_per_voxel) apart) and forgets voxels farther than ``max_distance_m`` from
the latest pose, so it stays a bounded neighbourhood of the boat. Registration queries it in C++;
the point-to-plane information needs the map's points in numpy, built once per map update.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from kiss_icp.mapping import VoxelHashMap

from pierlio.core.errors import ConfigError
from pierlio.lio import so3
from pierlio.lio.neighbours import GridIndex

FloatArray = npt.NDArray[np.float64]


class LocalMap:
    def __init__(
        self,
        voxel_size_m: float,
        max_distance_m: float,
        max_points_per_voxel: int,
        tree_refresh_updates: int = 1,
        tree_refresh_change: float = 0.0,
        neighbour_radius_m: float = 1.5,
    ) -> None:
        if voxel_size_m <= 0 or max_distance_m <= voxel_size_m or max_points_per_voxel < 1:
            raise ConfigError(
                f"local map: voxel size {voxel_size_m} m, max distance {max_distance_m} m and "
                f"{max_points_per_voxel} points per voxel (need 0 < voxel < distance, at least one point)"
            )
        if not neighbour_radius_m > 0:
            raise ConfigError(f"local map: neighbour_radius_m must be positive, got {neighbour_radius_m}")
        if tree_refresh_updates < 1:
            raise ConfigError(f"local map: tree_refresh_updates must be at least 1, got {tree_refresh_updates}")
        if not 0.0 <= tree_refresh_change < 1.0:
            raise ConfigError(f"local map: tree_refresh_change must be in [0, 1), got {tree_refresh_change}")
        self.voxel_size_m = voxel_size_m
        self.voxel_map = VoxelHashMap(voxel_size_m, max_distance_m, max_points_per_voxel)
        self._refresh = tree_refresh_updates
        self._refresh_change = tree_refresh_change
        self._radius = neighbour_radius_m
        self._points: FloatArray | None = None
        self._index: tuple[GridIndex, FloatArray] | None = None
        self._updates_since_index = 0

    def empty(self) -> bool:
        return bool(self.voxel_map.empty())

    def update(self, points_B: FloatArray, T_L_B: FloatArray) -> None:
        """Add a registered scan (points in B, placed at T_L_B) and drop voxels far from that pose."""
        self.voxel_map.update(np.asarray(points_B, dtype=np.float64), so3.orthonormalized(T_L_B))
        self._points = None
        self._updates_since_index += 1

    def clear(self) -> None:
        self.voxel_map.clear()
        self._points, self._index = None, None

    def points(self) -> FloatArray:
        """(n, 3) the map's points in L."""
        if self._points is None:
            self._points = np.asarray(self.voxel_map.point_cloud(), dtype=np.float64).reshape(-1, 3)
        return self._points

    def plane_index(self) -> tuple[GridIndex, FloatArray]:
        """A neighbour index (cells of ``neighbour_radius_m``, the plane fit's search radius) and the points
        it indexes. Rebuilt when the map's point count has changed by more than
        ``tree_refresh_change`` of the indexed count, and at least every ``tree_refresh_updates`` map
        updates. Plane fitting tolerates a map a few scans old (the surfaces do not move); what it does
        not tolerate is a young map's index (most planes missing: 0.17 m errors in the first scans), and a
        young map is one whose count still changes."""
        if self._index is None or self._stale(self._index[1].shape[0]):
            points = self.points()
            self._index = (GridIndex(points, self._radius), points)
            self._updates_since_index = 0
        return self._index

    def _stale(self, indexed: int) -> bool:
        """Is an index over ``indexed`` points too old, or has the map's count moved too far from it?"""
        if self._updates_since_index == 0:
            return False
        changed = abs(self.points().shape[0] - indexed) > self._refresh_change * indexed
        return self._updates_since_index >= self._refresh or changed

    def __len__(self) -> int:
        return int(self.points().shape[0])
