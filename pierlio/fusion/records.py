"""The smoother's records: what it reports per keyframe, and the Python-side bookkeeping that must roll back
with a failed batch."""

from __future__ import annotations

from dataclasses import dataclass, field

from pierlio.core.geodesy import Datum
from pierlio.fusion.gnss import GnssMeasurement
from pierlio.fusion.noise import FloatArray
from pierlio.fusion.preintegration import ImuBias


@dataclass(frozen=True)
class KeyframeState:
    """One keyframe's optimized state: T_L_B 4x4, v_L (3,), and the IMU bias."""

    k: int
    t_ns: int
    T_L_B: FloatArray
    v_L: FloatArray
    bias: ImuBias


@dataclass
class Buffered:
    """A screened fix held while aligning, with the keyframe it is attached to."""

    k: int
    dt_s: float
    lever_B: FloatArray
    meas: GnssMeasurement
    inflation: float = 1.0  # on the covariance in the factor (time-correlated errors), not in the gate


@dataclass
class Book:
    """The Python-side bookkeeping that must roll back with a failed batch."""

    times_ns: dict[int, int] = field(default_factory=dict)
    previous: dict[int, int] = field(default_factory=dict)  # keyframe -> the one its IMU factor starts at
    last_k: int | None = None
    buffer: list[Buffered] = field(default_factory=list)
    has_enu: bool = False
    datum: Datum | None = None
    alignment_outliers: list[int] = field(default_factory=list)

    def copy(self) -> Book:
        return Book(dict(self.times_ns), dict(self.previous), self.last_k, list(self.buffer), self.has_enu,
                    self.datum, list(self.alignment_outliers))  # fmt: skip
