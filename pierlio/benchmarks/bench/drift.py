"""Drift versus wave-induced angular rate (design section 6).

Segments: consecutive stretches of the truth path of fixed length (default 5 m). The length is measured on
the HORIZONTAL path: under 30 cm waves the heave alone adds about a third to the 3-D path length, which
would shrink every segment's denominator with the wave height and flatter exactly the estimators this
benchmark is meant to expose. Per segment, the relative translation error comes from evo's RPE (the segment
endpoints chained, one frame apart), divided by the segment's length (%). Its wave-induced rate is the RMS
of sqrt(wx^2 + wy^2) of the IMU's gyro (in base_link) over the segment's time span.
Curves: segments binned by rate (the same bin edges for every estimator), median and quartiles per bin; the
slope is a least-squares line through the segments themselves (not through the bin medians).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from evo.core import metrics
from evo.core.filters import filter_pairs_by_path
from evo.core.trajectory import PosePath3D

from pierlio.benchmarks.ate import MetricsError, interpolate_poses
from pierlio.benchmarks.bench_plots import DriftCurve
from pierlio.drivers.types import ImuSample
from pierlio.recordings.recording import Recording

FloatArray = np.ndarray


@dataclass(frozen=True)
class Segment:
    t0_ns: int
    t1_ns: int
    length_m: float
    drift_pct: float
    rate_rad_s: float


@dataclass(frozen=True)
class ImuRates:
    """The roll/pitch rate magnitude sqrt(wx^2 + wy^2) in base_link per IMU sample."""

    stamps_ns: np.ndarray
    rate_xy_rad_s: FloatArray

    def rms_between(self, t0_ns: int, t1_ns: int) -> float:
        lo, hi = np.searchsorted(self.stamps_ns, [t0_ns, t1_ns], side="left")
        window = self.rate_xy_rad_s[lo : max(hi, lo + 1)]
        return float(np.sqrt(np.mean(window**2))) if window.size else float("nan")

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.rate_xy_rad_s**2))) if self.rate_xy_rad_s.size else float("nan")


def imu_rates(recording: Recording, R_B_imu: FloatArray) -> ImuRates:
    """Every IMU sample's gyro, rotated into base_link, reduced to its roll/pitch magnitude."""
    stamps: list[int] = []
    gyro: list[tuple[float, float, float]] = []
    for item in recording.measurements(["imu"]):
        if isinstance(item.record, ImuSample):
            stamps.append(item.record.stamp_ns)
            gyro.append(item.record.angular_velocity_rad_s)
    w_B = np.asarray(gyro, dtype=np.float64).reshape(-1, 3) @ np.asarray(R_B_imu).T
    order = np.argsort(np.asarray(stamps, dtype=np.int64), kind="stable")
    return ImuRates(np.asarray(stamps, dtype=np.int64)[order], np.hypot(w_B[order, 0], w_B[order, 1]))


def segments(
    est_stamps_ns: np.ndarray,
    est_T: FloatArray,
    truth_stamps_ns: np.ndarray,
    truth_T: FloatArray,
    rates: ImuRates,
    segment_m: float = 5.0,
) -> list[Segment]:
    """The estimate's drift on each consecutive ``segment_m`` of horizontal truth path (none when shorter)."""
    if segment_m <= 0:
        raise MetricsError(f"segment length must be positive, got {segment_m} m")
    order = np.argsort(truth_stamps_ns, kind="stable")
    ref_t, ref_T = np.asarray(truth_stamps_ns, np.int64)[order], np.asarray(truth_T)[order]
    if ref_t.size < 2:
        raise MetricsError("the ground truth has fewer than two poses")
    stamps = np.asarray(est_stamps_ns, np.int64)
    inside = (stamps >= ref_t[0]) & (stamps <= ref_t[-1])
    if inside.sum() < 2:
        raise MetricsError("the estimate and the ground truth do not overlap in time")
    stamps, est = stamps[inside], np.asarray(est_T)[inside]
    ref = interpolate_poses(stamps, ref_t, ref_T)
    flat = ref.copy()
    flat[:, 2, 3] = 0.0
    ids = [0] + [j for _, j in filter_pairs_by_path(list(flat), segment_m)]
    if len(ids) < 2:
        return []
    chain = np.asarray(ids)
    # Consecutive segments share their endpoints, so the chained endpoints one frame apart are the segments.
    rpe = metrics.RPE(metrics.PoseRelation.translation_part, delta=1, delta_unit=metrics.Unit.frames)
    rpe.process_data((PosePath3D(poses_se3=list(ref[chain])), PosePath3D(poses_se3=list(est[chain]))))
    error = np.asarray(rpe.error, dtype=np.float64)
    step = np.linalg.norm(np.diff(flat[:, :2, 3], axis=0), axis=1)
    travelled = np.concatenate([[0.0], np.cumsum(step)])
    out: list[Segment] = []
    for k, (i, j) in enumerate(itertools.pairwise(chain)):
        length = float(travelled[j] - travelled[i])
        t0, t1 = int(stamps[i]), int(stamps[j])
        out.append(Segment(t0, t1, length, 100.0 * float(error[k]) / length, rates.rms_between(t0, t1)))
    return out


def bin_edges(rates_rad_s: Sequence[float], bins: int = 6) -> FloatArray:
    """Equal-width rate bins over the range the segments span, shared by every estimator's curve."""
    finite = np.asarray([r for r in rates_rad_s if np.isfinite(r)], dtype=np.float64)
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    pad = max(1e-3, 1e-3 * high)  # so the largest rate falls inside the last bin, and one rate makes a bin
    return np.linspace(low - pad, high + pad, bins + 1)


def drift_curve(segs: Sequence[Segment], edges: FloatArray) -> DriftCurve:
    """Median and quartiles of drift per rate bin (NaN where a bin is empty) and the least-squares slope."""
    rates = np.array([s.rate_rad_s for s in segs], dtype=np.float64)
    drift = np.array([s.drift_pct for s in segs], dtype=np.float64)
    ok = np.isfinite(rates) & np.isfinite(drift)
    rates, drift = rates[ok], drift[ok]
    k = len(edges) - 1
    which = np.clip(np.digitize(rates, edges) - 1, 0, k - 1)
    median, q25, q75 = (np.full(k, np.nan) for _ in range(3))
    counts = np.bincount(which, minlength=k).astype(np.int64)
    for b in np.flatnonzero(counts):
        q25[b], median[b], q75[b] = np.percentile(drift[which == b], [25, 50, 75])
    return DriftCurve(
        rate_centers_rad_s=(edges[:-1] + edges[1:]) / 2,
        median_pct=median,
        q25_pct=q25,
        q75_pct=q75,
        counts=counts,
        slope_pct_per_rad_s=slope(rates, drift),
        segment_rates_rad_s=rates,
        segment_drift_pct=drift,
    )


def slope(rates: FloatArray, drift: FloatArray) -> float:
    """Least-squares slope of drift (%) against rate (rad/s); NaN without two distinct rates."""
    if rates.size < 2 or float(np.ptp(rates)) <= 0.0:
        return float("nan")
    return float(np.polyfit(rates, drift, 1)[0])
