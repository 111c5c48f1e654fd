"""The T200 model: the embedded fit against Blue Robotics' measured tables, and its inverse."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pierlio.core.errors import DriverError
from pierlio.drivers.t200 import KGF_TO_N, T200Model, read_table

VOLTAGES = [10, 12, 14, 16, 18, 20]


@pytest.fixture(scope="module")
def model() -> T200Model:
    return T200Model.default()


@pytest.mark.parametrize("volts", VOLTAGES)
def test_embedded_fit_matches_the_measured_table(model: T200Model, shared_data: Path, volts: int) -> None:
    pwm, kgf = read_table(shared_data / "t200" / f"T200-{volts}V.csv")
    measured = kgf * KGF_TO_N
    err = model.thrust_n(pwm, volts) - measured
    span = measured.max() - measured.min()
    assert np.sqrt(np.mean(err**2)) < 0.01 * span  # RMS within 1 % of the range
    assert np.abs(err).max() < 0.025 * span
    lo, hi = model.limits_n(volts)
    assert lo == pytest.approx(measured.min(), rel=0.005)
    assert hi == pytest.approx(measured.max(), rel=0.005)


def test_limits_at_16_v_are_asymmetric(model: T200Model) -> None:
    lo, hi = model.limits_n(16.0)
    assert lo == pytest.approx(-4.069 * KGF_TO_N, abs=0.2)
    assert hi == pytest.approx(5.245 * KGF_TO_N, abs=0.2)


def test_loading_the_tables_interpolates_between_voltages(shared_data: Path) -> None:
    tables = T200Model.from_tables(shared_data / "t200")
    f14, f16 = tables.thrust_n(1800, 14), tables.thrust_n(1800, 16)
    assert float(f14) < float(tables.thrust_n(1800, 15)) < float(f16)
    assert float(tables.thrust_n(1800, 15)) == pytest.approx(0.5 * (float(f14) + float(f16)))


@pytest.mark.parametrize("volts", [10.0, 13.3, 16.0, 20.0])
def test_inverse_is_monotonic_and_honours_the_dead_band(model: T200Model, volts: float) -> None:
    lo, hi = model.limits_n(volts)
    thrust = np.linspace(lo, hi, 801)
    pwm = model.pwm_us(thrust, volts)
    assert np.all(np.diff(pwm) >= 0)
    assert model.pwm_us(0.0, volts) == 1500.0
    # The smallest non-zero thrust in either direction jumps over the dead band, never into it.
    tiny_fwd, tiny_rev = model.pwm_us([1e-3, -1e-3], volts)
    assert tiny_fwd > 1525 and tiny_rev < 1475
    np.testing.assert_allclose(model.thrust_n(pwm, volts), thrust, atol=0.05)


def test_requests_beyond_the_limits_are_clamped(model: T200Model) -> None:
    np.testing.assert_array_equal(model.pwm_us([1e6, -1e6], 16), [1900.0, 1100.0])


@pytest.mark.parametrize("volts", [9.0, 21.0, float("nan")])
def test_voltage_outside_the_measured_range_is_an_error(model: T200Model, volts: float) -> None:
    with pytest.raises(DriverError, match="outside the measured"):
        model.thrust_n(1700, volts)


def test_a_bad_table_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "T200-16V.csv"
    bad.write_text("pwm_us,rpm\n1100,3\n")
    with pytest.raises(DriverError, match="force_kgf"):
        read_table(bad)
    with pytest.raises(DriverError, match="no T200"):
        T200Model.from_tables(tmp_path / "empty")
