"""How well a sweep fits the world when placed with the true poses: per point (deskewed) or rigidly.

This is the measurement behind the simulator's claim that waves smear a sweep: with every point moved by
the true pose at its own instant, points lie on the mesh (to the range noise); placed rigidly at one pose,
the roll and pitch during the 0.1 s sweep tilt far points off their surfaces.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from pierlio.drivers.types import PointCloud
from pierlio.sim.motion import FloatArray
from pierlio.sim.sensors.mount import Mount
from pierlio.sim.track import MotionTrack


class SurfaceDistance(Protocol):
    def distance_to_surface(self, points_W: FloatArray) -> FloatArray: ...


def sweep_in_world(cloud: PointCloud, track: MotionTrack, mount: Mount, deskew: bool) -> FloatArray:
    """(n, 3) the sweep's points in W: each at its own pose, or all at the pose of the sweep's middle."""
    xyz_B = cloud.xyz_m @ mount.rotation().T + np.asarray(mount.translation_m)
    if deskew:
        times = cloud.time_ns
    else:
        mid = (int(cloud.time_ns.min()) + int(cloud.time_ns.max())) // 2
        times = np.full(len(cloud), mid, dtype=np.int64)
    unique, inverse = np.unique(times, return_inverse=True)
    p_W, R_W_B = track.pose(unique)
    return np.asarray(np.einsum("nij,nj->ni", R_W_B[inverse], xyz_B) + p_W[inverse], dtype=np.float64)


def share_on_surface(
    cloud: PointCloud, track: MotionTrack, mount: Mount, world: SurfaceDistance, deskew: bool, tol_m: float = 0.05
) -> float:
    """The share of the sweep's points within ``tol_m`` of the world's surfaces."""
    if len(cloud) == 0:
        return float("nan")
    distance = world.distance_to_surface(sweep_in_world(cloud, track, mount, deskew))
    return float(np.mean(distance <= tol_m))
