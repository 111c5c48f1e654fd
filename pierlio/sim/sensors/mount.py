"""Where a sensor sits on the boat: its frame in the base frame, as a translation and roll/pitch/yaw."""

from __future__ import annotations

import math

import numpy as np
from pydantic import field_validator

from pierlio.core.model import StrictModel
from pierlio.sim.motion import FloatArray, rotation_zyx


class Mount(StrictModel):
    """T_B_S: ``translation_m`` is the sensor's origin in B; ``rpy_deg`` its ZYX attitude relative to B."""

    translation_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @field_validator("translation_m", "rpy_deg")
    @classmethod
    def _finite(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        if not all(math.isfinite(v) for v in value):
            raise ValueError("must be finite numbers")
        return value

    def rotation(self) -> FloatArray:
        """R_B_S (3, 3)."""
        r, p, y = (np.array([math.radians(a)]) for a in self.rpy_deg)
        return np.asarray(rotation_zyx(r, p, y)[0], dtype=np.float64)

    def matrix(self) -> FloatArray:
        """T_B_S (4, 4)."""
        T = np.eye(4)
        T[:3, :3] = self.rotation()
        T[:3, 3] = self.translation_m
        return T
