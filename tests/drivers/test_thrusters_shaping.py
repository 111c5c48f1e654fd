"""PC-side shaping through the real T200 model: force clamping, PWM range, slew limit, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pierlio.core.errors import DriverError
from pierlio.drivers.t200 import T200Model
from pierlio.drivers.thrusters.shaping import PwmShaper, ShapingConfig

MS = 1_000_000
MODEL = T200Model.default()


def settled(forces: tuple[float, ...], volts: float | None = 16.0) -> PwmShaper:
    """A shaper that has had plenty of time to reach ``forces``."""
    sh = PwmShaper(MODEL)
    sh.reset(0)
    for k in range(1, 40):
        sh.shape(forces, volts, k * 100 * MS)
    return sh


def test_zero_force_is_neutral() -> None:
    sh = settled((0.0, 0.0, 0.0, 0.0))
    assert sh.shape((0.0, 0.0, 0.0, 0.0), 16.0, 5000 * MS).pwm_us == (1500, 1500, 1500, 1500)


def test_forces_map_through_the_t200_curve_at_the_measured_voltage() -> None:
    forces = (10.0, -10.0, 20.0, 0.0)
    for volts in (12.0, 16.0, 20.0):
        sh = settled(forces, volts)
        got = sh.shape(forces, volts, 5000 * MS)
        assert got.forces_clamped == 0 and not got.rate_limited
        want = np.round(MODEL.pwm_us(np.array(forces), volts))
        assert got.pwm_us == tuple(int(w) for w in want)
        # Round trip: the pulse widths sent give back the forces asked for, within a rounding microsecond.
        back = MODEL.thrust_n(np.array(got.pwm_us, dtype=float), volts)
        assert np.allclose(back, forces, atol=0.35)


def test_out_of_range_forces_are_clamped_and_counted() -> None:
    lo, hi = MODEL.limits_n(16.0)
    sh = settled((500.0, -500.0, hi, 0.0))
    got = sh.shape((500.0, -500.0, hi, 0.0), 16.0, 5000 * MS)
    assert got.forces_clamped == 2
    assert got.pwm_us[0] == 1900 and got.pwm_us[1] == 1100
    assert lo < 0 < hi


def test_missing_or_odd_voltage_uses_the_nominal_or_clips() -> None:
    sh = PwmShaper(MODEL)
    assert sh.voltage_for(None) == 16.0
    assert sh.voltage_for(25.0) == 20.0
    assert sh.voltage_for(3.0) == 10.0


def test_slew_limit_bounds_every_step() -> None:
    sh = PwmShaper(MODEL, ShapingConfig(slew_us_per_s=1000.0))
    sh.reset(0)
    first = sh.shape((60.0, -60.0, 60.0, -60.0), 16.0, 20 * MS)  # 20 ms at 1000 us/s: 20 us
    assert first.pwm_us == (1520, 1480, 1520, 1480) and first.rate_limited
    # A long silence does not license a jump: dt is capped at max_step_interval_ns (100 ms).
    later = sh.shape((60.0, -60.0, 60.0, -60.0), 16.0, 10_000 * MS)
    assert later.pwm_us == (1620, 1380, 1620, 1380)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-80, 80), st.floats(-80, 80), st.floats(-80, 80), st.floats(-80, 80)),
        min_size=1,
        max_size=25,
    ),
    st.floats(10.0, 20.0),
)
def test_any_force_sequence_stays_in_range_and_slew(seq: list[tuple[float, ...]], volts: float) -> None:
    sh = PwmShaper(MODEL, ShapingConfig(slew_us_per_s=2000.0))
    sh.reset(0)
    prev = np.full(4, 1500)
    for k, forces in enumerate(seq, start=1):
        out = np.array(sh.shape(forces, volts, k * 10 * MS).pwm_us)
        assert np.all((out >= 1100) & (out <= 1900))
        assert np.all(np.abs(out - prev) <= 21)  # 20 us per 10 ms, plus a rounding microsecond
        prev = out


def test_bad_forces_are_refused() -> None:
    sh = PwmShaper(MODEL)
    with pytest.raises(DriverError, match="four finite forces"):
        sh.shape((1.0, float("nan"), 0.0, 0.0), 16.0, 0)
    with pytest.raises(DriverError, match="four finite forces"):
        sh.shape((1.0, 2.0, 3.0), 16.0, 0)


def test_config_refuses_unknown_keys_and_bad_order() -> None:
    with pytest.raises(ValueError, match="extra"):
        ShapingConfig.model_validate({"slew_us_per_sec": 3})
    with pytest.raises(ValueError, match="nominal"):
        ShapingConfig(nominal_voltage_v=25.0)
