"""Drift segments, rates, curves and slopes on synthetic trajectories with known errors (no bag needed)."""

from __future__ import annotations

import numpy as np
import pytest

from pierlio.benchmarks.ate import MetricsError
from pierlio.benchmarks.bench.drift import ImuRates, Segment, bin_edges, drift_curve, segments, slope

RATE_HZ = 10


def _straight(seconds: float, speed_m_s: float, heave_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Poses along x at ``speed_m_s``, heaving ``heave_m`` at 0.5 Hz (which must not lengthen segments)."""
    t = np.arange(0.0, seconds, 1.0 / RATE_HZ)
    T = np.tile(np.eye(4), (t.size, 1, 1))
    T[:, 0, 3] = speed_m_s * t
    T[:, 2, 3] = heave_m * np.sin(2 * np.pi * 0.5 * t)
    return (t * 1e9).astype(np.int64) + 10**18, T


def _rates(stamps: np.ndarray, value: float) -> ImuRates:
    return ImuRates(stamps.copy(), np.full(stamps.size, value))


def test_a_scale_error_is_its_percentage_on_every_segment_whatever_the_heave() -> None:
    stamps, truth = _straight(30.0, 1.0, heave_m=0.2)
    est = truth.copy()
    est[:, 0, 3] *= 1.02  # 2 % too long along the path
    segs = segments(stamps, est, stamps, truth, _rates(stamps, 0.3), 5.0)
    # 29.9 m of horizontal path: five whole segments. Measured on the 3-D path (heave 0.2 m at 0.5 Hz adds
    # 0.4 m/s of vertical speed) they would be much shorter and more numerous.
    assert len(segs) == 5
    lengths = np.array([s.length_m for s in segs])
    assert np.all((lengths >= 5.0) & (lengths < 5.2)), lengths
    drift = np.array([s.drift_pct for s in segs])
    np.testing.assert_allclose(drift, 2.0, atol=0.05)
    assert all(s.rate_rad_s == pytest.approx(0.3) for s in segs)
    assert segs[0].t1_ns == segs[1].t0_ns  # consecutive, sharing their endpoint


def test_a_perfect_estimate_has_no_drift_and_an_offset_start_does_not_count() -> None:
    stamps, truth = _straight(20.0, 1.0)
    shifted = truth.copy()
    shifted[:, :3, 3] += [3.0, -2.0, 0.5]  # another frame origin: relative errors ignore it
    segs = segments(stamps, shifted, stamps, truth, _rates(stamps, 0.1))
    assert len(segs) == 3
    assert max(s.drift_pct for s in segs) < 1e-6


def test_rates_are_the_rms_over_each_segments_own_span() -> None:
    stamps, truth = _straight(20.0, 1.0)
    rate = np.where(stamps < stamps[100], 0.1, 0.5)  # calm for 10 s, then rolling
    segs = segments(stamps, truth, stamps, truth, ImuRates(stamps, rate))
    assert segs[0].rate_rad_s == pytest.approx(0.1)
    assert segs[-1].rate_rad_s == pytest.approx(0.5)


def test_curve_bins_and_slope_recover_a_linear_law() -> None:
    rng = np.random.default_rng(3)
    rates = rng.uniform(0.0, 0.6, 400)
    drift = 0.5 + 4.0 * rates + rng.normal(0.0, 0.05, rates.size)
    segs = [Segment(0, 1, 5.0, float(d), float(r)) for r, d in zip(rates, drift, strict=True)]
    edges = bin_edges(rates.tolist(), bins=6)
    curve = drift_curve(segs, edges)
    assert curve.slope_pct_per_rad_s == pytest.approx(4.0, abs=0.1)
    assert int(curve.counts.sum()) == 400
    centers = curve.rate_centers_rad_s
    np.testing.assert_allclose(curve.median_pct, 0.5 + 4.0 * centers, atol=0.12)
    assert np.all(curve.q25_pct <= curve.median_pct) and np.all(curve.median_pct <= curve.q75_pct)


def test_empty_bins_are_nan_and_one_rate_has_no_slope() -> None:
    segs = [Segment(0, 1, 5.0, 1.0, 0.1), Segment(1, 2, 5.0, 2.0, 0.1)]
    curve = drift_curve(segs, np.array([0.0, 0.05, 0.2]))
    assert np.isnan(curve.median_pct[0]) and curve.median_pct[1] == pytest.approx(1.5)
    assert np.isnan(slope(np.array([0.1, 0.1]), np.array([1.0, 2.0])))


def test_no_overlap_with_the_truth_is_an_error() -> None:
    stamps, truth = _straight(10.0, 1.0)
    with pytest.raises(MetricsError, match="do not overlap"):
        segments(stamps + 10**12, truth, stamps, truth, _rates(stamps, 0.1))
