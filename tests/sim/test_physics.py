"""Physics sanity of the boat model: free decay, steady wave response, determinism, wave inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import find_peaks

from pierlio.core.errors import SimError
from pierlio.drivers.t200 import T200Model
from pierlio.sim import dynamics as dyn
from pierlio.sim import waves
from pierlio.sim.boat import make_model
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.closed_loop import RunSettings, simulate

CONFIG = load_boat_config()
T200 = T200Model.default()


def run(field: waves.WaveField, state: list[float], duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    model = make_model(CONFIG.hull, CONFIG.hydro, CONFIG.seakeeping, CONFIG.thrusters, field)
    traj = simulate(model, None, RunSettings(duration_s=duration_s, control_rate_hz=200), state, T200)
    return traj.time_ns / 1e9, traj.heave_roll_pitch


@pytest.mark.parametrize(("mode", "index"), [(0, dyn.Z), (1, dyn.PHI), (2, dyn.THETA)])
def test_free_decay_has_the_configured_period_and_damping(mode: int, index: int) -> None:
    state = dyn.initial_state()
    state[index] = 0.05
    t, hrp = run(waves.calm(), state, 4.0)
    x = hrp[:, mode]
    peaks, _ = find_peaks(x)
    assert len(peaks) >= 2
    damped_period = float(np.mean(np.diff(t[peaks[:2]]))) if len(peaks) >= 2 else math.nan
    delta = math.log(x[peaks[0]] / x[peaks[1]])
    zeta = delta / math.sqrt(4 * math.pi**2 + delta**2)
    natural = damped_period * math.sqrt(1 - zeta**2)
    assert natural == pytest.approx(CONFIG.seakeeping.natural_period_s[mode], rel=0.10)
    assert zeta == pytest.approx(CONFIG.seakeeping.damping_ratio[mode], rel=0.10)


def test_steady_heave_in_a_long_wave_matches_the_oscillator() -> None:
    height, period = 0.2, 4.0
    t, hrp = run(waves.regular(height, period, 0.0), dyn.initial_state(), 30.0)
    steady = hrp[t > 15, 0]
    measured = 0.5 * (steady.max() - steady.min())
    w, k = 2 * math.pi / period, (2 * math.pi / period) ** 2 / waves.G
    s = k * CONFIG.hull.length_m / 2
    forcing = height / 2 * math.exp(-k * CONFIG.hull.draft_m) * math.sin(s) / s
    wn, zeta = 2 * math.pi / CONFIG.seakeeping.natural_period_s[0], CONFIG.seakeeping.damping_ratio[0]
    analytic = forcing * wn**2 / math.hypot(wn**2 - w**2, 2 * zeta * wn * w)
    assert measured == pytest.approx(analytic, rel=0.15)
    # Above a 2 s period the boat follows the surface.
    assert measured == pytest.approx(height / 2, rel=0.15)


def test_roll_resonates_in_beam_seas_near_its_natural_period() -> None:
    # Roll per unit wave slope: about 1 (follows the surface) at 3 s, amplified near the 0.9 s natural
    # period even after the beam's Froude-Krylov reduction. (In head seas a 1 s wave is about as long as the
    # 1.2 m hull, so pitch excitation cancels along it instead: a real effect, not tested here.)
    amp = {}
    for period in (1.1, 3.0):
        height = 0.05
        t, hrp = run(waves.regular(height, period, math.pi / 2), dyn.initial_state(), 20.0)
        slope = math.pi * height / (waves.G * period**2 / (2 * math.pi))
        amp[period] = np.abs(hrp[t > 10, 1]).max() / slope
    assert amp[3.0] == pytest.approx(1.0, abs=0.1)
    assert amp[1.1] > 1.1 * amp[3.0]


def test_runs_are_deterministic_for_a_seed() -> None:
    a = waves.irregular(0.3, 2.0, 0.3, seed=7)
    b = waves.irregular(0.3, 2.0, 0.3, seed=7)
    c = waves.irregular(0.3, 2.0, 0.3, seed=8)
    np.testing.assert_array_equal(a.phase_rad, b.phase_rad)
    assert not np.array_equal(a.phase_rad, c.phase_rad)
    _, h1 = run(a, dyn.initial_state(), 3.0)
    _, h2 = run(b, dyn.initial_state(), 3.0)
    np.testing.assert_array_equal(h1, h2)


@pytest.mark.parametrize("spectrum", ["jonswap", "ittc"])
def test_irregular_sea_has_the_requested_significant_height(spectrum: str) -> None:
    sea = waves.irregular(0.3, 2.5, 0.0, seed=1, spectrum=spectrum, n=200)
    assert sea.significant_height_m == pytest.approx(0.3, rel=0.15)


@pytest.mark.parametrize(
    ("height", "period", "match"),
    [(-0.1, 2.0, "height"), (0.3, 0.0, "period"), (0.5, 1.0, "break"), (float("nan"), 2.0, "height")],
)
def test_bad_wave_input_is_a_clear_error(height: float, period: float, match: str) -> None:
    with pytest.raises(SimError, match=match):
        waves.regular(height, period, 0.0)


def test_unknown_spectrum_is_an_error() -> None:
    with pytest.raises(SimError, match="spectrum"):
        waves.irregular(0.3, 2.0, 0.0, seed=1, spectrum="bretschneider")


def test_horizontal_wave_force_matches_the_froude_krylov_estimate() -> None:
    height, period = 0.3, 2.0
    model = make_model(CONFIG.hull, CONFIG.hydro, CONFIG.seakeeping, CONFIG.thrusters, waves.regular(height, period, 0))
    fx = np.array([model.wave_loads(0.0, 0.0, 0.0, t)[3] for t in np.linspace(0, period, 400, endpoint=False)])
    w = 2 * math.pi / period
    k = w * w / waves.G
    s = k * CONFIG.hull.length_m / 2
    first_order = CONFIG.hull.mass_kg * height / 2 * w * w * math.exp(-k * CONFIG.hull.draft_m / 2) * math.sin(s) / s
    drift = 0.5 * 1000 * waves.G * (height / 2) ** 2 * 2 * CONFIG.hull.hull_width_m
    drift *= 1 - math.exp(-2 * k * CONFIG.hull.draft_m)
    assert 0.5 * (fx.max() - fx.min()) == pytest.approx(first_order, rel=0.02)
    assert fx.mean() == pytest.approx(drift, rel=0.02)
