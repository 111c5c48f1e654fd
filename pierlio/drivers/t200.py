"""Blue Robotics T200 thruster model: thrust as a function of PWM and supply voltage, and its inverse.

The curves come from the manufacturer's bollard tests (10-20 V, 1100-1900 us, Basic ESC R3). The package
embeds a compact cubic fit of those tables (``t200_fit.py``, derived by ``tools/fit_t200.py``); a user who has
the measured tables can load them instead with :meth:`T200Model.from_tables`. Either way the model is a
per-voltage table of thrust over PWM, interpolated linearly in voltage and in PWM: one code path for both.

Thrust is in newtons (the tables are in kgf and are converted once, on reading). Forward is positive.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from pierlio.core.errors import DriverError
from pierlio.drivers import t200_fit

KGF_TO_N = 9.80665
PWM_MIN_US = 1100.0
PWM_MAX_US = 1900.0
PWM_NEUTRAL_US = 1500.0
FIT_DEGREE = 5

FloatArray = npt.NDArray[np.float64]


def read_table(path: Path) -> tuple[FloatArray, FloatArray]:
    """Read one of Blue Robotics' per-voltage CSV tables: (pwm_us, force_kgf), sorted by PWM."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        pwm = np.array([float(r["pwm_us"]) for r in rows])
        kgf = np.array([float(r["force_kgf"]) for r in rows])
    except (OSError, KeyError, ValueError, TypeError) as err:
        raise DriverError(f"{path}: not a T200 table with pwm_us and force_kgf columns ({err})") from err
    if pwm.size < 10 or not np.all(np.isfinite(kgf)):
        raise DriverError(f"{path}: T200 table has too few rows or non-finite forces")
    order = np.argsort(pwm)
    return pwm[order], kgf[order]


def fit_side(pwm_us: FloatArray, thrust_n: FloatArray, sign: int) -> tuple[float, FloatArray]:
    """Fit one side of the curve (sign +1 forward, -1 reverse) as a cubic through zero at the dead-band edge.

    The edge is halfway between the last zero-thrust sample and the first non-zero one on that side.
    Returns (edge_us, [c1..c5]) with thrust = sum c_k x^k, x in [0, 1] from the edge to the end stop. The end-stop
    sample is weighted heavily so that the fitted force limits equal the measured ones.
    """
    side = (pwm_us - PWM_NEUTRAL_US) * sign > 0
    moving = side & (np.abs(thrust_n) > 0)
    first_moving = pwm_us[moving].min() if sign > 0 else pwm_us[moving].max()
    still = side & (thrust_n == 0)
    last_still = pwm_us[still].max() if sign > 0 else pwm_us[still].min()
    edge = 0.5 * (first_moving + last_still) if still.any() else float(first_moving)
    end = PWM_MAX_US if sign > 0 else PWM_MIN_US
    x = (pwm_us[moving] - edge) / (end - edge)
    design = np.stack([x**k for k in range(1, FIT_DEGREE + 1)], axis=1)
    weight = np.where(np.isclose(x, 1.0), 30.0, 1.0)
    coeffs, *_ = np.linalg.lstsq(design * weight[:, None], thrust_n[moving] * weight, rcond=None)
    return float(edge), np.asarray(coeffs, dtype=np.float64)


def _eval_side(edge: float, coeffs: FloatArray, pwm_us: FloatArray, sign: int) -> FloatArray:
    end = PWM_MAX_US if sign > 0 else PWM_MIN_US
    x = np.clip((pwm_us - edge) / (end - edge), 0.0, None)
    return np.asarray(np.polynomial.polynomial.polyval(x, np.concatenate([[0.0], coeffs])), dtype=np.float64)


