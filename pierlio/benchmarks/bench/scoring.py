"""One estimator run scored against its bag: ATE, drift segments, GNSS classes, the plot data, results.mcap.

Plots and results.mcap show everything in the frame of the bag's truth (W): each estimate is placed there by
its first pose (T_W_L = T_W_B(t0) T_L_B(t0)^-1), its map with it. GNSS fixes are placed by the simulated
world's datum when the bag has one (exact, estimator-independent), else through the estimator's own GNSS
alignment T_ENU_L, else not at all (NaN: the timeline still shows them).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pierlio.benchmarks.ate import MetricsError, ate, interpolate_poses
from pierlio.benchmarks.bench import drift as drift_mod
from pierlio.benchmarks.bench.bags import BagInfo
from pierlio.benchmarks.bench.estimators import EstimateRun
from pierlio.benchmarks.bench.gnss_bench import (
    CLASSES,
    class_results,
    fix_positions_L,
    horizontal_errors,
    pose_errors,
)
from pierlio.benchmarks.bench.results import (
    DriftCurveData,
    GnssMarkData,
    GnssRow,
    RunData,
    SegmentData,
    TrajectoryData,
    trajectory_data,
)
from pierlio.benchmarks.bench_plots import DriftCurve
from pierlio.benchmarks.foxglove_mcap import GnssMark, NamedTrajectory, write_results_mcap
from pierlio.core.geodesy import geodetic_to_enu

FloatArray = np.ndarray
MAP_POINTS_MCAP = 200_000


def score_run(
    info: BagInfo, run: EstimateRun, segment_m: float, run_dir: Path, wall_s: float
) -> tuple[RunData, FloatArray]:
    """The run's RunData and its map in W; a run with no usable trajectory is a failed RunData."""
    empty = np.zeros((0, 3))
    base = RunData(
        bag=info.source.name,
        estimator=run.estimator,
        ok=False,
        wall_s=wall_s,
        config=run.config,
        scans=run.scans,
        duration_s=run.duration_s,
        processing_s=run.processing_s,
    )
    if len(run.stamps_ns) < 2:
        why = f"no trajectory: {len(run.stamps_ns)} poses from {run.scans} scans"
        return base.model_copy(update={"error": why}), empty
    try:
        error = ate(run.stamps_ns, run.T_L_B, info.truth_stamps_ns, info.truth_T_W_B, "first-pose")
        segs = drift_mod.segments(
            run.stamps_ns, run.T_L_B, info.truth_stamps_ns, info.truth_T_W_B, info.rates, segment_m
        )
        err_t, err_m = pose_errors(run.stamps_ns, run.T_L_B, info.truth_stamps_ns, info.truth_T_W_B)
    except MetricsError as err:
        return base.model_copy(update={"error": f"cannot score against the truth: {err}"}), empty
    classes = class_results(info.spans, err_t, err_m, segs, run.gnss_decisions)
    T_W_L = _first_pose_alignment(run, info)
    T_W_B = np.einsum("ij,njk->nik", T_W_L, run.T_L_B)
    map_W = run.map_points_L @ T_W_L[:3, :3].T + T_W_L[:3, 3] if len(run.map_points_L) else empty
    marks = _gnss_marks(info, run, T_W_L)
    seg_class = _segment_labels(info, segs)
    used = sum(1 for _, u, _ in run.gnss_decisions if u)
    data = base.model_copy(
        update=dict(
            ok=True,
            run_dir=str(run_dir),
            ms_per_scan=run.ms_per_scan,
            realtime_factor=run.realtime_factor,
            ate_rmse_m=error.rmse_m,
            ate_alignment=error.alignment,
            end_error_pct=100 * error.end_error_m / max(error.path_length_m, 1e-9),
            gnss_used=used,
            gnss_rejected=len(run.gnss_decisions) - used,
            loop_closures=run.loop_closures,
            segments=[
                SegmentData(
                    t0_ns=s.t0_ns,
                    t1_ns=s.t1_ns,
                    length_m=s.length_m,
                    drift_pct=s.drift_pct,
                    rate_rad_s=s.rate_rad_s,
                    label=c,
                )
                for s, c in zip(segs, seg_class, strict=True)
            ],
            classes=classes,
            trajectory=trajectory_data(run.estimator, run.stamps_ns, T_W_B),
            gnss_marks=[
                GnssMarkData(stamp_ns=m.stamp_ns, p_m=m.p_L_m, used=m.used, reason=m.reason, error_m=m.error_m)
                for m in marks
            ],
        )
    )
    _write_mcap(run_dir / "results.mcap", info, run, T_W_B, map_W, marks)
    return data, map_W


def _first_pose_alignment(run: EstimateRun, info: BagInfo) -> FloatArray:
    inside = np.flatnonzero((run.stamps_ns >= info.truth_stamps_ns[0]) & (run.stamps_ns <= info.truth_stamps_ns[-1]))
    k = int(inside[0])
    T_truth = interpolate_poses(run.stamps_ns[k : k + 1], info.truth_stamps_ns, info.truth_T_W_B)[0]
    return np.asarray(T_truth @ np.linalg.inv(run.T_L_B[k]))


