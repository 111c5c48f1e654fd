"""From the physics log of a run to the true motion at any instant (IMU samples, LiDAR firings, GNSS epochs).

The dynamics are integrated at a fixed step; sensors sample far more often (a VLP-16 fires every 2.3 us).
Velocities and Euler-angle rates are interpolated by C2 cubic splines; positions and angles are their exact
antiderivatives and accelerations their exact derivatives, so that position, velocity and acceleration (and
attitude and angular rate) agree with each other at every instant. An estimator integrating the simulated
IMU therefore meets the simulated truth, up to the sensor's own errors.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.interpolate import CubicSpline

from pierlio.core.errors import SimError
from pierlio.sim import dynamics as dyn
from pierlio.sim.motion import BodyMotion, FloatArray, euler_rates_to_body, rotation_zyx

_ALPHA_STEP_S = 1e-4  # central difference for angular acceleration (rates are C2 splines, this is exact to 1e-8)


class MotionTrack:
    """The truth of one run, queryable at absolute times in [start_ns, end_ns]."""

    def __init__(self, states: FloatArray, physics_rate_hz: float, start_ns: int = 0) -> None:
        if states.ndim != 2 or states.shape[1] != dyn.N_STATE or states.shape[0] < 4:
            raise SimError(f"a motion track needs at least 4 states of {dyn.N_STATE}, got {states.shape}")
        self.start_ns = int(start_ns)
        t = np.arange(states.shape[0]) / physics_rate_hz
        self.end_ns = self.start_ns + round(t[-1] * 1e9)
        psi, u, v = states[:, dyn.PSI], states[:, dyn.U], states[:, dyn.V]
        vel = np.stack([np.cos(psi) * u - np.sin(psi) * v, np.sin(psi) * u + np.cos(psi) * v, states[:, dyn.ZD]], 1)
        rates = states[:, [dyn.PHID, dyn.THETAD, dyn.R]]
        self._vel = CubicSpline(t, vel, bc_type="natural")
        self._rates = CubicSpline(t, rates, bc_type="natural")
        self._pos = self._vel.antiderivative()
        self._ang = self._rates.antiderivative()
        self._acc = self._vel.derivative()
        self._p0 = states[0, [dyn.X, dyn.Y, dyn.Z]]
        self._a0 = states[0, [dyn.PHI, dyn.THETA, dyn.PSI]]

    @property
    def duration_s(self) -> float:
        return float(self.end_ns - self.start_ns) / 1e9

    def _seconds(self, time_ns: npt.NDArray[np.int64]) -> FloatArray:
        t = (np.asarray(time_ns, dtype=np.int64) - self.start_ns) / 1e9
        if t.size and (t.min() < -1e-9 or t.max() > self.duration_s + 1e-9):
            raise SimError(
                f"motion asked for {t.min():.3f}..{t.max():.3f} s, outside the run (0..{self.duration_s:.3f})"
            )
        return np.asarray(t, dtype=np.float64)

    def pose(self, time_ns: npt.NDArray[np.int64]) -> tuple[FloatArray, FloatArray]:
        """(p_W (n,3), R_W_B (n,3,3)) only: the cheap query the LiDAR makes per firing."""
        t = self._seconds(time_ns)
        ang = self._ang(t) + self._a0
        return self._pos(t) + self._p0, rotation_zyx(ang[:, 0], ang[:, 1], ang[:, 2])

    def euler(self, time_ns: npt.NDArray[np.int64]) -> FloatArray:
        """(n, 3) roll, pitch, yaw (yaw unwrapped)."""
        return np.asarray(self._ang(self._seconds(time_ns)) + self._a0, dtype=np.float64)

    def omega_body(self, t: FloatArray) -> FloatArray:
        ang = self._ang(t) + self._a0
        return euler_rates_to_body(ang[:, 0], ang[:, 1], self._rates(t))

    def sample(self, time_ns: npt.NDArray[np.int64], with_alpha: bool = True) -> BodyMotion:
        """Everything a sensor may need at these instants (angular acceleration zero unless asked for)."""
        stamps = np.asarray(time_ns, dtype=np.int64)
        t = self._seconds(stamps)
        ang = self._ang(t) + self._a0
        if with_alpha:
            lo = np.maximum(t - _ALPHA_STEP_S, 0.0)
            hi = np.minimum(t + _ALPHA_STEP_S, self.duration_s)
            alpha = (self.omega_body(hi) - self.omega_body(lo)) / np.maximum(hi - lo, 1e-12)[:, None]
        else:
            alpha = np.zeros((t.size, 3))
        return BodyMotion(
            time_ns=stamps,
            p_W=self._pos(t) + self._p0,
            R_W_B=rotation_zyx(ang[:, 0], ang[:, 1], ang[:, 2]),
            v_W=self._vel(t),
            a_W=self._acc(t) if with_alpha else np.zeros((t.size, 3)),
            omega_B=euler_rates_to_body(ang[:, 0], ang[:, 1], self._rates(t)),
            alpha_B=alpha,
        )
