"""WGS-84 conversions: known points, exact round trips, and the local ENU frame's orientation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pierlio.core.errors import ConfigError
from pierlio.core.geodesy import (
    WGS84_A_M,
    WGS84_B_M,
    Datum,
    ecef_to_enu,
    ecef_to_geodetic,
    enu_to_ecef,
    enu_to_geodetic,
    geodetic_to_ecef,
    geodetic_to_enu,
)

PORT = Datum(35.1, 129.04, 30.0)
lat_st = st.floats(-90.0, 90.0)
lon_st = st.floats(-180.0, 180.0)
h_st = st.floats(-10_000.0, 1_000_000.0)


def test_known_points() -> None:
    np.testing.assert_allclose(geodetic_to_ecef([0.0, 0.0, 0.0]), [WGS84_A_M, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(geodetic_to_ecef([0.0, 90.0, 10.0]), [0.0, WGS84_A_M + 10.0, 0.0], atol=1e-8)
    np.testing.assert_allclose(geodetic_to_ecef([90.0, 0.0, 0.0]), [0.0, 0.0, WGS84_B_M], atol=1e-8)
    np.testing.assert_allclose(geodetic_to_ecef([-90.0, 45.0, 100.0]), [0.0, 0.0, -WGS84_B_M - 100.0], atol=1e-8)
    north_pole = ecef_to_geodetic([0.0, 0.0, WGS84_B_M + 5.0])
    assert north_pole[0] == pytest.approx(90.0, abs=1e-12)
    assert north_pole[2] == pytest.approx(5.0, abs=1e-6)
    np.testing.assert_allclose(ecef_to_geodetic([WGS84_A_M + 1.0, 0.0, 0.0]), [0.0, 0.0, 1.0], atol=1e-9)
    # 45 deg latitude: the classical radius of curvature N = a / sqrt(1 - e^2 / 2).
    xyz = geodetic_to_ecef([45.0, 0.0, 0.0])
    e2 = 1.0 - (WGS84_B_M / WGS84_A_M) ** 2
    n = WGS84_A_M / np.sqrt(1.0 - e2 / 2.0)
    np.testing.assert_allclose(xyz, [n * np.sqrt(0.5), 0.0, n * (1.0 - e2) * np.sqrt(0.5)], atol=1e-8)


@settings(max_examples=300, deadline=None)
@given(lat_st, lon_st, h_st)
def test_geodetic_round_trip_is_exact(lat: float, lon: float, h: float) -> None:
    xyz = geodetic_to_ecef([lat, lon, h])
    back = ecef_to_geodetic(xyz)
    np.testing.assert_allclose(geodetic_to_ecef(back), xyz, rtol=0.0, atol=1e-6)
    assert back[2] == pytest.approx(h, abs=1e-6)
    assert back[0] == pytest.approx(lat, abs=1e-11)


def test_vectorized_round_trip_over_many_points() -> None:
    rng = np.random.default_rng(7)
    n = 20_000
    llh = np.column_stack((rng.uniform(-90, 90, n), rng.uniform(-180, 180, n), rng.uniform(-1e4, 1e5, n)))
    xyz = geodetic_to_ecef(llh)
    assert xyz.shape == (n, 3)
    assert np.abs(geodetic_to_ecef(ecef_to_geodetic(xyz)) - xyz).max() < 1e-6


@settings(max_examples=200, deadline=None)
@given(lat_st.filter(lambda v: abs(v) < 89.9), lon_st, st.floats(-100.0, 500.0),
       st.lists(st.floats(-5_000.0, 5_000.0), min_size=3, max_size=3))  # fmt: skip
def test_enu_round_trip(lat: float, lon: float, h: float, enu: list[float]) -> None:
    datum = Datum(lat, lon, h)
    np.testing.assert_allclose(geodetic_to_enu(enu_to_geodetic(enu, datum), datum), enu, atol=1e-6)
    np.testing.assert_allclose(ecef_to_enu(enu_to_ecef(enu, datum), datum), enu, atol=1e-6)


def test_enu_axes_point_east_north_up() -> None:
    assert np.abs(geodetic_to_enu([PORT.lat_deg, PORT.lon_deg, PORT.h_m], PORT)).max() < 1e-6
    # One arc-second of latitude north of the datum: the meridian arc length M * dphi, M = a(1-e2)/(1-e2 s^2)^1.5.
    e2 = 1.0 - (WGS84_B_M / WGS84_A_M) ** 2
    s2 = np.sin(np.radians(PORT.lat_deg)) ** 2
    meridian_m = WGS84_A_M * (1 - e2) / (1 - e2 * s2) ** 1.5 * np.radians(1.0 / 3600.0)
    # The surface falls away below the tangent plane by about d^2 / 2R.
    north = geodetic_to_enu([PORT.lat_deg + 1.0 / 3600.0, PORT.lon_deg, PORT.h_m], PORT)
    assert north[0] == pytest.approx(0.0, abs=1e-6)
    assert north[1] == pytest.approx(meridian_m, abs=1e-3)
    assert north[2] == pytest.approx(-(meridian_m**2) / (2 * 6.37e6), rel=0.01)
    east = geodetic_to_enu([PORT.lat_deg, PORT.lon_deg + 0.001, PORT.h_m], PORT)
    assert east[0] > 90.0 and abs(east[1]) < 0.01 and east[2] < 0.0
    up = geodetic_to_enu([PORT.lat_deg, PORT.lon_deg, PORT.h_m + 12.5], PORT)
    np.testing.assert_allclose(up, [0.0, 0.0, 12.5], atol=1e-6)


def test_point_100_m_north_in_enu() -> None:
    geo = enu_to_geodetic([0.0, 100.0, 0.0], PORT)
    assert geo[0] > PORT.lat_deg and geo[1] == pytest.approx(PORT.lon_deg, abs=1e-12)
    enu = geodetic_to_enu(geo, PORT)
    np.testing.assert_allclose(enu, [0.0, 100.0, 0.0], atol=1e-6)
    # Back at the datum's height, the same point sits ~0.8 mm below the tangent plane (100^2 / 2R).
    on_ellipsoid = geodetic_to_enu([geo[0], geo[1], PORT.h_m], PORT)
    assert on_ellipsoid[1] == pytest.approx(100.0, abs=1e-4)
    assert on_ellipsoid[2] == pytest.approx(-(100.0**2) / (2 * 6.37e6), rel=0.02)


def test_bad_inputs_are_named() -> None:
    with pytest.raises(ConfigError, match="latitude"):
        Datum(91.0, 0.0)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        geodetic_to_ecef(np.zeros((4, 2)))
