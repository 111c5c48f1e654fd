"""Map keyframes and loop closure: a place seen again after a while is registered against what was seen there.

Keyframe clouds are stored voxelized in their base frame; a candidate is an old keyframe within
``search_radius_m`` of the current pose, at least ``min_time_gap_s`` older and at least ``min_path_m`` back
along the path: a loop closes a loop. (Without the path, a boat holding station closed a loop to its own
recent keyframes every 5 s: each ICP answer, drawn toward the current estimate it starts from, tied the
estimate to itself, and 53 of them in 220 s let it walk 0.09 m from a steady scan-to-map registration, which
alone held it within 0.04 m. The local map already holds what is seen from where the boat stays.
hdl_graph_slam's ``accum_distance_thresh`` is the same rule.) The path is measured between positions at least
``path_step_m`` apart: summed keyframe to keyframe, the heave of a boat holding station in 30 cm waves
(a keyframe every second, by rotation, each ~0.16 m off the last) added up to 8 m in 48 s, and it closed a
loop to its own keyframes every 5 s again. Nor is a loop closed again from where the last one was until the
path has grown: back at its start and holding station there, the boat closed a loop to its first keyframes
every 5 s, each re-solving the whole run (64 loops in 320 s, the scans that closed them taking up to 0.5 s).
The current keyframe is registered (kiss-icp's ICP, from the current estimate) against a submap of the
candidate and its neighbours placed at their optimized poses; it is accepted when most of its points land on
that submap and the correction is plausible. The same store gives the output map with the final poses.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from kiss_icp.mapping import VoxelHashMap
from kiss_icp.registration import Registration

from pierlio.lio import so3
from pierlio.lio.config import KeyframeParams, LoopParams
from pierlio.lio.neighbours import GridIndex
from pierlio.lio.registration import FrontendParams
from pierlio.lio.voxel_grid import voxel_down_sample

FloatArray = np.ndarray

_INLIER_M = 0.3  # a registered point this near a submap point lands on it


@dataclass(frozen=True)
class StoredKeyframe:
    k: int
    t_ns: int
    points_B: FloatArray
    path_m: float  # the path's length up to here (``LoopCloser.consider``)


class LoopCloser:
    def __init__(self, params: LoopParams, keyframes: KeyframeParams, frontend: FrontendParams) -> None:
        self.params, self.kf, self.frontend = params, keyframes, frontend
        self.stored: list[StoredKeyframe] = []
        self._icp = Registration(100, 1e-4, frontend.max_threads)
        self._since_search = 0
        self._path_vertex: FloatArray | None = None  # where the path was last extended
        self._path_at_loop: float | None = None  # the path's length at the last verified loop

    def consider(self, k: int, t_ns: int, points_B: FloatArray, p_L: FloatArray) -> None:
        """Store a keyframe's cloud in its base frame (voxelized for memory; the map and loop registration need
        no more), and the path's length to its first estimated position ``p_L``: extended only once the boat
        is ``path_step_m`` from where it was last extended, so that jitter in place is not travel. Its pose is
        not stored: it is read back from the smoother, as the graph keeps learning it."""
        p = np.array(p_L, dtype=np.float64).reshape(3)
        path_m = self.stored[-1].path_m if self.stored else 0.0
        if self._path_vertex is None:
            self._path_vertex = p
        elif (step := float(np.linalg.norm(p - self._path_vertex))) >= self.params.path_step_m:
            path_m += step
            self._path_vertex = p
        cloud = voxel_down_sample(points_B, self.kf.map_voxel_m)
        self.stored.append(StoredKeyframe(k, t_ns, cloud, path_m))

    def search(
        self,
        k: int,
        points_B: FloatArray,
        T_L_B: FloatArray,
        poses_of: Callable[[list[int]], dict[int, FloatArray]],
    ) -> tuple[int, FloatArray, FloatArray] | None:
        """(i, T_i_k, cov6) of a verified loop from keyframe k, or None; ``poses_of(keys)`` gives the current
        estimate of those keyframes that the smoother holds (asked only for the stored keyframes old enough to
        be candidates, and only when a search is due: it costs a smoother query per keyframe)."""
        p = self.params
        self._since_search += 1
        if not p.enabled or self._since_search < p.every_n_keyframes or not self.stored:
            return None
        now_ns, now_m = self.stored[-1].t_ns, self.stored[-1].path_m
        if self._path_at_loop is not None and now_m <= self._path_at_loop:
            return None  # no second loop from where the last one was closed until the boat has moved on
        aged = [
            s for s in self.stored if (now_ns - s.t_ns) / 1e9 >= p.min_time_gap_s and now_m - s.path_m >= p.min_path_m
        ]
        if not aged:
            return None
        poses = poses_of([s.k for s in aged])
        old = [s for s in aged if s.k in poses]
        if not old:
            return None
        distances = [float(np.linalg.norm(poses[s.k][:3, 3] - T_L_B[:3, 3])) for s in old]
        best = int(np.argmin(distances))
        if distances[best] > p.search_radius_m:
            return None
        self._since_search = 0
        candidate = old[best]
        index = next(n for n, s in enumerate(self.stored) if s.k == candidate.k)
        lo, hi = max(0, index - p.submap_keyframes), min(len(self.stored), index + p.submap_keyframes + 1)
        neighbours = [s for s in self.stored[lo:hi] if s.k in poses]
        submap = np.vstack([_apply(poses[s.k], s.points_B) for s in neighbours])
        source = voxel_down_sample(points_B, self.kf.map_voxel_m * 2)
        voxel_map = VoxelHashMap(self.kf.map_voxel_m * 2, 1e9, 20)
        voxel_map.add_points(submap)
        T = np.asarray(self._icp.align_points_to_map(source, voxel_map, T_L_B, 1.0, 0.3), dtype=np.float64)
        correction = so3.inverse(T_L_B) @ T
        if float(np.linalg.norm(correction[:3, 3])) > p.max_correction_m:
            return None
        distance, _ = GridIndex(submap, _INLIER_M).query(_apply(T, source), 1, _INLIER_M)
        if float(np.mean(np.isfinite(distance))) < p.min_inlier_share:
            return None
        T_i_k = so3.inverse(poses[candidate.k]) @ T
        self._path_at_loop = now_m
        sigma_rot, sigma_pos = 0.005 * p.sigma_scale, 0.03 * p.sigma_scale
        return candidate.k, T_i_k, np.diag([sigma_rot**2] * 3 + [sigma_pos**2] * 3)

    def map_points(self, poses: dict[int, FloatArray]) -> FloatArray:
        """Every stored keyframe at its final pose, voxelized once more."""
        clouds = [_apply(poses[s.k], s.points_B) for s in self.stored if s.k in poses]
        if not clouds:
            return np.zeros((0, 3))
        return voxel_down_sample(np.vstack(clouds), self.kf.map_voxel_m)


def _apply(T: FloatArray, points: FloatArray) -> FloatArray:
    return np.asarray(points @ T[:3, :3].T + T[:3, 3], dtype=np.float64)
