"""Path following on a straight segment, eqs. (12)-(19) and (22): which way the robot should push.

The cases are tried in the paper's order and the first that holds wins: behind the start and outside the
circle -> back to the start (-d1); near the end or past it -> the end (d2); far from the line -> straight
to the nearest point (d0); otherwise the far intersection of the correction circle with the line (k2).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pierlio.core.errors import NavError
from pierlio.nav.geometry import FloatArray


class Case(enum.Enum):
    """Which branch of eq. (22) produced the direction."""

    BACK_TO_START = "-d1"
    TO_END = "d2"
    TO_LINE = "d0"
    ALONG_LINE = "k2"


@dataclass(frozen=True)
class SegmentGeometry:
    """The quantities of eqs. (12)-(19) for one robot position and one segment."""

    d1: FloatArray
    length_m: float
    u: FloatArray
    n: float
    d0: FloatArray
    d2: FloatArray


def segment_geometry(p_R: npt.ArrayLike, p1: npt.ArrayLike, p2: npt.ArrayLike) -> SegmentGeometry:
    """Eqs. (12)-(17) and (19)."""
    p_R, p1, p2 = (np.asarray(v, dtype=np.float64) for v in (p_R, p1, p2))
    d1 = p_R - p1
    seg = p2 - p1  # l of eq. (13)
    length = float(np.hypot(*seg))
    if length < 1e-9:
        raise NavError(f"path segment from {p1.tolist()} to {p2.tolist()} has zero length")
    u = seg / length
    n = float(u @ d1)
    d0 = n * u - d1
    return SegmentGeometry(d1=d1, length_m=length, u=u, n=n, d0=d0, d2=p2 - p_R)


def direction(p_R: npt.ArrayLike, p1: npt.ArrayLike, p2: npt.ArrayLike, r: float) -> tuple[FloatArray, Case]:
    """Eq. (22): the direction vector d (world frame, metres) and which case chose it."""
    g = segment_geometry(p_R, p1, p2)
    if np.hypot(*g.d1) >= r and g.n < 0:
        return -g.d1, Case.BACK_TO_START
    if np.hypot(*g.d2) < r or g.n > g.length_m:
        return g.d2, Case.TO_END
    dist = float(np.hypot(*g.d0))
    if dist >= r:
        return g.d0, Case.TO_LINE
    # Eq. (18): the intersection ahead of the robot; |k2| = r by construction.
    return g.d0 + math.sqrt(r * r - dist * dist) * g.u, Case.ALONG_LINE


def cross_track_m(p_R: npt.ArrayLike, p1: npt.ArrayLike, p2: npt.ArrayLike) -> float:
    """Signed distance from the segment's line (left of the direction of travel is positive)."""
    g = segment_geometry(p_R, p1, p2)
    return float(g.u[0] * g.d1[1] - g.u[1] * g.d1[0])
