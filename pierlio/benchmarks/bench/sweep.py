"""A sweep spec (YAML) -> the bags it stands for, generated through the simulator and cached.

Every list in the spec is one axis; the bags are their Cartesian product (an absent key keeps the base
scenario's value). A bag is cached under a hash of everything that decides it (the fully resolved scenario,
the boat's configuration, and a cache version), so a re-run finds it, and a change of any default makes a
new one. A bag is written beside its final place and renamed into it, so an interrupted run never leaves a
half-written bag that a later run would take for a good one.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import Field

from pierlio.core.errors import ConfigError
from pierlio.core.model import StrictModel, read_yaml, validate_mapping
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.scenario import Scenario

CACHE_VERSION = "1"
BAG_DIR = "bag"


class SweepSpec(StrictModel):
    """One base scenario and the axes swept over it; see config/sweeps/waves.yaml."""

    scenario: str = "under-pier"
    duration_s: float | None = Field(None, gt=0.0, le=3600.0)
    wave_height_m: list[float] | None = None
    wave_period_s: list[float] | None = None
    wave_heading_deg: list[float] | None = None
    spectrum: list[Literal["regular", "jonswap", "ittc"]] | None = None
    current_m_s: list[float] | None = None
    sway_suppression: list[bool] | None = None
    path_following: list[bool] | None = None
    seed: list[int] = Field(default_factory=lambda: [0])
    cache_dir: str | None = None


# Spec key -> (dotted scenario key for resolve_scenario, short label in bag names).
_AXES: dict[str, tuple[str, str]] = {
    "wave_height_m": ("waves.height_m", "H"),
    "wave_period_s": ("waves.period_s", "T"),
    "wave_heading_deg": ("waves.heading_deg", "hd"),
    "spectrum": ("waves.spectrum", ""),
    "current_m_s": ("current.speed_m_s", "cur"),
    "sway_suppression": ("sway_suppression", "sway"),
    "path_following": ("path_following", "path"),
    "seed": ("seed", "s"),
}


@dataclass(frozen=True)
class SweepPoint:
    """One bag of a sweep: its name, the values that made it, the scenario, and where it is cached."""

    name: str
    params: dict[str, Any]
    scenario: Scenario
    bag: Path

    @property
    def cached(self) -> bool:
        return (self.bag / "metadata.yaml").is_file()


def load_sweep(path: Path) -> SweepSpec:
    """Read a spec; an unknown key is one line listing the valid ones."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(
            f"{path}: a sweep spec is a mapping of keys (valid keys: {', '.join(SweepSpec.model_fields)})"
        )
    unknown = [k for k in data if k not in SweepSpec.model_fields]
    if unknown:
        raise ConfigError(f"{path}: unknown key '{unknown[0]}' (valid keys: {', '.join(SweepSpec.model_fields)})")
    return validate_mapping(SweepSpec, data, str(path))


def expand(spec: SweepSpec, cache_dir: Path) -> list[SweepPoint]:
    """The sweep's bags in a stable order (the scenario of each is resolved, so a bad value fails here)."""
    from pierlio.app.simulate_cmd import resolve_scenario

    axes = [(key, values) for key in _AXES if (values := getattr(spec, key)) is not None]
    for key, values in axes:
        if not values:
            raise ConfigError(f"sweep key '{key}' is an empty list (give at least one value or leave it out)")
    boat = load_boat_config(None).model_dump_json()
    points: list[SweepPoint] = []
    for combo in itertools.product(*(values for _, values in axes)):
        params = {key: value for (key, _), value in zip(axes, combo, strict=True)}
        overrides: dict[str, Any] = {_AXES[k][0]: v for k, v in params.items()}
        if spec.duration_s is not None:
            overrides["duration_s"] = spec.duration_s
        scenario = resolve_scenario(spec.scenario, dict(overrides))
        digest = hashlib.sha256(f"{CACHE_VERSION}\n{scenario.model_dump_json()}\n{boat}".encode()).hexdigest()[:12]
        name = _name(spec.scenario, params)
        points.append(
            SweepPoint(
                name,
                {"scenario": spec.scenario, "duration_s": spec.duration_s, **params},
                scenario,
                cache_dir / f"{name}-{digest}" / BAG_DIR,
            )
        )
    return points


def _name(scenario: str, params: dict[str, Any]) -> str:
    parts = [Path(scenario).stem]
    for key, value in params.items():
        short = _AXES[key][1]
        if isinstance(value, bool):
            parts.append(f"{short}-{'on' if value else 'off'}")
        elif isinstance(value, float):
            parts.append(f"{short}{value:g}")
        else:
            parts.append(f"{short}{value}")
    return "_".join(parts)


@dataclass(frozen=True)
class GenerateJob:
    scenario_json: str
    bag: str


def generate(job: GenerateJob) -> str:
    """Simulate one bag into the cache (a worker-process job); returns its path."""
    from pierlio.drivers.t200 import T200Model
    from pierlio.sim.record import record

    bag = Path(job.bag)
    if (bag / "metadata.yaml").is_file():
        return str(bag)
    scenario = Scenario.model_validate_json(job.scenario_json)
    partial = bag.parent / f"{BAG_DIR}.partial"
    if partial.exists():
        shutil.rmtree(partial)
    bag.parent.mkdir(parents=True, exist_ok=True)
    record(scenario, load_boat_config(None), T200Model.default(), partial)
    partial.rename(bag)
    (bag.parent / "scenario.json").write_text(json.dumps(json.loads(job.scenario_json), indent=1) + "\n")
    return str(bag)
