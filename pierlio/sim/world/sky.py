"""How much of the sky a GNSS antenna sees: the probe directions and the OPEN / PARTIAL / BLOCKED classes.

The directions are a Fibonacci lattice on the spherical cap above the elevation mask. Heights are spaced evenly
in z = sin(elevation), and on a sphere equal steps in z are equal solid angles (Archimedes), so the share of
unobstructed directions is the share of the visible sky by solid angle. The set is fixed and deterministic:
the same point always gets the same visibility.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

from pierlio.core.errors import SimError

SKY_DIRECTIONS = 256
"""Probe directions per point: the visibility resolution is 1/256 (0.4 %), far finer than the thresholds."""

SKY_OPEN_MIN = 0.9
"""Visibility at or above this is OPEN. With 25-35 GPS+Galileo+BeiDou+GLONASS satellites above a 10 deg mask,
90 % of the sky keeps more than 20 of them spread round the horizon: RTK fixes and holds its fix."""

SKY_BLOCKED_BELOW = 0.35
"""Visibility below this is BLOCKED. A third of the sky leaves under about 10 satellites, all on one side
(high DOP), and under a deck the few direct signals are outnumbered by reflections off the underside and the
piles: no usable fix, or a corrupted one. Between the two the receiver drops to float or single (PARTIAL)."""

_GOLDEN_ANGLE_RAD = np.pi * (3.0 - np.sqrt(5.0))


class SkyView(IntEnum):
    """Coarse sky visibility class of an antenna position (an IntEnum so arrays of it compare with ==)."""

    BLOCKED = 0
    PARTIAL = 1
    OPEN = 2


def sky_directions(elevation_mask_deg: float, count: int = SKY_DIRECTIONS) -> NDArray[np.float64]:
    """``count`` unit vectors (count, 3) in W (z up) covering the cap above the mask with equal solid angle."""
    if not 0.0 <= elevation_mask_deg < 90.0:
        raise SimError(f"elevation mask must be in [0, 90) deg, got {elevation_mask_deg}")
    if count < 1:
        raise SimError(f"need at least one sky direction, got {count}")
    z_min = np.sin(np.radians(elevation_mask_deg))
    # Mid-points of count equal z-bands, so no probe sits exactly on the mask or the zenith.
    z = z_min + (1.0 - z_min) * (np.arange(count) + 0.5) / count
    horizontal = np.sqrt(1.0 - z * z)
    azimuth = _GOLDEN_ANGLE_RAD * np.arange(count)
    return np.column_stack([horizontal * np.cos(azimuth), horizontal * np.sin(azimuth), z])


def classify_sky(visibility: NDArray[np.float64]) -> NDArray[np.int8]:
    """SkyView values (as int8) of visibility shares in [0, 1], with the thresholds above."""
    visibility = np.asarray(visibility, dtype=np.float64)
    views = np.full(visibility.shape, SkyView.PARTIAL, dtype=np.int8)
    views[visibility >= SKY_OPEN_MIN] = SkyView.OPEN
    views[visibility < SKY_BLOCKED_BELOW] = SkyView.BLOCKED
    return views
