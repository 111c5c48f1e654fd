"""The simulated ZED-F9P: quality by sky view (open, partial, under the deck), recovery through float,
corrupted fixes, the UBX bytes it emits, and determinism across chunked sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pierlio.core.errors import ConfigError, SimError
from pierlio.core.geodesy import geodetic_to_enu
from pierlio.core.model import validate_mapping
from pierlio.drivers.types import FixQuality
from pierlio.drivers.ubx.fixes import decode_ubx_bytes
from pierlio.sim.motion import BodyMotion
from pierlio.sim.sensors.gnss import GnssBatch, GnssModel, GnssSpec, Mode

UTC0_NS = 1_781_517_600_000_000_000  # 2026-06-15 10:00:00 UTC
BOAT_P_W = np.array([12.0, -30.0, 0.1])


def moored(times_ns: np.ndarray, yaw: float = math.pi / 2) -> BodyMotion:
    """The boat still at BOAT_P_W, heading ``yaw`` (ENU, from east)."""
    n = len(times_ns)
    zeros = np.zeros((n, 3))
    R = np.broadcast_to(Rotation.from_euler("z", yaw).as_matrix(), (n, 3, 3))
    return BodyMotion(times_ns.astype(np.int64), np.tile(BOAT_P_W, (n, 1)), R, zeros, zeros, zeros, zeros)


def run(model: GnssModel, visibility_of_t: list[tuple[float, float]], seconds: float) -> GnssBatch:
    """Sample ``seconds`` with a piecewise-constant sky view: [(from_s, visibility), ...]."""
    times = model.sample_times_ns(0, round(seconds * 1e9))
    visibility = np.zeros(len(times))
    for start_s, value in visibility_of_t:
        visibility[times >= start_s * 1e9] = value
    return model.sample(moored(times), visibility, times + UTC0_NS)


def qualities(batch: GnssBatch) -> np.ndarray:
    return np.array([fix.quality for fix in batch.fixes])


def horizontal_error(batch: GnssBatch) -> np.ndarray:
    error = batch.reported_enu_m - batch.antenna_enu_m
    return np.asarray(np.hypot(error[:, 0], error[:, 1]))


def test_open_sky_converges_to_rtk_fixed_at_centimetres() -> None:
    spec = validate_mapping(GnssSpec, {"start_rtk_fixed": False}, "gnss")
    batch = run(GnssModel(spec, np.random.default_rng(1)), [(0.0, 1.0)], 60.0)
    quality = qualities(batch)
    first_fixed = int(np.argmax(quality == FixQuality.RTK_FIXED))
    assert np.all(quality[:first_fixed] == FixQuality.RTK_FLOAT)
    assert 5.0 <= first_fixed / spec.rate_hz <= 15.0 + 1 / spec.rate_hz
    assert np.mean(quality[first_fixed:] == FixQuality.RTK_FIXED) >= 0.95
    fixed = quality == FixQuality.RTK_FIXED
    error = batch.reported_enu_m - batch.antenna_enu_m
    assert 0.003 < np.sqrt(np.mean(horizontal_error(batch)[fixed] ** 2)) < 0.025
    assert np.sqrt(np.mean(error[fixed, 2] ** 2)) < 0.04 and horizontal_error(batch)[fixed].max() < 0.06
    assert not batch.corrupted.any()
    # The antenna sits at the lever arm (-0.2, 0, 0.8) in B; the boat faces north, so B's -x is south.
    np.testing.assert_allclose(
        batch.antenna_enu_m, np.tile(BOAT_P_W + np.array([0.0, -0.2, 0.8]), (len(batch), 1)), atol=1e-12
    )
    fix = batch.fixes[-1]
    assert fix.h_acc_m is not None
    assert fix.h_acc_m == pytest.approx(math.sqrt(2) * 0.01, abs=1e-3) and fix.v_acc_m == pytest.approx(0.02)
    assert fix.cov_enu_m2[0][0] == pytest.approx(fix.h_acc_m**2) and fix.cov_enu_m2[2][2] == pytest.approx(0.02**2)
    assert 18 <= fix.num_sv <= 28 and fix.time_utc_ns == UTC0_NS + 60 * 10**9 - spec.period_ns
    # The reported geodetic position is the reported ENU one, to the receiver's 1e-9 deg / 0.1 mm units.
    llh = np.array([[f.lat_deg, f.lon_deg, f.height_m] for f in batch.fixes])
    np.testing.assert_allclose(geodetic_to_enu(llh, spec.datum), batch.reported_enu_m, atol=3e-4)
    np.testing.assert_allclose(batch.antenna_lat_lon_h[0, :2], [35.1, 129.04], atol=1e-3)


def test_a_converged_start_is_fixed_throughout() -> None:
    batch = run(GnssModel(GnssSpec(), np.random.default_rng(2)), [(0.0, 0.9)], 60.0)
    assert np.all(qualities(batch) == FixQuality.RTK_FIXED)


def test_under_the_deck_there_is_no_fix_or_a_corrupted_one() -> None:
    spec = GnssSpec()
    batch = run(GnssModel(spec, np.random.default_rng(3)), [(0.0, 0.1)], 120.0)
    quality, corrupted = qualities(batch), batch.corrupted
    assert np.all((quality == FixQuality.NO_FIX) | corrupted)
    assert 0.2 < corrupted.mean() < 0.8  # both behaviours happen
    assert np.all(horizontal_error(batch)[corrupted] >= 2.0 - 1e-9)
    h_acc = np.array([f.h_acc_m for f in batch.fixes])
    assert np.all((h_acc[corrupted] >= 0.5) & (h_acc[corrupted] <= 2.0))  # ... while claiming modest accuracy
    assert set(quality[corrupted]) <= {FixQuality.SINGLE, FixQuality.DGNSS, FixQuality.RTK_FLOAT}
    assert len(set(quality[corrupted])) >= 2
    assert all(4 <= f.num_sv <= 9 for f, c in zip(batch.fixes, corrupted, strict=True) if c)
    # Multipath jumps persist for a few seconds and then change abruptly.
    error = batch.reported_enu_m - batch.antenna_enu_m
    both = corrupted[1:] & corrupted[:-1]
    steps = np.linalg.norm(np.diff(error, axis=0), axis=1)[both]
    assert np.median(steps) < 0.3 and np.sum(steps > 1.0) >= 3
    # A no-fix epoch holds the last reported position, as a receiver does.
    held = (~corrupted[1:]) & (quality[1:] == FixQuality.NO_FIX)
    np.testing.assert_array_equal(batch.reported_enu_m[1:][held], batch.reported_enu_m[:-1][held])
    assert all(f.h_acc_m is not None and f.h_acc_m > 100 for f, q in zip(batch.fixes, quality, strict=True) if q == 0)


def test_partial_sky_gives_float_or_single_and_recovery_goes_through_float() -> None:
    spec = GnssSpec()
    batch = run(GnssModel(spec, np.random.default_rng(4)), [(0.0, 1.0), (10.0, 0.5), (40.0, 0.1), (60.0, 1.0)], 100.0)
    t_s = batch.stamp_ns / 1e9
    quality, mode = qualities(batch), batch.mode
    partial = (t_s >= 10.0) & (t_s < 40.0)
    assert set(mode[partial]) == {Mode.FLOAT, Mode.SINGLE} and not batch.corrupted[partial].any()
    single = mode == Mode.SINGLE
    assert np.sqrt(np.mean(horizontal_error(batch)[single] ** 2)) > 0.3  # metres-class, not centimetres
    after = t_s >= 60.0
    recovered = quality[after]
    first_fixed = int(np.argmax(recovered == FixQuality.RTK_FIXED))
    assert np.all(recovered[:first_fixed] == FixQuality.RTK_FLOAT) and recovered[first_fixed] == FixQuality.RTK_FIXED
    assert 5.0 <= first_fixed / spec.rate_hz <= 15.0 + 1 / spec.rate_hz
    assert np.all(recovered[first_fixed:] == FixQuality.RTK_FIXED)


def test_ubx_bytes_decode_back_to_the_reported_fixes() -> None:
    batch = run(GnssModel(GnssSpec(), np.random.default_rng(5)), [(0.0, 1.0), (6.0, 0.5), (12.0, 0.1)], 30.0)
    assert {FixQuality.NO_FIX, FixQuality.RTK_FIXED} <= set(qualities(batch)) and batch.corrupted.any()
    decoded = decode_ubx_bytes(b"".join(batch.ubx))
    assert decoded.epochs == len(batch) and decoded.epochs_without_pvt == 0 and decoded.stats.checksum_errors == 0
    for got, want in zip((d.fix for d in decoded.fixes), batch.fixes, strict=True):
        assert got.lat_deg == pytest.approx(want.lat_deg, abs=1e-9)  # NAV-HPPOSLLH: 1e-9 deg, 0.1 mm
        assert got.lon_deg == pytest.approx(want.lon_deg, abs=1e-9)
        assert got.height_m == pytest.approx(want.height_m, abs=1e-4)
        assert (got.quality, got.num_sv, got.h_acc_m, got.v_acc_m) == (
            want.quality,
            want.num_sv,
            want.h_acc_m,
            want.v_acc_m,
        )
        assert got.time_utc_ns == want.time_utc_ns == got.stamp_ns
        np.testing.assert_allclose(got.cov_enu_m2, want.cov_enu_m2, rtol=1e-6)  # NAV-COV is float32
    no_fix = [d for d in decoded.fixes if d.fix.quality == FixQuality.NO_FIX]
    assert no_fix and all(d.fix_type == 0 and not d.gnss_fix_ok for d in no_fix)
    assert sum(d.sats_used is not None for d in decoded.fixes) == math.ceil(len(batch) / 5)  # NAV-SAT every 5th


def test_seeded_determinism_and_chunking() -> None:
    spec = GnssSpec()
    sky = [(0.0, 1.0), (8.0, 0.5), (15.0, 0.2), (33.0, 1.0)]
    whole = run(GnssModel(spec, np.random.default_rng(9)), sky, 50.0)
    again = run(GnssModel(spec, np.random.default_rng(9)), sky, 50.0)
    assert whole.fixes == again.fixes and whole.ubx == again.ubx
    other = run(GnssModel(spec, np.random.default_rng(10)), sky, 50.0)
    assert other.fixes != whole.fixes
    model = GnssModel(spec, np.random.default_rng(9))
    times = model.sample_times_ns(0, 50 * 10**9)
    visibility = np.zeros(len(times))
    for start_s, value in sky:
        visibility[times >= start_s * 1e9] = value
    parts = []
    for a, b in ((0, 1), (1, 37), (37, 37), (37, 160), (160, len(times))):
        parts.append(model.sample(moored(times[a:b]), visibility[a:b], times[a:b] + UTC0_NS))
    assert sum((p.fixes for p in parts), ()) == whole.fixes
    assert sum((p.ubx for p in parts), ()) == whole.ubx
    for field in ("mode", "corrupted", "reported_enu_m", "antenna_enu_m"):
        np.testing.assert_array_equal(np.concatenate([getattr(p, field) for p in parts]), getattr(whole, field))


def test_bad_inputs_are_refused_with_a_reason() -> None:
    with pytest.raises(ConfigError, match="blocked_visibility"):
        validate_mapping(GnssSpec, {"blocked_visibility": 0.8}, "gnss")
    with pytest.raises(ConfigError, match="rate_hz"):
        validate_mapping(GnssSpec, {"rate_hz": 50}, "gnss")
    with pytest.raises(ConfigError, match="NAV-PVT"):
        validate_mapping(GnssSpec, {"ubx_messages": {"NAV-PVT": 0}}, "gnss")
    with pytest.raises(ConfigError, match="cannot synthesize"):
        validate_mapping(GnssSpec, {"ubx_messages": {"NAV-PVT": 1, "NAV-RELPOSNED": 1}}, "gnss")
    model = GnssModel(GnssSpec(), np.random.default_rng(0))
    times = model.sample_times_ns(0, 10**9)
    with pytest.raises(SimError, match="sky_visibility"):
        model.sample(moored(times), np.ones(3), times + UTC0_NS)
    with pytest.raises(SimError, match=r"\[0, 1\]"):
        model.sample(moored(times), np.full(len(times), 1.5), times + UTC0_NS)
    with pytest.raises(SimError, match="apart"):
        model.sample(moored(times[::2]), np.ones(len(times[::2])), times[::2] + UTC0_NS)
