"""Per-laser geometry: the default VLP-16 table and the ros-drivers calibration YAML that may override it.

The YAML (as used by ros-drivers/velodyne and Nebula) lists ``lasers`` with angles in radians and offsets
in metres; only the fields a VLP-16 uses are applied: vertical angle, rotational correction, distance
correction and the vertical/horizontal offsets of the laser's origin.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from pierlio.core.errors import ConfigError
from pierlio.core.model import StrictModel, load_model
from pierlio.drivers.vlp16.packet import DISTANCE_UNIT_M, LASERS

FloatArray = npt.NDArray[np.float64]

# Laser order in a firing sequence: -15, +1, -13, +3, ... +15 degrees.
DEFAULT_ELEVATION_DEG = np.array([-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15], dtype=float)


@dataclass(frozen=True, slots=True)
class Calibration:
    """Per-laser corrections, indexed by laser id (firing order); angles in radians, lengths in metres."""

    elevation_rad: FloatArray
    rot_correction_rad: FloatArray
    dist_correction_m: FloatArray
    vert_offset_m: FloatArray
    horiz_offset_m: FloatArray
    distance_resolution_m: float = DISTANCE_UNIT_M

    @property
    def ring(self) -> npt.NDArray[np.uint16]:
        """Ring of each laser: its rank by elevation, 0 = lowest."""
        ring = np.empty(LASERS, dtype=np.uint16)
        ring[np.argsort(self.elevation_rad, kind="stable")] = np.arange(LASERS, dtype=np.uint16)
        return ring


def default_calibration() -> Calibration:
    """The nominal VLP-16 table: 2 degree steps, no offsets."""
    zeros = np.zeros(LASERS)
    return Calibration(np.radians(DEFAULT_ELEVATION_DEG), zeros, zeros, zeros, zeros)


class LaserEntry(StrictModel):
    """One entry of the YAML's ``lasers`` list (keys as ros-drivers/velodyne writes them)."""

    laser_id: int
    vert_correction: float
    rot_correction: float = 0.0
    dist_correction: float = 0.0
    dist_correction_x: float = 0.0
    dist_correction_y: float = 0.0
    vert_offset_correction: float = 0.0
    horiz_offset_correction: float = 0.0
    focal_distance: float = 0.0
    focal_slope: float = 0.0
    min_intensity: int = 0
    max_intensity: int = 255
    two_pt_correction_available: bool = False


class CalibrationFile(StrictModel):
    """The whole calibration YAML."""

    lasers: list[LaserEntry]
    num_lasers: int = LASERS
    distance_resolution: float = DISTANCE_UNIT_M


def load_calibration(path: Path) -> Calibration:
    """Read a calibration YAML; it must describe exactly the 16 lasers 0..15, each once."""
    data = load_model(CalibrationFile, path)
    ids = sorted(entry.laser_id for entry in data.lasers)
    if ids != list(range(LASERS)) or data.num_lasers != LASERS:
        raise ConfigError(f"{path}: a VLP-16 calibration needs lasers 0..15 once each, got ids {ids}")
    if not 0.0 < data.distance_resolution < 1.0:
        raise ConfigError(f"{path}: distance_resolution {data.distance_resolution} m is not plausible")
    lasers = sorted(data.lasers, key=lambda entry: entry.laser_id)

    def column(name: str) -> FloatArray:
        return np.array([getattr(entry, name) for entry in lasers], dtype=np.float64)

    return Calibration(
        elevation_rad=column("vert_correction"),
        rot_correction_rad=column("rot_correction"),
        dist_correction_m=column("dist_correction"),
        vert_offset_m=column("vert_offset_correction"),
        horiz_offset_m=column("horiz_offset_correction"),
        distance_resolution_m=data.distance_resolution,
    )
