"""The boat in waves: 3-DOF manoeuvring (surge, sway, yaw) plus heave, roll and pitch oscillators.

State (16 floats): x, y, psi (world), u, v, r (body), z, z_dot, roll, roll_dot, pitch, pitch_dot, and the four
thrusters' actual forces. Integrated with fixed-step RK4; the derivative is written with Python floats and
one numpy pass over the wave components, because at 16 states numpy's per-call cost would dominate.

Wave loads (linear, long-crested, deep water), all with Froude-Krylov reduction over a rectangular waterplane
L x B at draft T (Smith factor kappa = exp(-k T)):
- heave is driven toward kappa sinc(kLc/2) sinc(kBs/2) eta (c, s: cos and sin of the wave's heading relative
  to the bow), roll and pitch toward the reduced surface slopes with f5(s) = 3(sin s - s cos s)/s^3;
- the horizontal Froude-Krylov force is the displaced mass times the surface particle acceleration, reduced
  by exp(-kT/2) and the same sinc factors; a mean drift force 1/2 rho g a^2 B_proj (1 - exp(-2kT)) pushes
  along the wave's heading (the share of wave energy flux above the keel that the hulls reflect).
Thrusters sit ``depth_below_cg_m`` below the centre of gravity, so surge thrust pitches the boat (nose up
for +f_x) and sway thrust rolls it (left side up for +f_y): what sway suppression exploits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pierlio.nav.allocation import allocation_matrix
from pierlio.nav.geometry import FloatArray
from pierlio.nav.params import ThrusterGeometry
from pierlio.sim.params import HullParams, HydroParams, SeakeepingParams
from pierlio.sim.waves import G, WaveField

N_STATE = 16
X, Y, PSI, U, V, R, Z, ZD, PHI, PHID, THETA, THETAD = range(12)
F0 = 12  # thruster forces occupy 12..15


def _sinc(s: FloatArray) -> FloatArray:
    return np.asarray(np.sinc(s / math.pi), dtype=np.float64)


def _f5(s: FloatArray) -> FloatArray:
    small = np.abs(s) < 1e-3
    safe = np.where(small, 1.0, s)
    val = 3.0 * (np.sin(safe) - safe * np.cos(safe)) / safe**3
    return np.asarray(np.where(small, 1.0 - s * s / 10.0, val), dtype=np.float64)


@dataclass(frozen=True)
class Current:
    """A steady, uniform current (world frame)."""

    speed_m_s: float = 0.0
    heading_rad: float = 0.0


class BoatModel:
    """Equations of motion of one boat; ``step`` advances a state by one RK4 step."""

    def __init__(
        self,
        hull: HullParams,
        hydro: HydroParams,
        sea: SeakeepingParams,
        thrusters: ThrusterGeometry,
        waves: WaveField,
        current: Current,
    ) -> None:
        self.hull, self.hydro, self.sea, self.waves = hull, hydro, sea, waves
        m = hull.mass_kg
        ixx, iyy, izz = hull.inertia_kg_m2
        self.m_x = m + hydro.added_mass_surge_kg
        self.m_y = m + hydro.added_mass_sway_kg
        self.i_z = izz + hydro.added_inertia_yaw_kg_m2
        self.i_roll = ixx + hydro.added_inertia_roll_kg_m2
        self.i_pitch = iyy + hydro.added_inertia_pitch_kg_m2
        self.munk = hydro.added_mass_sway_kg - hydro.added_mass_surge_kg
        self.w_n = [2 * math.pi / t for t in sea.natural_period_s]
        self.zeta = list(sea.damping_ratio)
        self.A = allocation_matrix(thrusters)
        self.h_thrust = thrusters.depth_below_cg_m
        self.tau = thrusters.lag_s
        self.rho = sea.water_density_kg_m3
        self.displaced_kg = m  # floating: displaced water mass equals the boat's mass
        self.width_m = 2 * hull.hull_offset_m + hull.hull_width_m
        self.c_x, self.c_y = (
            current.speed_m_s * math.cos(current.heading_rad),
            current.speed_m_s * math.sin(current.heading_rad),
        )
        k = waves.k
        self._kcx, self._kcy = k * np.cos(waves.heading_rad), k * np.sin(waves.heading_rad)
        self._omega_t, self._eps = waves.omega_rad_s, waves.phase_rad
        self._factors: tuple[FloatArray, ...] = ()
        self._small: list[tuple[float, ...]] = []
        self._factors_psi = math.inf
        self._update_heading(0.0)

    # --- wave loads -------------------------------------------------------------------------------------
    def _reduction(self, psi: float) -> tuple[FloatArray, ...]:
        """Per-component reduction factors; they depend on the heading only, so ``step`` computes them once."""
        w = self.waves
        k = w.k
        rel = w.heading_rad - psi
        c, s = np.cos(rel), np.sin(rel)
        kl, kb = k * self.hull.length_m * c / 2, k * self.width_m * s / 2
        kappa = np.exp(-k * self.hull.draft_m)
        heave = kappa * _sinc(kl) * _sinc(kb)
        roll = kappa * _f5(kb) * _sinc(kl)
        pitch = kappa * _f5(kl) * _sinc(kb)
        horiz = self.displaced_kg * np.exp(-k * self.hull.draft_m / 2) * _sinc(kl) * _sinc(kb) * w.omega_rad_s**2
        b_proj = 2 * self.hull.hull_width_m * np.abs(c) + self.hull.length_m * np.abs(s)
        drift = 0.5 * self.rho * G * w.amplitude_m**2 * b_proj * (1 - np.exp(-2 * k * self.hull.draft_m))
        return (
            heave * w.amplitude_m,
            roll * w.amplitude_m * k,
            pitch * w.amplitude_m * k,
            horiz * w.amplitude_m,
            c,
            s,
            drift,
        )

    def wave_loads(self, x: float, y: float, psi: float, t: float) -> tuple[float, float, float, float, float]:
        """(heave target m, roll target rad, pitch target rad, surge force N, sway force N), body frame."""
        if not self._factors:
            return 0.0, 0.0, 0.0, 0.0, 0.0
        if len(self._small) > 0:
            return self._wave_loads_small(x, y, t)
        heave, roll, pitch, horiz, c, s, drift = self._factors
        phase = self._kcx * x + self._kcy * y - self._omega_t * t + self._eps
        cp, sp = np.cos(phase), np.sin(phase)
        z_t = float(heave @ cp)
        # Surface slope along body y is -a k sin(phase) sin(rel): left side up (+roll) where eta rises to the left.
        roll_t = float(-(roll * s) @ sp)
        # Slope along body x rising forward tips the nose up, which is negative pitch (REP-103).
        pitch_t = float((pitch * c) @ sp)
        fx = float((horiz * c) @ sp) + float(drift @ c)
        fy = float((horiz * s) @ sp) + float(drift @ s)
        return z_t, roll_t, pitch_t, fx, fy

    def _wave_loads_small(self, x: float, y: float, t: float) -> tuple[float, float, float, float, float]:
        # The same sums as above in plain floats: for a regular wave numpy's call overhead would dominate.
        z_t = roll_t = pitch_t = fx = fy = 0.0
        for kcx, kcy, om, eps, heave, roll, pitch, horiz, c, s, drift in self._small:
            ph = kcx * x + kcy * y - om * t + eps
            cp, sp = math.cos(ph), math.sin(ph)
            z_t += heave * cp
            roll_t -= roll * s * sp
            pitch_t += pitch * c * sp
            fx += horiz * c * sp + drift * c
            fy += horiz * s * sp + drift * s
        return z_t, roll_t, pitch_t, fx, fy

    def _update_heading(self, psi: float) -> None:
        """Recompute the heading-dependent reduction factors once the heading has moved by 0.3 degrees."""
        if not self.waves.amplitude_m.size or abs(psi - self._factors_psi) < 0.005:
            return
        self._factors = self._reduction(psi)
        self._factors_psi = psi
        w = self.waves
        if w.amplitude_m.size <= 4:
            cols = [self._kcx, self._kcy, self._omega_t, self._eps, *self._factors]
            self._small = [tuple(float(v) for v in row) for row in zip(*cols, strict=True)]

    # --- equations of motion ----------------------------------------------------------------------------
    def derivative(self, t: float, st: list[float], cmd: list[float]) -> list[float]:
        x, y, psi, u, v, r = st[X], st[Y], st[PSI], st[U], st[V], st[R]
        f1, f2, f3, f4 = st[F0], st[F0 + 1], st[F0 + 2], st[F0 + 3]
        A = self.A
        fx_t = A[0, 0] * f1 + A[0, 1] * f2 + A[0, 2] * f3 + A[0, 3] * f4
        fy_t = A[1, 0] * f1 + A[1, 1] * f2 + A[1, 2] * f3 + A[1, 3] * f4
        mz_t = A[2, 0] * f1 + A[2, 1] * f2 + A[2, 2] * f3 + A[2, 3] * f4
        z_t, roll_t, pitch_t, fx_w, fy_w = self.wave_loads(x, y, psi, t)
        cpsi, spsi = math.cos(psi), math.sin(psi)
        u_r = u - (cpsi * self.c_x + spsi * self.c_y)
        v_r = v - (-spsi * self.c_x + cpsi * self.c_y)
        (xu, yv, nr), (xuu, yvv, nrr) = self.hydro.damping_linear, self.hydro.damping_quadratic
        du = (fx_t + fx_w - xu * u_r - xuu * abs(u_r) * u_r + self.m_y * v * r) / self.m_x
        dv = (fy_t + fy_w - yv * v_r - yvv * abs(v_r) * v_r - self.m_x * u * r) / self.m_y
        dr = (mz_t - nr * r - nrr * abs(r) * r - self.munk * u_r * v_r) / self.i_z
        (w3, w4, w5), (z3, z4, z5) = self.w_n, self.zeta
        zdd = -2 * z3 * w3 * st[ZD] - w3 * w3 * (st[Z] - z_t)
        phidd = -2 * z4 * w4 * st[PHID] - w4 * w4 * (st[PHI] - roll_t) + self.h_thrust * fy_t / self.i_roll
        thetadd = -2 * z5 * w5 * st[THETAD] - w5 * w5 * (st[THETA] - pitch_t) - self.h_thrust * fx_t / self.i_pitch
        inv_tau = 1.0 / self.tau
        return [
            cpsi * u - spsi * v,
            spsi * u + cpsi * v,
            r,
            du,
            dv,
            dr,
            st[ZD],
            zdd,
            st[PHID],
            phidd,
            st[THETAD],
            thetadd,
            (cmd[0] - f1) * inv_tau,
            (cmd[1] - f2) * inv_tau,
            (cmd[2] - f3) * inv_tau,
            (cmd[3] - f4) * inv_tau,
        ]

    def step(self, t: float, st: list[float], cmd: list[float], h: float) -> list[float]:
        """One classical RK4 step of length h with the thruster command held."""
        self._update_heading(st[PSI])
        k1 = self.derivative(t, st, cmd)
        k2 = self.derivative(t + h / 2, [a + h / 2 * b for a, b in zip(st, k1, strict=True)], cmd)
        k3 = self.derivative(t + h / 2, [a + h / 2 * b for a, b in zip(st, k2, strict=True)], cmd)
        k4 = self.derivative(t + h, [a + h * b for a, b in zip(st, k3, strict=True)], cmd)
        return [a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(st, k1, k2, k3, k4, strict=True)]


def body_rates(st: list[float]) -> tuple[float, float, float]:
    """Angular velocity in the body frame [w_r, w_p, w_y] (what a strapdown gyro measures) from ZYX Euler rates."""
    phi, theta = st[PHI], st[THETA]
    phid, thetad, psid = st[PHID], st[THETAD], st[R]
    sphi, cphi, sth, cth = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return (
        phid - psid * sth,
        thetad * cphi + psid * sphi * cth,
        -thetad * sphi + psid * cphi * cth,
    )


def initial_state(x: float = 0.0, y: float = 0.0, psi: float = 0.0) -> list[float]:
    st = [0.0] * N_STATE
    st[X], st[Y], st[PSI] = x, y, psi
    return st
