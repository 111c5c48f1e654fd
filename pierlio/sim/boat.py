"""Assemble a simulated boat from the configuration models."""

from __future__ import annotations

from pierlio.drivers.t200 import T200Model
from pierlio.nav.allocation import Allocator
from pierlio.nav.params import ThrusterGeometry
from pierlio.sim.dynamics import BoatModel, Current
from pierlio.sim.params import HullParams, HydroParams, SeakeepingParams
from pierlio.sim.waves import WaveField


def make_allocator(thrusters: ThrusterGeometry, t200: T200Model, use_null_space: bool) -> Allocator:
    """An allocator bounded by the T200's asymmetric limits at the configured supply voltage."""
    reverse_n, forward_n = t200.limits_n(thrusters.voltage_v)
    return Allocator(thrusters, reverse_n, forward_n, use_null_space=use_null_space)


def make_model(
    hull: HullParams,
    hydro: HydroParams,
    sea: SeakeepingParams,
    thrusters: ThrusterGeometry,
    waves: WaveField,
    current: Current | None = None,
) -> BoatModel:
    return BoatModel(hull, hydro, sea, thrusters, waves, current or Current())