def _segment_labels(info: BagInfo, segs: Sequence[drift_mod.Segment]) -> list[str]:
    from pierlio.benchmarks.bench.gnss_bench import label_at

    mid = np.array([(s.t0_ns + s.t1_ns) // 2 for s in segs], dtype=np.int64)
    labels = label_at(info.spans, mid)
    # Without GNSS spans (a pool bag) every segment counts as open water: nothing overhead blocks the sky there.
    return [str(c) if c in CLASSES else "open-sea" for c in labels]


def _gnss_marks(info: BagInfo, run: EstimateRun, T_W_L: FloatArray) -> list[GnssMark]:
    fixes = [fix for fix, _, _ in run.gnss_decisions]
    if not fixes:
        return []
    if info.datum_W is not None:
        p_W = geodetic_to_enu(np.array([[f.lat_deg, f.lon_deg, f.height_m] for f in fixes]), info.datum_W)
        p_W = np.asarray(p_W).reshape(-1, 3)
    elif run.T_ENU_L is not None and run.datum is not None:
        p_L = fix_positions_L(fixes, run.T_ENU_L, run.datum)
        p_W = p_L @ T_W_L[:3, :3].T + T_W_L[:3, 3]
    else:
        p_W = np.full((len(fixes), 3), np.nan)
    datum = info.datum_W or run.datum
    errors = horizontal_errors(fixes, info.gnss_truth, datum) if datum is not None else [None] * len(fixes)
    return [
        GnssMark(fix.stamp_ns, (float(p[0]), float(p[1]), float(p[2])), used, "" if used else reason, e)
        for (fix, used, reason), p, e in zip(run.gnss_decisions, p_W, errors, strict=True)
    ]


def _write_mcap(
    path: Path, info: BagInfo, run: EstimateRun, T_W_B: FloatArray, map_W: FloatArray, marks: Sequence[GnssMark]
) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if len(map_W) > MAP_POINTS_MCAP:
        map_W = map_W[np.random.default_rng(0).choice(len(map_W), MAP_POINTS_MCAP, replace=False)]
    write_results_mcap(
        path,
        [NamedTrajectory(run.estimator, run.stamps_ns, T_W_B)],
        NamedTrajectory("truth", info.truth_stamps_ns, info.truth_T_W_B),
        map_W if len(map_W) else None,
        marks,
    )


def truth_data(info: BagInfo) -> TrajectoryData:
    return trajectory_data("truth", info.truth_stamps_ns, info.truth_T_W_B)


def curve_data(curve: DriftCurve) -> DriftCurveData:
    def floats(a: FloatArray) -> list[float]:
        return [float(x) for x in np.asarray(a, dtype=np.float64)]

    return DriftCurveData(
        rate_centers_rad_s=floats(curve.rate_centers_rad_s),
        median_pct=floats(curve.median_pct),
        q25_pct=floats(curve.q25_pct),
        q75_pct=floats(curve.q75_pct),
        counts=[int(c) for c in curve.counts],
        slope_pct_per_rad_s=float(curve.slope_pct_per_rad_s),
        segment_rates_rad_s=floats(curve.segment_rates_rad_s),
        segment_drift_pct=floats(curve.segment_drift_pct),
    )


def curve_from_data(data: DriftCurveData) -> DriftCurve:
    return DriftCurve(
        rate_centers_rad_s=np.asarray(data.rate_centers_rad_s, dtype=np.float64),
        median_pct=np.asarray(data.median_pct, dtype=np.float64),
        q25_pct=np.asarray(data.q25_pct, dtype=np.float64),
        q75_pct=np.asarray(data.q75_pct, dtype=np.float64),
        counts=np.asarray(data.counts, dtype=np.int64),
        slope_pct_per_rad_s=data.slope_pct_per_rad_s,
        segment_rates_rad_s=np.asarray(data.segment_rates_rad_s, dtype=np.float64),
        segment_drift_pct=np.asarray(data.segment_drift_pct, dtype=np.float64),
    )


def gnss_rows(runs: Sequence[RunData]) -> list[GnssRow]:
    """Per estimator and class, pooled over the bags: RMS over all the class's poses, median over its segments."""
    rows: list[GnssRow] = []
    for name in dict.fromkeys(r.estimator for r in runs):
        mine = [r for r in runs if r.estimator == name and r.ok]
        for cls in CLASSES:
            parts = [r.classes[cls] for r in mine if cls in r.classes]
            if not parts:
                continue
            poses = sum(p.poses for p in parts)
            sq = sum(p.poses * p.ate_rmse_m**2 for p in parts if p.ate_rmse_m is not None)
            drift = [s.drift_pct for r in mine for s in r.segments if s.label == cls]
            rows.append(
                GnssRow(
                    estimator=name,
                    segment_class=cls,
                    bags=len(parts),
                    poses=poses,
                    ate_rmse_m=float(np.sqrt(sq / poses)) if poses else None,
                    drift_median_pct=float(np.median(drift)) if drift else None,
                    fixes_used=sum(p.fixes_used for p in parts),
                    fixes_rejected=sum(p.fixes_rejected for p in parts),
                )
            )
    return rows
