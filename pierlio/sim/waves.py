"""Wave fields: regular waves and irregular seas (ITTC / JONSWAP) as sums of linear deep-water components.

Each component i has amplitude a_i, frequency w_i, wavenumber k_i = w_i^2 / g, heading beta_i (the
direction it travels, world frame) and phase eps_i; the surface is
eta(x, y, t) = sum a_i cos(k_i (x cos beta_i + y sin beta_i) - w_i t + eps_i).
The field is evaluated at the boat's actual position, so the encounter frequency |w - k U cos(beta)| of a
moving boat comes out by itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pierlio.core.errors import SimError
from pierlio.nav.geometry import FloatArray

G = 9.80665


@dataclass(frozen=True)
class WaveField:
    """Components as parallel arrays (all of one length)."""

    amplitude_m: FloatArray
    omega_rad_s: FloatArray
    heading_rad: FloatArray
    phase_rad: FloatArray

    @property
    def k(self) -> FloatArray:
        return np.asarray(self.omega_rad_s**2 / G, dtype=np.float64)

    @property
    def significant_height_m(self) -> float:
        return float(4.0 * math.sqrt(0.5 * float(np.sum(self.amplitude_m**2))))

    def elevation(self, x: float, y: float, t: float) -> float:
        phase = self._phase(x, y, t)
        return float(np.sum(self.amplitude_m * np.cos(phase)))

    def elevation_at(self, x: FloatArray, y: FloatArray, t: FloatArray) -> FloatArray:
        """The surface at many points and instants at once (arrays of one shape); chunked over components."""
        x, y, t = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(t, float))
        out = np.zeros(x.shape)
        kx, ky = self.k * np.cos(self.heading_rad), self.k * np.sin(self.heading_rad)
        for i in range(self.amplitude_m.size):  # components are few (1 regular, ~100 irregular): loop them
            out += self.amplitude_m[i] * np.cos(kx[i] * x + ky[i] * y - self.omega_rad_s[i] * t + self.phase_rad[i])
        return out

    def _phase(self, x: float, y: float, t: float) -> FloatArray:
        return np.asarray(
            self.k * (x * np.cos(self.heading_rad) + y * np.sin(self.heading_rad))
            - self.omega_rad_s * t
            + self.phase_rad,
            dtype=np.float64,
        )


def calm() -> WaveField:
    empty = np.zeros(0)
    return WaveField(empty, empty, empty, empty)


def regular(height_m: float, period_s: float, heading_rad: float, phase_rad: float = 0.0) -> WaveField:
    """One regular wave; refuses a height above the breaking limit (wavelength / 7)."""
    if not height_m >= 0 or not math.isfinite(height_m):
        raise SimError(f"wave height must be a finite number >= 0, got {height_m}")
    if height_m == 0:
        return calm()
    if not period_s > 0 or not math.isfinite(period_s):
        raise SimError(f"wave period must be a finite number > 0, got {period_s}")
    wavelength = G * period_s**2 / (2 * math.pi)
    if height_m > wavelength / 7:
        raise SimError(
            f"a {height_m:g} m wave of period {period_s:g} s would break (limit: wavelength/7 = {wavelength / 7:.3f} m)"
        )
    w = 2 * math.pi / period_s
    return WaveField(np.array([height_m / 2]), np.array([w]), np.array([heading_rad]), np.array([phase_rad]))


def ittc_spectrum(omega: FloatArray, hs_m: float, t0_s: float) -> FloatArray:
    """ITTC / modified Pierson-Moskowitz S(w) = A w^-5 exp(-B w^-4), A = 487 Hs^2/T0^4, B = 1949/T0^4."""
    a = 487.0 * hs_m**2 / t0_s**4
    b = 1949.0 / t0_s**4
    return np.asarray(a * omega**-5.0 * np.exp(-b * omega**-4.0), dtype=np.float64)


def jonswap_spectrum(omega: FloatArray, hs_m: float, tp_s: float, gamma: float = 3.3) -> FloatArray:
    """JONSWAP shape: a Pierson-Moskowitz spectrum with peak period Tp sharpened by gamma (not normalised)."""
    wp = 2 * math.pi / tp_s
    pm = (5.0 / 16.0) * hs_m**2 * wp**4 * omega**-5.0 * np.exp(-1.25 * (wp / omega) ** 4)
    sigma = np.where(omega <= wp, 0.07, 0.09)
    # The peak enhancement adds energy; the caller rescales the realisation to the requested Hs.
    return np.asarray(pm * gamma ** np.exp(-((omega - wp) ** 2) / (2 * sigma**2 * wp**2)), dtype=np.float64)


def irregular(
    hs_m: float, period_s: float, heading_rad: float, seed: int, spectrum: str = "jonswap", n: int = 60
) -> WaveField:
    """Random-phase realisation of a long-crested sea; deterministic for a seed.

    Frequencies are jittered within their bins so the record does not repeat; the highest components are
    capped at the breaking steepness.
    """
    if not hs_m >= 0 or not math.isfinite(hs_m):
        raise SimError(f"significant wave height must be a finite number >= 0, got {hs_m}")
    if hs_m == 0:
        return calm()
    if not period_s > 0:
        raise SimError(f"wave period must be > 0, got {period_s}")
    rng = np.random.default_rng(seed)
    wp = 2 * math.pi / period_s
    edges = np.linspace(0.4 * wp, 3.5 * wp, n + 1)
    dw = edges[1] - edges[0]
    omega = edges[:-1] + rng.uniform(0.0, 1.0, n) * dw
    if spectrum == "jonswap":
        s = jonswap_spectrum(omega, hs_m, period_s)
    elif spectrum == "ittc":
        s = ittc_spectrum(omega, hs_m, period_s)
    else:
        raise SimError(f"unknown wave spectrum '{spectrum}' (use jonswap or ittc)")
    amp = np.sqrt(2 * s * dw)
    if spectrum == "jonswap":
        amp *= hs_m / (4.0 * math.sqrt(0.5 * float(np.sum(amp**2))))
    amp = np.minimum(amp, (2 * math.pi * G / omega**2) / 14.0)
    return WaveField(amp, omega, np.full(n, heading_rad), rng.uniform(0, 2 * math.pi, n))
