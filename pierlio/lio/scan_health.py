"""How far the front end's answer for one scan is trusted: whether it becomes a LiDAR factor, whether the map
takes the scan anyway, and the covariance the factor carries."""

from __future__ import annotations

import numpy as np

from pierlio.lio.config import HealthParams
from pierlio.lio.registration import RegistrationResult

FloatArray = np.ndarray
_UNKNOWN_COV = np.diag([1e-2] * 3 + [1e-1] * 3)  # rad^2, m^2: a registration with nothing to say about itself


def judge(reg: RegistrationResult, h: HealthParams) -> tuple[bool, str]:
    """(trusted, why not or "ok")."""
    if reg.first_scan:
        return False, "empty map"
    if reg.inlier_share < h.min_inlier_share:
        return False, f"inlier share {reg.inlier_share:.2f}"
    moved = float(np.linalg.norm(reg.correction[3:]))
    if moved > h.max_correction_m:
        return False, f"correction {moved:.2f} m"
    return True, "ok"


def sees_the_unmapped(reg: RegistrationResult, h: HealthParams) -> bool:
    """An untrusted scan that overlaps the map too little (what it sees is new: the boat came out from
    under the deck, or in) but did not pull the prediction far. It goes into the map at the IMU's pose:
    kept out, every scan after it would see the same unmapped view and the IMU would carry the pose alone
    from there on (a 300 s run drifted 900 m that way). ICP's pose, from the 2 % of the points the map
    knew, is the one the estimator has just refused to trust. (On three 300 s runs drifting in under the
    deck this moved the ATE both ways, by metres: each slides along the pier there either way. Those runs
    had the boat adrift with its thrusters off after the mission, a simulator fault fixed since, and at
    least one drifted through the quay into its inside: the numbers describe views no boat has.)"""
    return (not reg.first_scan and reg.inlier_share < h.min_inlier_share
            and float(np.linalg.norm(reg.correction[3:])) <= h.max_correction_m)  # fmt: skip


def lidar_covariance(reg: RegistrationResult, h: HealthParams) -> FloatArray:
    """The registration's own covariance (rotation first), scaled by the configured sigma factor."""
    cov = np.asarray(reg.covariance, dtype=np.float64) * h.lidar_sigma_scale * h.lidar_sigma_scale
    if reg.first_scan or not np.all(np.isfinite(cov)):
        return _UNKNOWN_COV.copy()
    return cov
