"""The disturbance observer: it recovers a push it was not told about, and only that."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pierlio.core.errors import ConfigError
from pierlio.core.model import validate_mapping
from pierlio.drivers.t200 import T200Model
from pierlio.nav.controller import Controller, Switches
from pierlio.nav.geometry import FloatArray, rot2
from pierlio.nav.mission import square
from pierlio.nav.observer import DisturbanceObserver
from pierlio.nav.params import ObserverParams
from pierlio.sim import dynamics as dyn
from pierlio.sim import waves
from pierlio.sim.boat import make_allocator, make_model
from pierlio.sim.boat_config import load_boat_config

DT = 0.02
CONFIG = load_boat_config()
PARAMS = CONFIG.controller.observer


def params(**kw: object) -> ObserverParams:
    return ObserverParams.model_validate({**PARAMS.model_dump(), **kw})


class PointBoat:
    """Surge and sway at a fixed heading: the observer's nominal model, integrated finely, plus a push."""

    def __init__(self, p: ObserverParams, theta_rad: float) -> None:
        self.p, self.theta = p, theta_rad
        self.v_B = np.zeros(2)
        self.thrust_B = np.zeros(2)

    def advance(self, command_B: FloatArray, push_B: FloatArray, dt_s: float, sub: int = 40) -> FloatArray:
        h = dt_s / sub
        p = self.p
        m, dl, dq = (np.asarray(x, dtype=np.float64) for x in (p.mass_kg, p.damping_linear, p.damping_quadratic))
        for _ in range(sub):
            self.thrust_B = self.thrust_B + h / self.p.thrust_lag_s * (command_B - self.thrust_B)
            drag = dl * self.v_B + dq * np.abs(self.v_B) * self.v_B
            self.v_B = self.v_B + h * (self.thrust_B + push_B - drag) / m
        return rot2(self.theta) @ self.v_B  # world-frame velocity, what the controller is given


def test_a_steady_push_is_recovered_while_the_thrusters_work() -> None:
    rng = np.random.default_rng(4)
    push = np.array([12.0, -7.0])
    boat, obs = PointBoat(PARAMS, 0.3), DisturbanceObserver(params(lead_thrust_lag=False))
    command, est = np.zeros(2), np.zeros(2)
    for k in range(200):
        if k % 10 == 0:  # a new thrust command every 0.2 s, held in between
            command = rng.uniform(-30, 30, 2)
        obs.applied(command)
        v_S = boat.advance(command, push, DT)
        est = obs.update(v_S, boat.theta, 0.0, DT)
    np.testing.assert_allclose(est, push, atol=0.3)
    comp = obs.compensation_B_n(boat.theta)
    np.testing.assert_allclose(comp, -PARAMS.gain * est)


def test_an_oscillating_push_comes_through_the_low_pass() -> None:
    # 70 N at 0.5 Hz, the first-order force of 30 cm / 2 s waves: the estimate has the first-order filter's
    # gain and lag, plus half a control period (the acceleration is a difference of two samples).
    # The lead on the thrusters' lag then puts the compensation atan(w tau) ahead of the estimate.
    f_hz, amp = 0.5, 70.0
    assert PARAMS.lead_thrust_lag
    boat, obs = PointBoat(PARAMS, 0.0), DisturbanceObserver(PARAMS)
    t = np.arange(600) * DT
    est, comp = np.zeros(t.size), np.zeros(t.size)
    for k, tk in enumerate(t):
        obs.applied(np.zeros(2))
        v_S = boat.advance(np.zeros(2), np.array([amp * math.sin(2 * math.pi * f_hz * (tk + DT / 2)), 0.0]), DT)
        est[k] = obs.update(v_S, 0.0, 0.0, DT)[0]
        comp[k] = obs.compensation_B_n(0.0)[0]
    keep = t > 4.0
    w = 2 * math.pi * f_hz
    t_est = t[keep] + DT  # each estimate is made at the end of its control period
    basis = np.stack([np.sin(w * t_est), np.cos(w * t_est)], axis=1)

    def phasor(x: FloatArray) -> complex:
        s, c = np.linalg.lstsq(basis, x[keep], rcond=None)[0]
        return complex(s, c)  # angle: how far ahead of sin(w t)

    ratio = f_hz / PARAMS.cutoff_hz
    e = phasor(est)
    assert abs(e) == pytest.approx(amp / math.sqrt(1 + ratio**2), rel=0.03)
    lag_deg = -math.degrees(np.angle(e))
    expected = math.degrees(math.atan(ratio))
    assert expected - 1.0 < lag_deg < expected + 4.0
    ahead = phasor(-comp / PARAMS.gain) / e
    tau_w = w * PARAMS.thrust_lag_s
    assert abs(ahead) == pytest.approx(math.hypot(1.0, tau_w), rel=0.03)
    assert math.degrees(np.angle(ahead)) == pytest.approx(math.degrees(math.atan(tau_w)), abs=3.0)


