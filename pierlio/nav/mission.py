"""Missions: waypoint lists in the start frame S, built in (the paper's) or from YAML."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from pierlio.core.errors import ConfigError
from pierlio.core.model import StrictModel, load_model
from pierlio.nav.geometry import FloatArray


class Mission(StrictModel):
    """A closed or open polyline in S, starting from S's origin (the pose where the run began).

    ``heading`` "hold" keeps the start heading; "along" faces each segment's direction.
    """

    name: str
    waypoints_m: list[tuple[float, float]] = Field(min_length=1)
    heading: Literal["hold", "along"] = "hold"

    @field_validator("waypoints_m")
    @classmethod
    def _finite_and_distinct(cls, pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
        arr = np.asarray(pts, dtype=np.float64)
        if not np.all(np.isfinite(arr)):
            raise ValueError("waypoints must be finite numbers")
        path = np.vstack([[0.0, 0.0], arr])
        if np.any(np.hypot(*np.diff(path, axis=0).T) < 1e-6):
            raise ValueError("consecutive waypoints (starting from the origin) must differ")
        return pts

    def points(self) -> FloatArray:
        """(n+1, 2): the origin followed by the waypoints; segment i runs from row i to row i+1."""
        return np.vstack([[0.0, 0.0], np.asarray(self.waypoints_m, dtype=np.float64)])


def square(side_m: float = 5.0, counter_clockwise: bool = True) -> Mission:
    """The paper's square (5 m), forward first, then left (CCW) or right (CW), back to the start."""
    s = side_m if counter_clockwise else -side_m
    return Mission(
        name=f"square-{side_m:g}m-{'ccw' if counter_clockwise else 'cw'}",
        waypoints_m=[(side_m, 0.0), (side_m, s), (0.0, s), (0.0, 0.0)],
    )


def straight_round_trip(length_m: float = 15.0) -> Mission:
    """The paper's 15 m straight under the pier and back."""
    return Mission(name=f"straight-{length_m:g}m-round-trip", waypoints_m=[(length_m, 0.0), (0.0, 0.0)])


BUILT_IN = {
    "square-ccw": lambda: square(5.0, True),
    "square-cw": lambda: square(5.0, False),
    "pier-straight": lambda: straight_round_trip(15.0),
}


def load_mission(name_or_path: str) -> Mission:
    """A built-in mission by name, or a YAML file holding ``name``, ``waypoints_m`` and ``heading``."""
    if name_or_path in BUILT_IN:
        return BUILT_IN[name_or_path]()
    path = Path(name_or_path)
    if not path.exists():
        raise ConfigError(f"unknown mission '{name_or_path}': not a file, nor one of {', '.join(BUILT_IN)}")
    return load_model(Mission, path)
