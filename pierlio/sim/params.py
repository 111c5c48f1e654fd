"""Physical parameters of the simulated boat: rigid body, added mass, damping, seakeeping oscillators."""

from __future__ import annotations

from pydantic import Field

from pierlio.core.model import StrictModel


class HullParams(StrictModel):
    """Rigid body and hull shape of a catamaran-like boat (two hulls either side of the centre line)."""

    length_m: float = Field(gt=0)
    beam_m: float = Field(gt=0)
    height_m: float = Field(gt=0)
    mass_kg: float = Field(gt=0)
    draft_m: float = Field(gt=0)
    hull_width_m: float = Field(gt=0, description="width of each of the two hulls")
    hull_offset_m: float = Field(ge=0, description="each hull's centre line from the boat's centre line")
    inertia_kg_m2: tuple[float, float, float] = Field(description="Ixx, Iyy, Izz about the centre of gravity")
    cg_above_waterline_m: float = Field(description="centre of gravity height above the still waterline")


class HydroParams(StrictModel):
    """Horizontal manoeuvring coefficients (added mass, linear + quadratic damping) in the body frame."""

    added_mass_surge_kg: float = Field(ge=0)
    added_mass_sway_kg: float = Field(ge=0)
    added_inertia_yaw_kg_m2: float = Field(ge=0)
    added_inertia_roll_kg_m2: float = Field(ge=0)
    added_inertia_pitch_kg_m2: float = Field(ge=0)
    damping_linear: tuple[float, float, float] = Field(description="X_u, Y_v [N s/m], N_r [N m s]")
    damping_quadratic: tuple[float, float, float] = Field(description="X_uu, Y_vv [N s2/m2], N_rr [N m s2]")


class SeakeepingParams(StrictModel):
    """Heave, roll and pitch as damped oscillators (design section 5)."""

    natural_period_s: tuple[float, float, float] = Field(description="heave, roll, pitch")
    damping_ratio: tuple[float, float, float] = Field(description="heave, roll, pitch")
    water_density_kg_m3: float = Field(default=1025.0, gt=900, lt=1100)
