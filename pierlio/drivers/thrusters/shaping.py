"""PC-side command shaping: forces in newtons -> clamped, rate-limited ESC pulse widths.

The order matters: forces are clamped to what a T200 can give at the measured supply voltage (so the curve
is never asked for the impossible), turned into PWM through the curve, clamped again to the ESC's pulse
range (defence in depth: the firmware clamps too), and finally slewed toward the target no faster than
``slew_us_per_s``, which keeps the current spikes and the hull's jerk down.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
from pydantic import Field, model_validator

from pierlio.core.errors import DriverError
from pierlio.core.model import StrictModel
from pierlio.drivers.thrusters.protocol import Pwm4

FloatArray = npt.NDArray[np.float64]
NEUTRAL_US = 1500.0


class ThrustCurve(Protocol):
    """What shaping needs from a thruster model (pierlio.drivers.t200.T200Model provides it)."""

    def pwm_us(self, thrust_n: npt.ArrayLike, voltage_v: float) -> FloatArray: ...

    def limits_n(self, voltage_v: float) -> tuple[float, float]: ...


class ShapingConfig(StrictModel):
    """Limits the PC enforces before anything reaches the wire."""

    slew_us_per_s: float = Field(default=2000.0, gt=0.0)
    # A long pause between commands must not license one big jump: dt is capped at this.
    max_step_interval_ns: int = Field(default=100_000_000, gt=0)
    pwm_min_us: float = Field(default=1100.0, ge=1000.0, le=NEUTRAL_US)
    pwm_max_us: float = Field(default=1900.0, ge=NEUTRAL_US, le=2000.0)
    # The T200 tables span 10-20 V; a reading outside is clipped into it rather than refused.
    voltage_min_v: float = Field(default=10.0, gt=0.0)
    voltage_max_v: float = Field(default=20.0, gt=0.0)
    nominal_voltage_v: float = Field(default=16.0, gt=0.0)

    @model_validator(mode="after")
    def _ordered(self) -> ShapingConfig:
        if not self.voltage_min_v <= self.nominal_voltage_v <= self.voltage_max_v:
            raise ValueError("need voltage_min_v <= nominal_voltage_v <= voltage_max_v")
        return self


@dataclass(frozen=True, slots=True)
class Shaped:
    """One shaping step: what goes on the wire and what had to be cut to get there."""

    pwm_us: Pwm4
    target_pwm_us: Pwm4
    forces_clamped: int
    pwm_clamped: int
    voltage_v: float

    @property
    def rate_limited(self) -> bool:
        return self.pwm_us != self.target_pwm_us


def _pwm4(values: FloatArray) -> Pwm4:
    r = [round(float(v)) for v in values]
    return (r[0], r[1], r[2], r[3])


class PwmShaper:
    """Stateful because of the slew limit: it remembers the last pulse widths it emitted and when."""

    def __init__(self, curve: ThrustCurve, config: ShapingConfig | None = None) -> None:
        self.curve = curve
        self.config = config or ShapingConfig()
        self._last_us = np.full(4, NEUTRAL_US)
        self._last_ns: int | None = None

    def reset(self, now_ns: int) -> None:
        """Start again from neutral (after arming, or after the firmware went neutral on its own)."""
        self._last_us = np.full(4, NEUTRAL_US)
        self._last_ns = now_ns

    def voltage_for(self, measured_v: float | None) -> float:
        cfg = self.config
        v = cfg.nominal_voltage_v if measured_v is None else measured_v
        return float(np.clip(v, cfg.voltage_min_v, cfg.voltage_max_v))

    def shape(self, forces_n: tuple[float, ...], measured_v: float | None, now_ns: int) -> Shaped:
        """Forces T1..T4 in newtons -> the next pulse widths to send."""
        forces = np.asarray(forces_n, dtype=np.float64)
        if forces.shape != (4,) or not np.all(np.isfinite(forces)):
            raise DriverError(f"thrust command needs four finite forces in newtons, got {forces_n!r}")
        volts = self.voltage_for(measured_v)
        lo_n, hi_n = self.curve.limits_n(volts)
        safe = np.clip(forces, lo_n, hi_n)
        target = np.asarray(self.curve.pwm_us(safe, volts), dtype=np.float64)
        in_range = np.clip(target, self.config.pwm_min_us, self.config.pwm_max_us)
        out = self._slew(in_range, now_ns)
        return Shaped(
            pwm_us=_pwm4(out),
            target_pwm_us=_pwm4(in_range),
            forces_clamped=int(np.count_nonzero(safe != forces)),
            pwm_clamped=int(np.count_nonzero(in_range != target)),
            voltage_v=volts,
        )

    def _slew(self, target: FloatArray, now_ns: int) -> FloatArray:
        last_ns = now_ns if self._last_ns is None else self._last_ns
        dt_ns = min(max(now_ns - last_ns, 0), self.config.max_step_interval_ns)
        step = self.config.slew_us_per_s * dt_ns / 1e9
        out: FloatArray = self._last_us + np.clip(target - self._last_us, -step, step)
        self._last_us, self._last_ns = out, now_ns
        return out