def _calm_turning_run(with_coriolis_mass: tuple[float, float]) -> float:
    """Largest estimate while the simulated boat accelerates and turns in calm water (no push at all)."""
    model = make_model(CONFIG.hull, CONFIG.hydro, CONFIG.seakeeping, CONFIG.thrusters, waves.calm())
    alloc = make_allocator(CONFIG.thrusters, T200Model.default(), True)
    obs = DisturbanceObserver(params(mass_kg=with_coriolis_mass))
    st, t, worst = dyn.initial_state(), 0.0, 0.0
    for k in range(500):
        f_R = np.array([30.0, 8.0 * math.sin(0.02 * k), 6.0 if k < 300 else -6.0])
        forces = alloc.allocate(f_R).forces_n
        obs.applied(alloc.A @ forces)
        for _ in range(4):
            st = model.step(t, st, forces.tolist(), DT / 4)
            t += DT / 4
        c, s = math.cos(st[dyn.PSI]), math.sin(st[dyn.PSI])
        v_S = np.array([c * st[dyn.U] - s * st[dyn.V], s * st[dyn.U] + c * st[dyn.V]])
        est = obs.update(v_S, st[dyn.PSI], dyn.body_rates(st)[2], DT)
        if k > 50:
            worst = max(worst, float(np.hypot(*est)))
    return worst


def test_turning_in_calm_water_is_not_mistaken_for_a_push() -> None:
    # The simulator's own boat (not the observer's model) in calm water: with the model's masses right, the
    # Coriolis/Munk terms of a turn are explained, not reported; with equal masses they would show up.
    m = CONFIG.hull.mass_kg
    right = (m + CONFIG.hydro.added_mass_surge_kg, m + CONFIG.hydro.added_mass_sway_kg)
    assert _calm_turning_run(right) < 1.5
    # The same run with the mass ratio wrong shows the test can tell (the Munk term is then misread).
    assert _calm_turning_run((right[0], right[0])) > 3.0


def test_the_simulated_wave_force_is_what_it_estimates() -> None:
    # A drifting boat in 30 cm / 2 s head seas: the estimate follows the simulator's first-order wave force.
    model = make_model(CONFIG.hull, CONFIG.hydro, CONFIG.seakeeping, CONFIG.thrusters, waves.regular(0.3, 2.0, 0.0))
    obs = DisturbanceObserver(PARAMS)
    st, t = dyn.initial_state(), 0.0
    est, truth = [], []
    for _ in range(400):
        obs.applied(np.zeros(3))
        f_mid = model.wave_loads(st[dyn.X], st[dyn.Y], st[dyn.PSI], t + DT / 2)[3]
        for _ in range(4):
            st = model.step(t, st, [0.0] * 4, DT / 4)
            t += DT / 4
        c, s = math.cos(st[dyn.PSI]), math.sin(st[dyn.PSI])
        v_S = np.array([c * st[dyn.U] - s * st[dyn.V], s * st[dyn.U] + c * st[dyn.V]])
        est.append(obs.update(v_S, st[dyn.PSI], 0.0, DT)[0])
        truth.append(f_mid)
    e, f = np.array(est[100:]), np.array(truth[100:])
    assert np.ptp(f) > 100.0  # the push really is about +-70 N
    assert np.corrcoef(e, f)[0, 1] > 0.97
    assert np.std(e) == pytest.approx(np.std(f), rel=0.1)


