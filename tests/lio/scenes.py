"""Synthetic point scenes for the degeneracy tests: a long wall with a floor (degenerate along the wall),
optionally closed by an end wall (not degenerate)."""

from __future__ import annotations

import numpy as np

from pierlio.lio import so3

WALL_Y_M = 4.0
FLOOR_Z_M = -1.0
HALF_LENGTH_M = 60.0
END_WALL_X_M = 12.0


def scene_points(rng: np.random.Generator, n: int, end_wall: bool, noise_m: float = 0.005) -> np.ndarray:
    """(n, 3) points in L spread over the wall (y = 4, facing -y), the floor (z = -1) and the end wall."""
    parts = 3 if end_wall else 2
    m = n // parts
    wall = np.column_stack(
        [rng.uniform(-HALF_LENGTH_M, HALF_LENGTH_M, m), np.full(m, WALL_Y_M), rng.uniform(FLOOR_Z_M, 3.0, m)]
    )
    floor = np.column_stack(
        [rng.uniform(-HALF_LENGTH_M, HALF_LENGTH_M, m), rng.uniform(-6.0, WALL_Y_M, m), np.full(m, FLOOR_Z_M)]
    )
    pts = [wall, floor]
    if end_wall:
        pts.append(np.column_stack([np.full(m, END_WALL_X_M), rng.uniform(-6.0, WALL_Y_M, m), rng.uniform(-1, 3, m)]))
    out = np.vstack(pts)
    return np.asarray(out + rng.normal(0.0, noise_m, out.shape), dtype=np.float64)


def scan_at(
    rng: np.random.Generator, T_L_B: np.ndarray, end_wall: bool, n: int = 40_000, range_m: float = 25.0
) -> np.ndarray:
    """(m, 3) a scan of the scene in B: the scene's points within ``range_m`` of the pose, in B."""
    pts = scene_points(rng, n, end_wall)
    near = pts[np.linalg.norm(pts - T_L_B[:3, 3], axis=1) < range_m]
    return np.asarray((near - T_L_B[:3, 3]) @ T_L_B[:3, :3], dtype=np.float64)


def pose(x: float, y: float, z: float, roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """T_L_B from a position and ZYX Euler angles (yaw, then pitch, then roll)."""
    yaw, pitch, roll = np.radians([yaw_deg, pitch_deg, roll_deg])
    R = so3.exp_so3(np.array([0.0, 0.0, yaw])) @ so3.exp_so3(np.array([0.0, pitch, 0.0]))
    R = R @ so3.exp_so3(np.array([roll, 0.0, 0.0]))
    return so3.transform(R, np.array([x, y, z]))
