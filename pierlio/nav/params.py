"""Parameters of the guidance and control layer: thruster geometry, controller gains, follower radius."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from pierlio.core.model import StrictModel


class ThrusterGeometry(StrictModel):
    """The paper's "X" arrangement (Fig. 4): T1 left-front at (r1x, r1y), T2 left-rear at (-r2x, r2y),
    T3 right-rear at (-r2x, -r2y), T4 right-front at (r1x, -r1y), in metres from the centre of gravity."""

    r1x_m: float = Field(gt=0)
    r1y_m: float = Field(gt=0)
    r2x_m: float = Field(gt=0)
    r2y_m: float = Field(gt=0)
    depth_below_cg_m: float = Field(ge=0, description="thrust line below the centre of gravity")
    voltage_v: float = Field(ge=10, le=20, description="ESC supply voltage (the T200 data spans 10-20 V)")
    lag_s: float = Field(gt=0, le=1, description="first-order time constant of thrust response")


Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class ObserverParams(StrictModel):
    """The horizontal disturbance observer: its gain and bandwidth, and the controller's model of the boat."""

    gain: float = Field(ge=0, le=1, description="share of the estimated disturbance cancelled (0: paper-exact)")
    cutoff_hz: float = Field(gt=0, le=10, description="low-pass corner of the estimate")
    mean_cutoff_hz: float = Field(gt=0, le=1, description="corner of its slow (mean push) part, below the waves")
    mass_kg: tuple[Positive, Positive] = Field(description="surge, sway: rigid-body plus added mass")
    damping_linear: tuple[NonNegative, NonNegative] = Field(description="surge, sway [N s/m]")
    damping_quadratic: tuple[NonNegative, NonNegative] = Field(description="surge, sway [N s2/m2]")
    thrust_lag_s: float = Field(gt=0, le=1, description="the thrusters' first-order time constant")
    lead_thrust_lag: bool = Field(description="command the compensation ahead by that lag")
    max_force_n: float = Field(ge=0, description="cap on |compensation|")


class ControllerGains(StrictModel):
    """Gains of eqs. (6)-(8), (21) and (23), plus the robust additions (integral, command limit)."""

    K_P: float = Field(ge=0, description="position gain, N per m of d")
    K_D: float = Field(ge=0, description="velocity damping gain, N per m/s")
    K_I: float = Field(ge=0, description="integral gain on the cross-track error, N per m s (0: paper-exact)")
    K_theta: float = Field(ge=0, description="heading gain, N m per rad")
    K_theta_d: float = Field(ge=0, description="yaw-rate damping, N m per rad/s (0: paper-exact)")
    K_p: float = Field(ge=0, description="sway suppression, pitch rate -> surge force, N per rad/s")
    K_r: float = Field(ge=0, description="sway suppression, roll rate -> sway force, N per rad/s")
    K_y: float = Field(ge=0, description="sway suppression, yaw rate -> yaw moment, N m per rad/s")
    circle_radius_m: float = Field(gt=0, description="radius r of the path-correction circle")
    reach_radius_m: float = Field(gt=0, description="a waypoint within this distance counts as reached")
    max_force_n: float = Field(gt=0, description="cap on |[f_x, f_y]| of the guidance command")
    integral_limit_m_s: float = Field(ge=0, description="anti-windup bound of the cross-track integral")
    use_null_space: bool = Field(description="saturate through the allocation null space, not by scaling alone")
    control_rate_hz: float = Field(gt=0, le=1000, description="rate of the guidance and control loop")
    observer: ObserverParams
