"""WGS-84 geodesy: geodetic <-> ECEF <-> local ENU at a datum, exact and vectorized over (n, 3) arrays.

Geodetic triples are ``(lat_deg, lon_deg, h_m)`` with an ellipsoidal height, the form receivers report
(GnssFix carries degrees); everything else is metres. ECEF -> geodetic uses Heikkinen's closed form
(Zhu 1994), which is exact up to rounding (well below a micrometre) for any point farther than about
43 km from the Earth's centre, so no iteration or flat-Earth shortcut is involved.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pierlio.core.errors import ConfigError

FloatArray = npt.NDArray[np.float64]

WGS84_A_M = 6_378_137.0
WGS84_F = 1.0 / 298.257223563
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)  # second eccentricity squared


def _rows3(values: npt.ArrayLike, what: str) -> FloatArray:
    """A (3,) or (n, 3) input as (n, 3) float64; anything else is a caller's bug, named."""
    array = np.asarray(values, dtype=np.float64)
    rows = np.atleast_2d(array)
    if rows.ndim != 2 or rows.shape[1] != 3:
        raise ValueError(f"{what}: expected shape (3,) or (n, 3), got {array.shape}")
    return rows


def _like_input(rows: FloatArray, values: npt.ArrayLike) -> FloatArray:
    """Give a single point back as (3,) when it came in as (3,)."""
    return rows[0] if np.ndim(values) == 1 else rows


def geodetic_to_ecef(lat_lon_h: npt.ArrayLike) -> FloatArray:
    """(lat_deg, lon_deg, h_m) rows to ECEF metres, same shape as the input."""
    llh = _rows3(lat_lon_h, "geodetic_to_ecef")
    lat, lon, h = np.radians(llh[:, 0]), np.radians(llh[:, 1]), llh[:, 2]
    sin_lat = np.sin(lat)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)  # prime vertical radius of curvature
    r = (n + h) * np.cos(lat)
    xyz = np.column_stack((r * np.cos(lon), r * np.sin(lon), (n * (1.0 - WGS84_E2) + h) * sin_lat))
    return _like_input(xyz, lat_lon_h)


def ecef_to_geodetic(xyz_m: npt.ArrayLike) -> FloatArray:
    """ECEF metres to (lat_deg, lon_deg, h_m) rows (Heikkinen's closed form), same shape as the input."""
    xyz = _rows3(xyz_m, "ecef_to_geodetic")
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    a, b, e2 = WGS84_A_M, WGS84_B_M, WGS84_E2
    r = np.hypot(x, y)
    f = 54.0 * b**2 * z**2
    g = r**2 + (1.0 - e2) * z**2 - e2 * (a**2 - b**2)
    c = e2**2 * f * r**2 / g**3
    s = np.cbrt(1.0 + c + np.sqrt(c**2 + 2.0 * c))
    p = f / (3.0 * (s + 1.0 / s + 1.0) ** 2 * g**2)
    q = np.sqrt(1.0 + 2.0 * e2**2 * p)
    # The radicand only goes negative deep inside the Earth, where the method does not apply anyway.
    radicand = 0.5 * a**2 * (1.0 + 1.0 / q) - p * (1.0 - e2) * z**2 / (q * (1.0 + q)) - 0.5 * p * r**2
    r0 = -p * e2 * r / (1.0 + q) + np.sqrt(np.maximum(radicand, 0.0))
    u = np.hypot(r - e2 * r0, z)
    v = np.sqrt((r - e2 * r0) ** 2 + (1.0 - e2) * z**2)
    z0 = b**2 * z / (a * v)
    h = u * (1.0 - b**2 / (a * v))
    lat = np.arctan2(z + WGS84_EP2 * z0, r)
    lon = np.arctan2(y, x)
    llh = np.column_stack((np.degrees(lat), np.degrees(lon), h))
    return _like_input(llh, xyz_m)


def R_ecef_enu(lat_deg: float, lon_deg: float) -> FloatArray:
    """The rotation whose columns are the local east, north and up axes expressed in ECEF."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    east = [-so, co, 0.0]
    north = [-sl * co, -sl * so, cl]
    up = [cl * co, cl * so, sl]
    return np.array([east, north, up], dtype=np.float64).T


@dataclass(frozen=True, slots=True)
class Datum:
    """The origin of a local ENU frame: a WGS-84 point (ellipsoidal height) whose tangent plane is E-N."""

    lat_deg: float
    lon_deg: float
    h_m: float = 0.0

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0):
            raise ConfigError(f"datum ({self.lat_deg}, {self.lon_deg}): latitude must be in [-90, 90], "
                              "longitude in [-180, 180] degrees")  # fmt: skip
        if not np.isfinite(self.h_m):
            raise ConfigError(f"datum height {self.h_m}: must be finite")

    @property
    def origin_ecef_m(self) -> FloatArray:
        return _datum_frame(self)[0]

    @property
    def R_ecef_enu(self) -> FloatArray:
        return _datum_frame(self)[1]


@functools.lru_cache(maxsize=16)  # a run has one datum, and every fix converted asks for its frame
def _datum_frame(datum: Datum) -> tuple[FloatArray, FloatArray]:
    """(the datum's ECEF position, R_ecef_enu), read-only."""
    origin = geodetic_to_ecef([datum.lat_deg, datum.lon_deg, datum.h_m])
    R = R_ecef_enu(datum.lat_deg, datum.lon_deg)
    origin.flags.writeable = R.flags.writeable = False
    return origin, R


def ecef_to_enu(xyz_m: npt.ArrayLike, datum: Datum) -> FloatArray:
    """ECEF points to ENU metres at ``datum``, same shape as the input."""
    xyz = _rows3(xyz_m, "ecef_to_enu")
    enu = (xyz - datum.origin_ecef_m) @ datum.R_ecef_enu
    return _like_input(enu, xyz_m)


def enu_to_ecef(enu_m: npt.ArrayLike, datum: Datum) -> FloatArray:
    """ENU metres at ``datum`` to ECEF points, same shape as the input."""
    enu = _rows3(enu_m, "enu_to_ecef")
    xyz = enu @ datum.R_ecef_enu.T + datum.origin_ecef_m
    return _like_input(xyz, enu_m)


def geodetic_to_enu(lat_lon_h: npt.ArrayLike, datum: Datum) -> FloatArray:
    """(lat_deg, lon_deg, h_m) rows to ENU metres at ``datum``."""
    return ecef_to_enu(geodetic_to_ecef(lat_lon_h), datum)


def enu_to_geodetic(enu_m: npt.ArrayLike, datum: Datum) -> FloatArray:
    """ENU metres at ``datum`` to (lat_deg, lon_deg, h_m) rows."""
    return ecef_to_geodetic(enu_to_ecef(enu_m, datum))
