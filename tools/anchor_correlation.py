"""How correlated, and how honest, the front end's scan-to-map positions are on simulated bags with truth.

Usage: python tools/anchor_correlation.py BAG...

Per bag (GNSS off, the default config): the front end's position error against the truth in body axes, with
its slow part (a 10 s moving mean: the map's own drift, which the map frame's walk models) removed; its RMS
against the registration's claimed sigma; and, per axis, 1 + 2 sum(rho) of its autocorrelation at the
anchors' 0.2 s spacing up to the first zero crossing: how many anchors carry the information of one. The
default ``map_anchor.correlation_time_s`` (0.8 s, an inflation of 4 at 0.2 s) comes from this.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pierlio.benchmarks.ate import interpolate_poses
from pierlio.core.errors import PierlioError
from pierlio.lio import estimator as lio_estimator
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.registration import RegistrationResult
from pierlio.lio.run import RunResult, run_estimator
from pierlio.recordings.source import open_recording

LAG_S, SLOW_S, MAX_LAG_S = 0.2, 10.0, 3.0


def _claimed_covariances(bag: Path) -> tuple[RunResult, dict[int, np.ndarray]]:
    """Run the estimator, keeping every registration's translation covariance by its scan time."""
    covs: dict[int, np.ndarray] = {}
    original = lio_estimator.Estimator._lidar_cov

    def keep(self: lio_estimator.Estimator, reg: RegistrationResult) -> np.ndarray:
        covs[int(reg.stamp_ns)] = np.asarray(reg.covariance)[3:, 3:]
        return original(self, reg)

    lio_estimator.Estimator._lidar_cov = keep  # type: ignore[method-assign]
    try:
        result = run_estimator(open_recording(bag), EstimatorConfig(use_gnss=False))
    finally:
        lio_estimator.Estimator._lidar_cov = original  # type: ignore[method-assign]
    return result, covs


def _effective_count(x: np.ndarray, lag: int, max_lag: int) -> float:
    """1 + 2 sum(rho_k), k = lag, 2 lag, ... up to the first non-positive rho."""
    x = x - x.mean()
    total = 1.0
    for k in range(lag, max_lag + 1, lag):
        rho = float((x[:-k] * x[k:]).sum() / (x * x).sum())
        if rho <= 0.0:
            break
        total += 2.0 * rho
    return total


def main(bags: list[str]) -> int:
    """Each bag's line; a bag that cannot be read, or has no truth, says so and the others still run."""
    failed = 0
    for name in bags:
        try:
            result, covs = _claimed_covariances(Path(name))
        except PierlioError as err:
            print(f"anchor_correlation: {err}", file=sys.stderr)
            failed += 1
            continue
        if len(result.truth_stamps_ns) < 2:
            print(f"{name}: no ground truth in the bag", file=sys.stderr)
            failed += 1
            continue
        t_ns, T = result.frontend_stamps_ns, result.frontend_T_map_B
        inside = (t_ns >= result.truth_stamps_ns[0]) & (t_ns <= result.truth_stamps_ns[-1])
        t_ns, T = t_ns[inside], T[inside]
        truth = interpolate_poses(t_ns, result.truth_stamps_ns, result.truth_T)
        aligned = truth[0] @ np.linalg.inv(T[0]) @ T
        e_B = np.einsum("nji,nj->ni", truth[:, :3, :3], aligned[:, :3, 3] - truth[:, :3, 3])
        dt_s = float(np.median(np.diff(t_ns))) / 1e9
        w = max(1, round(SLOW_S / dt_s))
        slow = np.stack([np.convolve(np.pad(e_B[:, i], (w // 2, w - 1 - w // 2), mode="edge"), np.ones(w) / w,
                                     "valid") for i in range(3)], axis=1)  # fmt: skip
        fast = e_B - slow
        sigma = np.array([np.sqrt(np.diag(covs[int(t)])) if int(t) in covs else np.full(3, np.nan) for t in t_ns])
        lag, max_lag = max(1, round(LAG_S / dt_s)), round(MAX_LAG_S / dt_s)
        counts = [_effective_count(fast[:, i], lag, max_lag) for i in range(3)]
        ratio = np.sqrt(np.nanmean((fast / sigma) ** 2, axis=0))
        print(f"{Path(name).name}: fast error RMS {np.sqrt((fast**2).mean(0)).round(4)} m, claimed sigma median "
              f"{np.nanmedian(sigma, 0).round(4)} m, RMS(error / sigma) {ratio.round(2)}, "
              f"1 + 2 sum(rho) at {LAG_S} s {np.round(counts, 2)} (body x, y, z)")  # fmt: skip
    return 1 if failed else 0


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1:]))
