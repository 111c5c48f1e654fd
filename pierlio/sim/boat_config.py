"""The boat's configuration: one YAML file composing every layer's parameter models.

The reference boat ships inside the package (``pierlio/config/boat.yaml``). A user's file replaces it whole:
every key must be present, so nothing is ever taken from a default the user did not see.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from pierlio.core.model import StrictModel, load_model, read_yaml, validate_mapping
from pierlio.nav.params import ControllerGains, ThrusterGeometry
from pierlio.sim.params import HullParams, HydroParams, SeakeepingParams


class BoatConfig(StrictModel):
    """Everything the controller and the simulator need to know about one boat."""

    hull: HullParams
    hydro: HydroParams
    seakeeping: SeakeepingParams
    thrusters: ThrusterGeometry
    controller: ControllerGains


def default_config_path() -> Path:
    return Path(str(resources.files("pierlio.config").joinpath("boat.yaml")))


def load_boat_config(path: Path | None = None) -> BoatConfig:
    """The given file, or the reference boat shipped with the package."""
    if path is None:
        return validate_mapping(BoatConfig, read_yaml(default_config_path()), "reference boat config")
    return load_model(BoatConfig, path)