@dataclass(frozen=True)
class T200Model:
    """Thrust tables on a common PWM grid, one row per measured supply voltage."""

    voltages_v: FloatArray  # (n_v,), increasing
    pwm_grid_us: FloatArray  # (n_pwm,), increasing, 1100..1900
    thrust_grid_n: FloatArray  # (n_v, n_pwm), made non-decreasing along PWM

    @classmethod
    def default(cls) -> T200Model:
        """The embedded fit of the manufacturer's tables (no data files needed)."""
        grid = np.arange(PWM_MIN_US, PWM_MAX_US + 1.0, 2.0)
        volts = np.array(sorted(t200_fit.CURVES), dtype=np.float64)
        rows = []
        for v in volts:
            edge_lo, edge_hi, rev, fwd = t200_fit.CURVES[int(v)]
            thrust = np.zeros_like(grid)
            thrust[grid > edge_hi] = _eval_side(edge_hi, np.array(fwd), grid[grid > edge_hi], 1)
            thrust[grid < edge_lo] = _eval_side(edge_lo, np.array(rev), grid[grid < edge_lo], -1)
            rows.append(thrust)
        return cls._build(volts, grid, np.array(rows))

    @classmethod
    def from_tables(cls, folder: Path) -> T200Model:
        """Load the measured tables ``T200-<V>V.csv`` from ``folder`` (all must share one PWM grid)."""
        paths = sorted(folder.glob("T200-*V.csv"))
        if not paths:
            raise DriverError(f"{folder}: no T200-<V>V.csv tables found")
        tables = []
        for path in paths:
            try:
                volts = float(path.stem.split("-")[1].rstrip("Vv"))
            except (IndexError, ValueError) as err:
                raise DriverError(f"{path}: cannot read the voltage from the file name") from err
            tables.append((volts, *read_table(path)))
        tables.sort(key=lambda t: t[0])
        grid = tables[0][1]
        if any(t[1].shape != grid.shape or not np.array_equal(t[1], grid) for t in tables):
            raise DriverError(f"{folder}: T200 tables do not share one PWM grid")
        volts_v = np.array([t[0] for t in tables], dtype=np.float64)
        return cls._build(volts_v, grid, np.array([t[2] * KGF_TO_N for t in tables]))

    @classmethod
    def _build(cls, volts: FloatArray, grid: FloatArray, thrust: FloatArray) -> T200Model:
        # Bollard data wobbles by a few grams near the end stops; the inverse needs a monotonic curve.
        return cls(volts, grid, np.maximum.accumulate(thrust, axis=1))

    def _curve(self, voltage_v: float) -> FloatArray:
        lo, hi = float(self.voltages_v[0]), float(self.voltages_v[-1])
        if not np.isfinite(voltage_v) or not lo <= voltage_v <= hi:
            raise DriverError(f"T200 supply voltage {voltage_v} V is outside the measured {lo:g}-{hi:g} V")
        i = int(np.clip(np.searchsorted(self.voltages_v, voltage_v) - 1, 0, len(self.voltages_v) - 2))
        w = (voltage_v - self.voltages_v[i]) / (self.voltages_v[i + 1] - self.voltages_v[i])
        return np.asarray((1 - w) * self.thrust_grid_n[i] + w * self.thrust_grid_n[i + 1], dtype=np.float64)

    def thrust_n(self, pwm_us: npt.ArrayLike, voltage_v: float) -> FloatArray:
        """Thrust in newtons for PWM pulse widths in microseconds (clipped to 1100-1900 us)."""
        pwm = np.clip(np.asarray(pwm_us, dtype=np.float64), PWM_MIN_US, PWM_MAX_US)
        return np.asarray(np.interp(pwm, self.pwm_grid_us, self._curve(voltage_v)), dtype=np.float64)

    def limits_n(self, voltage_v: float) -> tuple[float, float]:
        """(largest reverse thrust, a negative number; largest forward thrust) at this voltage."""
        curve = self._curve(voltage_v)
        return float(curve[0]), float(curve[-1])

    def pwm_us(self, thrust_n: npt.ArrayLike, voltage_v: float) -> FloatArray:
        """PWM for a requested thrust: monotonic, 1500 us for zero, clamped to the limits at this voltage."""
        curve = self._curve(voltage_v)
        want = np.clip(np.asarray(thrust_n, dtype=np.float64), curve[0], curve[-1])
        out = np.full(want.shape, PWM_NEUTRAL_US)
        fwd = self.pwm_grid_us >= PWM_NEUTRAL_US
        out = np.where(want > 0, self._invert(curve[fwd], self.pwm_grid_us[fwd], want), out)
        rev = self.pwm_grid_us <= PWM_NEUTRAL_US
        out = np.where(want < 0, self._invert(-curve[rev][::-1], self.pwm_grid_us[rev][::-1], -want), out)
        return np.asarray(out, dtype=np.float64)

    @staticmethod
    def _invert(thrust_abs: FloatArray, pwm: FloatArray, want_abs: FloatArray) -> FloatArray:
        # Start at the last zero-thrust PWM (the dead-band edge) so tiny thrusts map just outside it.
        start = max(int(np.flatnonzero(thrust_abs <= 0)[-1]), 0) if np.any(thrust_abs <= 0) else 0
        t, p = thrust_abs[start:], pwm[start:]
        keep = np.concatenate([[True], np.diff(t) > 0])  # np.interp needs strictly increasing x
        return np.asarray(np.interp(want_abs, t[keep], p[keep]), dtype=np.float64)
