"""Closed-loop runs: the boat model integrated at the physics rate, a control policy at the control rate.

The policy sees the true state here (sensor models and the estimator come in later layers); whatever it
asks of the thrusters goes through the T200 curve (force -> PWM -> force, so the dead band and limits are
real) and then the thrusters' first-order lag inside the dynamics.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pierlio.core.errors import SimError
from pierlio.drivers.t200 import T200Model
from pierlio.nav.controller import Controller, ControlOutput
from pierlio.nav.geometry import FloatArray
from pierlio.nav.start_frame import StartFrame
from pierlio.sim import dynamics as dyn

# (stamp_ns, state, body_rates) -> four thruster forces (N), or None when the run should end.
Policy = Callable[[int, list[float], tuple[float, float, float]], "FloatArray | None"]


@dataclass(frozen=True)
class Trajectory:
    """The true motion, sampled at the control rate. World frame: x east/forward, y left, z up."""

    time_ns: npt.NDArray[np.int64]
    pose_xy_psi: FloatArray  # (n, 3)
    velocity_xy_m_s: FloatArray  # (n, 2), world frame
    heave_roll_pitch: FloatArray  # (n, 3): m, rad, rad
    body_rates_rad_s: FloatArray  # (n, 3): roll, pitch, yaw rate in the body frame
    thrust_n: FloatArray  # (n, 4): actual thruster forces
    segment: npt.NDArray[np.int64]  # (n,) active mission segment (-1 without a mission)
    # Every physics step's full state (n_phys, 16) from t = 0, when the run was asked to keep them.
    states: FloatArray | None = None
    physics_rate_hz: float = 0.0

    @property
    def duration_s(self) -> float:
        return float(self.time_ns[-1] - self.time_ns[0]) / 1e9 if self.time_ns.size else 0.0


@dataclass(frozen=True)
class RunSettings:
    duration_s: float
    physics_rate_hz: float = 200.0
    control_rate_hz: float = 50.0
    voltage_v: float = 16.0
    keep_states: bool = False  # keep every physics step (sensor simulation samples them)

    def __post_init__(self) -> None:
        if not (self.duration_s > 0 and math.isfinite(self.duration_s)):
            raise SimError(f"duration must be a positive number of seconds, got {self.duration_s}")
        if self.physics_rate_hz < 200:
            raise SimError("the physics rate must be at least 200 Hz")
        ratio = self.physics_rate_hz / self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
            raise SimError("the physics rate must be a whole multiple of the control rate")


def simulate(
    model: dyn.BoatModel,
    policy: Policy | None,
    settings: RunSettings,
    state0: list[float],
    t200: T200Model,
    segment_of: Callable[[], int] | None = None,
) -> Trajectory:
    """Integrate until ``settings.duration_s`` or until the policy returns None."""
    h = 1.0 / settings.physics_rate_hz
    sub = round(settings.physics_rate_hz / settings.control_rate_hz)
    n_ctrl = int(settings.duration_s * settings.control_rate_hz)
    dt_ns = round(1e9 / settings.control_rate_hz)
    log = np.zeros((n_ctrl + 1, 16))
    seg = np.full(n_ctrl + 1, -1, dtype=np.int64)
    state, cmd = list(state0), [0.0, 0.0, 0.0, 0.0]
    t = 0.0
    n = 0
    states: list[list[float]] = [state] if settings.keep_states else []
    for i in range(n_ctrl + 1):
        rates = dyn.body_rates(state)
        _log_row(log[i], state, rates)
        seg[i] = segment_of() if segment_of is not None else -1
        n = i + 1
        if i == n_ctrl:
            break
        if policy is not None:
            forces = policy(i * dt_ns, state, rates)
            if forces is None:
                break
            # The ESCs only know PWM: a force becomes the pulse width that gives it, then the force that gives.
            cmd = t200.thrust_n(t200.pwm_us(forces, settings.voltage_v), settings.voltage_v).tolist()
        for _ in range(sub):
            state = model.step(t, state, cmd, h)
            t += h
            if settings.keep_states:
                states.append(state)
        if not all(math.isfinite(v) for v in state):
            raise SimError(f"the simulation diverged at t = {t:.2f} s (check the boat's parameters)")
    log = log[:n]
    return Trajectory(
        time_ns=np.arange(n, dtype=np.int64) * dt_ns,
        pose_xy_psi=log[:, 0:3],
        velocity_xy_m_s=log[:, 3:5],
        heave_roll_pitch=log[:, 5:8],
        body_rates_rad_s=log[:, 8:11],
        thrust_n=log[:, 11:15],
        segment=seg[:n],
        states=np.array(states[: (n - 1) * sub + 1]) if settings.keep_states else None,
        physics_rate_hz=settings.physics_rate_hz,
    )


def _log_row(row: FloatArray, st: list[float], rates: tuple[float, float, float]) -> None:
    c, s = math.cos(st[dyn.PSI]), math.sin(st[dyn.PSI])
    u, v = st[dyn.U], st[dyn.V]
    row[0:3] = st[dyn.X], st[dyn.Y], st[dyn.PSI]
    row[3:5] = c * u - s * v, s * u + c * v
    row[5:8] = st[dyn.Z], st[dyn.PHI], st[dyn.THETA]
    row[8:11] = rates
    row[11:15] = st[dyn.F0 : dyn.F0 + 4]


def controller_policy(
    controller: Controller,
    start: StartFrame,
    control_rate_hz: float,
    observe: Callable[[ControlOutput], None] | None = None,
    end_when_done: bool = True,
) -> Policy:
    """Drive a mission controller from the true state; the run ends 2 s after the mission is done, or, with
    ``end_when_done`` False, goes on with the controller holding the last waypoint (it steers to it once done).

    ``observe``, when given, sees every step's full output (for metrics such as saturation).
    """
    dt = 1.0 / control_rate_hz
    done_at: list[int] = []

    def policy(stamp_ns: int, st: list[float], rates: tuple[float, float, float]) -> FloatArray | None:
        pose_S = start.to_start([st[dyn.X], st[dyn.Y], st[dyn.PSI]])
        c, s = math.cos(st[dyn.PSI]), math.sin(st[dyn.PSI])
        vel_S = start.velocity_to_start([c * st[dyn.U] - s * st[dyn.V], s * st[dyn.U] + c * st[dyn.V]])
        out = controller.step(stamp_ns, pose_S, vel_S, rates, dt)
        if observe is not None:
            observe(out)
        if out.done and end_when_done:
            if not done_at:
                done_at.append(stamp_ns)
            elif stamp_ns - done_at[0] > 2_000_000_000:
                return None
        return out.forces_n

    return policy
