"""Path-tracking metrics of a closed-loop run against its mission polyline."""

from __future__ import annotations

import numpy as np

from pierlio.nav.geometry import FloatArray


def distance_to_polyline(xy: FloatArray, points: FloatArray) -> FloatArray:
    """Distance of each row of ``xy`` (n, 2) to the nearest point of the polyline through ``points`` (m, 2)."""
    a, b = points[:-1], points[1:]
    ab = b - a
    t = np.einsum("nsk,sk->ns", xy[:, None, :] - a[None], ab) / np.einsum("sk,sk->s", ab, ab)
    nearest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.asarray(np.min(np.linalg.norm(xy[:, None, :] - nearest, axis=2), axis=1), dtype=np.float64)


def corner_miss(xy: FloatArray, corners: FloatArray) -> FloatArray:
    """For each corner, the closest the trajectory came to it (m)."""
    return np.asarray(np.min(np.linalg.norm(xy[:, None, :] - corners[None], axis=2), axis=0), dtype=np.float64)


def rms(values: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else 0.0
