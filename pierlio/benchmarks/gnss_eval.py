"""GNSS evaluation: the trajectory in ENU against the truth without any alignment, and how many corrupted
fixes the estimator rejected.

The estimator's ENU frame is at its own datum (configured, or its first good fix); a simulated bag's world
frame is ENU at the scenario's datum. Both are re-expressed exactly through WGS-84 (not by subtracting
coordinates), so no alignment is estimated: what is compared is what the estimator claims in ENU.
A fix counts as corrupted by the same rule as `pierlio inspect` (its distance from the true antenna
position beyond 3 reported sigmas and 0.5 m).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from pierlio.benchmarks.ate import interpolate_poses
from pierlio.core.geodesy import Datum, enu_to_geodetic, geodetic_to_enu
from pierlio.drivers.types import GnssFix
from pierlio.recordings.inspect import classify_fix

FloatArray = np.ndarray


@dataclass(frozen=True)
class EnuError:
    poses: int
    rmse_m: float
    max_m: float

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


@dataclass(frozen=True)
class RejectionCount:
    corrupted: int
    corrupted_rejected: int
    good: int
    good_used: int

    @property
    def corrupted_rejected_share(self) -> float:
        return self.corrupted_rejected / self.corrupted if self.corrupted else float("nan")

    def as_dict(self) -> dict[str, object]:
        return {**asdict(self), "corrupted_rejected_share": self.corrupted_rejected_share}


def enu_error(
    stamps_ns: np.ndarray,
    T_L_B: np.ndarray,
    T_ENU_L: FloatArray,
    datum_est: Datum,
    truth_stamps_ns: np.ndarray,
    truth_T_W_B: np.ndarray,
    datum_truth: Datum,
) -> EnuError:
    """Position error of T_ENU_L T_L_B against the truth, both in ENU at ``datum_truth``, no alignment."""
    inside = (stamps_ns >= truth_stamps_ns.min()) & (stamps_ns <= truth_stamps_ns.max())
    stamps, poses = stamps_ns[inside], T_L_B[inside]
    p_est = np.einsum("ij,nj->ni", T_ENU_L[:3, :3], poses[:, :3, 3]) + T_ENU_L[:3, 3]
    p_truth_frame = geodetic_to_enu(enu_to_geodetic(p_est, datum_est), datum_truth)
    ref = interpolate_poses(stamps, truth_stamps_ns, truth_T_W_B)[:, :3, 3]
    error = np.linalg.norm(p_truth_frame - ref, axis=1)
    return EnuError(int(error.size), float(np.sqrt(np.mean(error**2))), float(error.max()))


def count_rejections(decisions: list[tuple[GnssFix, bool]], truth_fixes: dict[int, GnssFix]) -> RejectionCount:
    """Decisions (fix, used) against the true antenna positions keyed by the fix's stamp."""
    corrupted = corrupted_rejected = good = good_used = 0
    for fix, used in decisions:
        truth = truth_fixes.get(fix.stamp_ns)
        if truth is None or classify_fix(fix, truth) == "no_fix":
            continue
        if classify_fix(fix, truth) == "corrupted":
            corrupted += 1
            corrupted_rejected += int(not used)
        else:
            good += 1
            good_used += int(used)
    return RejectionCount(corrupted, corrupted_rejected, good, good_used)
