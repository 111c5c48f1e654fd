"""The local map in L: kiss-icp's voxel hash map, plus a cached array copy and KD-tree for plane fitting.

kiss-icp's map keeps at most ``max_points_per_voxel`` points per voxel (spread at least
voxel_size / sqrt(max_points_per_voxel) apart) and forgets voxels farther than ``max_distance_m`` from
the latest pose, so it stays a bounded neighbourhood of the boat. Registration queries it in C++;
the point-to-plane information needs the map's points in numpy, built once per map update.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from kiss_icp.mapping import VoxelHashMap
from scipy.spatial import cKDTree

from pierlio.core.errors import ConfigError

FloatArray = npt.NDArray[np.float64]


class LocalMap:
    def __init__(
        self, voxel_size_m: float, max_distance_m: float, max_points_per_voxel: int, tree_refresh_updates: int = 1
    ) -> None:
        if voxel_size_m <= 0 or max_distance_m <= voxel_size_m or max_points_per_voxel < 1:
            raise ConfigError(
                f"local map: voxel size {voxel_size_m} m, max distance {max_distance_m} m and "
                f"{max_points_per_voxel} points per voxel (need 0 < voxel < distance, at least one point)"
            )
        if tree_refresh_updates < 1:
            raise ConfigError(f"local map: tree_refresh_updates must be at least 1, got {tree_refresh_updates}")
        self.voxel_size_m = voxel_size_m
        self.voxel_map = VoxelHashMap(voxel_size_m, max_distance_m, max_points_per_voxel)
        self._refresh = tree_refresh_updates
        self._points: FloatArray | None = None
        self._index: tuple[cKDTree, FloatArray] | None = None
        self._updates_since_index = 0

    def empty(self) -> bool:
        return bool(self.voxel_map.empty())

    def update(self, points_B: FloatArray, T_L_B: FloatArray) -> None:
        """Add a registered scan (points in B, placed at T_L_B) and drop voxels far from that pose."""
        self.voxel_map.update(np.asarray(points_B, dtype=np.float64), np.asarray(T_L_B, dtype=np.float64))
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

    def plane_index(self) -> tuple[cKDTree, FloatArray]:
        """A KD-tree and the points it indexes, rebuilt every ``tree_refresh_updates`` map updates: plane
        fitting tolerates a map a scan or two old (the surfaces do not move), and the build is the front
        end's largest numpy cost. Unbalanced and uncompacted: twice as fast to build, the few hundred
        queries per scan barely notice."""
        if self._index is None or self._updates_since_index >= self._refresh:
            points = self.points()
            self._index = (cKDTree(points, leafsize=32, balanced_tree=False, compact_nodes=False), points)
            self._updates_since_index = 0
        return self._index

    def __len__(self) -> int:
        return int(self.points().shape[0])
