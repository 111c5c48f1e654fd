"""What the estimator is given about the boat (its sensor mounts) and what it reports per scan and per run."""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass, field

import numpy as np

from pierlio.lio.registration import RegistrationResult

FloatArray = np.ndarray
INIT_REASON = "initialization"  # the reason of the records of the scans the initialization registered


@dataclass(frozen=True)
class Extrinsics:
    """Sensor mounts in base_link, and where they came from (the bag's /tf_static, a config, or identity)."""

    T_B_lidar: FloatArray
    T_B_imu: FloatArray
    p_B_antenna: FloatArray
    source: str = "identity"


@dataclass
class ScanRecord:
    """One row of keyframes.csv: what happened to one scan."""

    t_s: float
    state: int
    keyframe: bool
    lidar_factor: bool
    reason: str
    points: int
    correspondences: int
    inlier_share: float
    mean_residual_m: float
    degenerate: bool
    min_eigenvalue: float
    condition_number: float
    gnss_used: int
    gnss_rejected: int
    gnss_reasons: str
    loop_closure: str
    processing_ms: float

    @classmethod
    def of(cls, t_ns: int, k: int, reg: RegistrationResult, used: bool, reason: str, ms: float) -> ScanRecord:
        """The record of scan ``t_ns`` hung from state ``k``; GNSS, loop and keyframe fields filled later."""
        d = reg.degeneracy
        return cls(
            t_s=t_ns / 1e9, state=k, keyframe=False, lidar_factor=used, reason=reason, points=reg.source_points,
            correspondences=reg.correspondences, inlier_share=reg.inlier_share, mean_residual_m=reg.mean_residual_m,
            degenerate=d.degenerate, min_eigenvalue=d.min_eigenvalue, condition_number=d.condition_number,
            gnss_used=0, gnss_rejected=0, gnss_reasons="", loop_closure="", processing_ms=ms,
        )  # fmt: skip

    def count_gnss(self, used: int, rejected: int, reasons: str) -> None:
        """Add to the GNSS counts (negative to take back a fix counted as used); ``reasons`` as ``why:n;...``."""
        self.gnss_used += used
        self.gnss_rejected += rejected
        counts: dict[str, int] = {}
        for item in filter(None, f"{self.gnss_reasons};{reasons}".split(";")):
            why, _, n = item.rpartition(":")
            counts[why] = counts.get(why, 0) + int(n)
        self.gnss_reasons = ";".join(f"{why}:{n}" for why, n in counts.items())


@dataclass
class EstimatorStats:
    scans: int = 0
    scans_dropped: Counter[str] = field(default_factory=Counter)
    states: int = 0
    keyframes: int = 0
    lidar_rejected: int = 0
    gnss_used: int = 0
    gnss_rejected: Counter[str] = field(default_factory=Counter)
    loop_closures: int = 0
    loop_candidates: int = 0
    recoveries: int = 0
    init_attempts: int = 0
    init_failure: str = ""  # why the last initialization attempt was refused
    smoother_errors: int = 0
    ahrs_factors: int = 0
    ahrs_skipped: Counter[str] = field(default_factory=Counter)  # states without an AHRS factor, and why
    processing_s: float = 0.0
    # Where processing_s went: the initialization, and the stages of the tracked scans (the rest is bookkeeping).
    stage_s: defaultdict[str, float] = field(default_factory=lambda: defaultdict(float))