def test_compensation_is_bounded_and_opposes_the_estimate() -> None:
    obs = DisturbanceObserver(params(max_force_n=20.0, gain=0.5))
    obs.estimate_B_n = np.array([300.0, -400.0])
    comp = obs.compensation_B_n(0.4)
    assert float(np.hypot(*comp)) == pytest.approx(20.0)
    np.testing.assert_allclose(comp / 20.0, [-0.6, 0.8])


@pytest.mark.parametrize("theta", [0.0, 1.2])
def test_a_steady_push_along_the_path_is_left_to_help(theta: float) -> None:
    obs = DisturbanceObserver(params(gain=1.0, max_force_n=100.0))
    u = np.array([0.0, 1.0])  # travelling along +y of S
    push_S = np.array([3.0, 10.0])  # mostly along the path, a little across it
    obs.estimate_B_n, obs.mean_S_n = rot2(theta).T @ push_S, push_S
    spared = rot2(theta) @ obs.compensation_B_n(theta, u)
    np.testing.assert_allclose(spared, [-3.0, 0.0], atol=1e-12)  # only the cross-track part is cancelled
    np.testing.assert_allclose(rot2(theta) @ obs.compensation_B_n(theta), -push_S, atol=1e-12)  # at a waypoint
    # A push against the direction of travel is cancelled whole.
    obs.estimate_B_n, obs.mean_S_n = rot2(theta).T @ -push_S, -push_S
    np.testing.assert_allclose(rot2(theta) @ obs.compensation_B_n(theta, u), push_S, atol=1e-12)
    # Only the steady part is spared: a wave-frequency swing on top of it is still cancelled.
    obs.estimate_B_n, obs.mean_S_n = rot2(theta).T @ np.array([0.0, 50.0]), push_S
    np.testing.assert_allclose(rot2(theta) @ obs.compensation_B_n(theta, u), [0.0, -40.0], atol=1e-12)


def _controller(gain: float, path_following: bool) -> Controller:
    gains = CONFIG.controller.model_copy(update={"observer": params(gain=gain), "K_I": 0.0})
    alloc = make_allocator(CONFIG.thrusters, T200Model.default(), True)
    return Controller(gains, alloc, square(), Switches(sway_suppression=False, path_following=path_following))


def test_gain_zero_and_heading_for_the_corner_keep_the_papers_law() -> None:
    assert _controller(0.0, True).observer is None
    assert _controller(1.0, False).observer is None
    ctrl = _controller(0.0, True)
    g = ctrl.gains
    rng = np.random.default_rng(7)
    for _ in range(5):
        pose = np.array([rng.uniform(0.5, 4.0), rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5)])
        vel = rng.uniform(-0.4, 0.4, 2)
        out = ctrl.step(0, pose, vel, [0.0, 0.0, 0.0], DT)
        f = rot2(pose[2]).T @ (g.K_P * out.d_m - g.K_D * vel)
        f *= min(1.0, g.max_force_n / float(np.hypot(*f)))
        np.testing.assert_allclose(out.f_R_cmd[:2], f, atol=1e-9)  # eq. (21), nothing added
        np.testing.assert_array_equal(out.compensation_B_n, [0.0, 0.0])


def test_the_observer_acts_when_following_a_path() -> None:
    ctrl = _controller(1.0, True)
    assert ctrl.observer is not None
    ctrl.step(0, [1.0, 0.0, 0.0], [0.0, 0.0], [0.0, 0.0, 0.0], DT)
    # Standing still although the thrusters pushed forward: something pushes back.
    out = ctrl.step(20_000_000, [1.0, 0.0, 0.0], [0.0, 0.0], [0.0, 0.0, 0.0], DT)
    assert out.compensation_B_n[0] > 0.5


@pytest.mark.parametrize(("key", "value", "where"), [("gain", 1.5, "gain"), ("mass_kg", (58.0, -1.0), "mass_kg.1")])
def test_a_bad_observer_value_is_one_line_naming_the_key(key: str, value: object, where: str) -> None:
    data = CONFIG.controller.model_dump()
    data["observer"][key] = value
    with pytest.raises(ConfigError, match=rf"'observer\.{where}'"):
        validate_mapping(type(CONFIG.controller), data, "boat.yaml")
