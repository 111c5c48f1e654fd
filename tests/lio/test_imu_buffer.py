"""The IMU buffer: what it keeps, what it drops and counts, gaps, spans and trimming."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pierlio.core.errors import ConfigError
from pierlio.drivers.types import ImuSample
from pierlio.lio.imu_buffer import ImuBuffer, ImuGap

PERIOD = 5_000_000
T0 = 1_781_517_600_000_000_000


def _sample(k: int, gyro_x: float | None = None) -> ImuSample:
    """Sample k of a 200 Hz stream; the readings encode k so that a test can tell samples apart."""
    w = float(k) if gyro_x is None else gyro_x
    return ImuSample(T0 + k * PERIOD, (w, 0.0, 0.0), (0.0, 0.0, 9.81 + k * 1e-3))


def test_duplicates_out_of_order_and_nan_are_dropped_and_counted() -> None:
    buf = ImuBuffer(period_ns=PERIOD)
    stream = [_sample(0), _sample(1), _sample(1, gyro_x=99.0), _sample(3), _sample(2), _sample(4, math.nan)]
    stream += [_sample(4), ImuSample(T0 + 5 * PERIOD, (0.0, math.inf, 0.0), (0.0, 0.0, 9.81)), _sample(5)]
    kept = buf.extend(stream)
    assert kept == 5
    assert (buf.stats.duplicates, buf.stats.out_of_order, buf.stats.non_finite) == (1, 1, 2)
    assert buf.stats.dropped == 4 and buf.stats.accepted == 5
    span = buf.between(T0, T0 + 5 * PERIOD)
    np.testing.assert_array_equal(span.stamp_ns, T0 + np.array([0, 1, 3, 4, 5]) * PERIOD)
    # The first copy of a repeated stamp wins; history is never rewritten.
    assert span.gyro_rad_s[1, 0] == 1.0
    assert np.all(np.isfinite(span.gyro_rad_s)) and np.all(np.isfinite(span.accel_m_s2))


def test_finite_readings_whose_sum_overflows_are_kept_and_last_ns_follows_the_kept() -> None:
    # The finiteness check sums the six values first; a sum that overflows must not drop finite readings.
    buf = ImuBuffer(period_ns=PERIOD)
    assert buf.last_ns is None
    big = ImuSample(T0, (1e308, 1e308, 0.0), (1e308, 0.0, 9.81))
    assert buf.append(big) and buf.stats.non_finite == 0
    assert not buf.append(ImuSample(T0 + PERIOD, (1e308, -math.inf, 0.0), (0.0, 0.0, 9.81)))
    assert buf.stats.non_finite == 1 and buf.last_ns == T0
    assert not buf.append(_sample(0)) and buf.last_ns == T0  # a duplicate stamp leaves it
    assert buf.append(_sample(1)) and buf.last_ns == T0 + PERIOD
    buf.trim_before(T0 + 10 * PERIOD)  # keeps the anchor: the newest sample stays
    assert len(buf) == 1 and buf.last_ns == T0 + PERIOD


def test_between_covers_the_span_with_one_sample_either_side() -> None:
    buf = ImuBuffer(period_ns=PERIOD)
    buf.extend(_sample(k) for k in range(100))
    span = buf.between(T0 + 10 * PERIOD + 1, T0 + 20 * PERIOD - 1)
    assert span.stamp_ns[0] == T0 + 10 * PERIOD and span.stamp_ns[-1] == T0 + 20 * PERIOD
    assert len(span) == 11
    # On a sample exactly, that sample is the anchor: nothing older is needed.
    exact = buf.between(T0 + 10 * PERIOD, T0 + 20 * PERIOD)
    np.testing.assert_array_equal(exact.stamp_ns, span.stamp_ns)
    # Past either end: what exists, no error.
    assert buf.between(T0 - 10 * PERIOD, T0 + PERIOD // 2).stamp_ns.tolist() == [T0, T0 + PERIOD]
    tail = buf.between(T0 + 98 * PERIOD + 1, T0 + 200 * PERIOD)
    assert tail.stamp_ns.tolist() == [T0 + 98 * PERIOD, T0 + 99 * PERIOD]
    assert len(buf.between(T0 + 500 * PERIOD, T0 + 600 * PERIOD)) == 1
    # Copies: later appends and trims cannot change a span already handed out.
    before = span.gyro_rad_s.copy()
    buf.trim_before(T0 + 50 * PERIOD)
    buf.extend(_sample(k) for k in range(100, 5000))
    np.testing.assert_array_equal(span.gyro_rad_s, before)


def test_gaps_are_reported_with_a_configured_or_estimated_period() -> None:
    ks = [*range(40), *range(46, 60), *range(200, 210)]  # a 6-period gap, then a 140-period gap
    for configured in (PERIOD, None):
        buf = ImuBuffer(period_ns=configured)
        buf.extend(_sample(k) for k in ks)
        assert buf.period_ns == PERIOD
        expected = [ImuGap(T0 + 39 * PERIOD, T0 + 46 * PERIOD), ImuGap(T0 + 59 * PERIOD, T0 + 200 * PERIOD)]
        assert buf.stats.gaps == expected
        assert buf.stats.gaps[1].duration_ns == 141 * PERIOD
        assert buf.gaps_between(T0 + 100 * PERIOD, T0 + 101 * PERIOD) == [buf.stats.gaps[1]]
        assert buf.gaps_between(T0, T0 + 30 * PERIOD) == []
    # A gap among the first samples, before the period is known, is found once it is.
    early = ImuBuffer()
    early.extend(_sample(k) for k in [0, 1, 2, 10, *range(11, 40)])
    assert early.stats.gaps == [ImuGap(T0 + 2 * PERIOD, T0 + 10 * PERIOD)]


def test_trim_keeps_the_anchor_and_growth_keeps_every_sample() -> None:
    buf = ImuBuffer(period_ns=PERIOD, initial_capacity=16)
    buf.extend(_sample(k) for k in range(1000))
    assert len(buf) == 1000
    dropped = buf.trim_before(T0 + 600 * PERIOD + 1)
    assert dropped == 600 and buf.first_ns == T0 + 600 * PERIOD and buf.stats.trimmed == 600
    buf.extend(_sample(k) for k in range(1000, 3000))
    span = buf.between(T0, T0 + 3000 * PERIOD)
    np.testing.assert_array_equal(span.stamp_ns, T0 + np.arange(600, 3000) * PERIOD)
    np.testing.assert_array_equal(span.gyro_rad_s[:, 0], np.arange(600, 3000, dtype=float))
    assert span.max_step_ns == PERIOD


def test_bad_settings_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="period"):
        ImuBuffer(period_ns=0)
    with pytest.raises(ConfigError, match="gap_periods"):
        ImuBuffer(gap_periods=1.0)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=200), min_size=1, max_size=300))
def test_kept_stamps_are_the_running_maximum_filter(ks: list[int]) -> None:
    """Whatever the arrival order, the buffer keeps exactly the samples newer than everything before them."""
    buf = ImuBuffer(period_ns=PERIOD)
    buf.extend(_sample(k) for k in ks)
    expected, newest = [], -1
    for k in ks:
        if k > newest:
            expected.append(k)
            newest = k
    span = buf.between(T0 - PERIOD, T0 + 201 * PERIOD)
    np.testing.assert_array_equal(span.stamp_ns, T0 + np.array(expected, dtype=np.int64) * PERIOD)
    assert buf.stats.accepted + buf.stats.dropped == len(ks)
