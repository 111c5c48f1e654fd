"""A horizontal disturbance observer: the force on the boat that its own thrust and hull do not explain.

The boat's surge/sway momentum balance, in the body frame, is M a_B = f_thrust - D(v_B) + C(v_B, r) + f_ext,
with M the rigid-body plus added mass, D the hull's linear and quadratic damping and C the Coriolis/Munk
terms of the added mass. The controller knows what it asked of the thrusters (after allocation limits) and
how fast they answer (a first-order lag), and it sees the velocity; the difference between the measured
acceleration and the nominal model is the external force f_ext: wave drift and first-order wave force,
current drag, wind. A first-order low-pass sets the observer's bandwidth: it must pass the wave period to
help against the oscillating force, while staying below the noise of a differentiated velocity.

The thrusters answer a command with a first-order lag tau; against a 0.5 Hz force that alone puts the
cancelling thrust 17 degrees late (and 32 at 1 Hz, where late cancellation starts to add to the push). With
``lead_thrust_lag`` the compensation is commanded as e + tau de/dt, the inverse of that lag, kept proper by
the observer's own low-pass (its gain above the corner is bounded by tau * 2 pi cutoff).

Feeding -gain * f_ext back cancels that share of the disturbance at frequencies the observer and the
thrusters can follow; gain 0 leaves the paper's law untouched. One exception, for the same reason the
integral never fights progress: a steady push that carries the boat along its segment (its mean, a much
slower low-pass of the estimate in S, since drift and current do not turn with the boat) is left alone,
as the paper's law would; a push that holds it back, sets it off the line or carries it past a waypoint is
cancelled. The model's numbers are the controller's own estimates of the boat (an identified model), not
the simulator's truth.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from pierlio.nav.geometry import FloatArray, rot2, wrap_angle
from pierlio.nav.params import ObserverParams


class DisturbanceObserver:
    """Estimates the external horizontal force (body frame, N) from velocity, heading and applied thrust."""

    def __init__(self, params: ObserverParams) -> None:
        self.params = params
        self.mass = np.asarray(params.mass_kg, dtype=np.float64)
        self.d_lin = np.asarray(params.damping_linear, dtype=np.float64)
        self.d_quad = np.asarray(params.damping_quadratic, dtype=np.float64)
        self.estimate_B_n = np.zeros(2)
        self.rate_B_n_s = np.zeros(2)  # d(estimate)/dt, for the lead on the thrusters' lag
        self.mean_S_n = np.zeros(2)  # the slowly varying part (drift, current, wind), in the start frame
        self._thrust_B_n = np.zeros(2)  # the thrusters' lagged force, as the nominal model believes it
        self._command_B_n = np.zeros(2)
        self._last: tuple[FloatArray, float] | None = None

    def update(self, vel_S: FloatArray, theta_rad: float, yaw_rate_rad_s: float, dt_s: float) -> FloatArray:
        """Take one control period's measurements; returns the filtered external force estimate (body frame)."""
        if self._last is None:
            self._last = (vel_S.copy(), theta_rad)
            return self.estimate_B_n
        v_prev, theta_prev = self._last
        self._last = (vel_S.copy(), theta_rad)
        R_T = rot2(theta_prev + 0.5 * wrap_angle(theta_rad - theta_prev)).T
        a_B = R_T @ (vel_S - v_prev) / dt_s
        v_B = R_T @ (0.5 * (vel_S + v_prev))
        thrust = self._mean_thrust(dt_s)
        drag = self.d_lin * v_B + self.d_quad * np.abs(v_B) * v_B
        # Added-mass Coriolis (Munk) terms, so that a turn is not mistaken for a push.
        coriolis = (self.mass[1] - self.mass[0]) * yaw_rate_rad_s * np.array([v_B[1], v_B[0]])
        raw = self.mass * a_B - thrust + drag - coriolis
        alpha = 1.0 - math.exp(-2.0 * math.pi * self.params.cutoff_hz * dt_s)
        step = alpha * (raw - self.estimate_B_n)
        self.estimate_B_n = self.estimate_B_n + step
        self.rate_B_n_s = step / dt_s
        beta = 1.0 - math.exp(-2.0 * math.pi * self.params.mean_cutoff_hz * dt_s)
        self.mean_S_n = self.mean_S_n + beta * (rot2(theta_rad) @ self.estimate_B_n - self.mean_S_n)
        return np.asarray(self.estimate_B_n, dtype=np.float64)

    def compensation_B_n(self, theta_rad: float, along_u_S: FloatArray | None = None) -> FloatArray:
        """The force to add to the command (body frame): -gain times the estimate, bounded by ``max_force_n``.

        ``along_u_S``, the unit direction of travel while on a segment's line, spares the mean push's share
        that helps progress along it; None (near or past a waypoint, holding the last one) cancels it all.
        """
        ahead = self.estimate_B_n + self.params.thrust_lag_s * self.rate_B_n_s
        f_S = -self.params.gain * (rot2(theta_rad) @ (ahead if self.params.lead_thrust_lag else self.estimate_B_n))
        if along_u_S is not None:
            braking = float(along_u_S @ (-self.params.gain * self.mean_S_n))
            f_S = f_S - min(braking, 0.0) * along_u_S
        norm = float(np.hypot(*f_S))
        limit = self.params.max_force_n
        f_S = f_S * (limit / norm) if norm > limit else f_S
        return rot2(theta_rad).T @ f_S

    def applied(self, f_xy_B_n: npt.ArrayLike) -> None:
        """What the allocator actually asked of the thrusters this period (after its limits), body frame."""
        self._command_B_n = np.asarray(f_xy_B_n, dtype=np.float64)[:2].copy()

    def _mean_thrust(self, dt_s: float) -> FloatArray:
        # The thrust over the last period rose from its lagged value toward the held command: its mean is
        # what moved the boat; the lag state then advances to the period's end.
        tau = self.params.thrust_lag_s
        decay = math.exp(-dt_s / tau)
        gap = self._thrust_B_n - self._command_B_n
        mean = self._command_B_n + gap * (tau / dt_s) * (1.0 - decay)
        self._thrust_B_n = self._command_B_n + gap * decay
        return mean
