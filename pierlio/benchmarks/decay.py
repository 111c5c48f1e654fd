"""The paper's "pushed by hand" test (Figs. 8-9): an initial roll or pitch rate in calm water, then decay."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pierlio.core.errors import SimError
from pierlio.drivers.t200 import T200Model
from pierlio.nav.geometry import FloatArray
from pierlio.nav.sway import suppress_sway
from pierlio.sim import dynamics as dyn
from pierlio.sim import waves
from pierlio.sim.boat import make_allocator, make_model
from pierlio.sim.boat_config import BoatConfig
from pierlio.sim.closed_loop import Policy, RunSettings, Trajectory, simulate

AXES = {"roll": (dyn.PHID, 0), "pitch": (dyn.THETAD, 1)}


@dataclass(frozen=True)
class DecayResult:
    axis: str
    sway_suppression: bool
    initial_rate_rad_s: float
    settle_time_s: float  # until the rate's envelope stays below 10 % of its first peak
    time_s: FloatArray
    rate_rad_s: FloatArray


def settle_time(time_s: FloatArray, rate: FloatArray, fraction: float = 0.1) -> float:
    """First time after which |rate| never again exceeds ``fraction`` of its peak."""
    envelope = np.maximum.accumulate(np.abs(rate)[::-1])[::-1]
    below = np.flatnonzero(envelope < fraction * np.abs(rate).max())
    return float(time_s[below[0]]) if below.size else float("inf")


def run_decay(
    config: BoatConfig,
    t200: T200Model,
    axis: str,
    sway_suppression: bool,
    initial_rate_rad_s: float = 0.5,
    duration_s: float = 6.0,
) -> DecayResult:
    if axis not in AXES:
        raise SimError(f"unknown decay axis '{axis}' (use roll or pitch)")
    index, column = AXES[axis]
    model = make_model(config.hull, config.hydro, config.seakeeping, config.thrusters, waves.calm())
    state = dyn.initial_state()
    state[index] = initial_rate_rad_s
    policy = _sway_only(config, t200) if sway_suppression else None
    settings = RunSettings(
        duration_s=duration_s,
        control_rate_hz=config.controller.control_rate_hz,
        voltage_v=config.thrusters.voltage_v,
    )
    traj: Trajectory = simulate(model, policy, settings, state, t200)
    t = traj.time_ns / 1e9
    rate = traj.body_rates_rad_s[:, column]
    return DecayResult(axis, sway_suppression, initial_rate_rad_s, settle_time(t, rate), t, rate)


def _sway_only(config: BoatConfig, t200: T200Model) -> Policy:
    """No guidance (the boat is pushed by hand), only eqs. (6)-(8) from the body rates."""
    gains = config.controller
    allocator = make_allocator(config.thrusters, t200, gains.use_null_space)

    def policy(stamp_ns: int, st: list[float], rates: tuple[float, float, float]) -> FloatArray:
        return allocator.allocate(suppress_sway(np.zeros(3), rates, gains)).forces_n

    return policy
