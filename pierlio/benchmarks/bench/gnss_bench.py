"""GNSS on versus off, open sea and under the pier separately.

Which stretches of a run are "open sea" and which are "under the pier" (the rule, written into the report):
- a simulated bag (its scenario on /sim/scenario): the sky visibility at the TRUE antenna position, ray cast
  in the scenario's world at 2 Hz, with the receiver model's own thresholds: at or above
  ``gnss.open_sky_visibility`` open sea, below ``gnss.blocked_visibility`` under the pier, partial between;
- any other bag: the receiver's fix quality: RTK fixed is open sea, RTK float partial, anything worse (single,
  DGNSS, no fix) or more than 1 s without a fix under the pier.
Per class and per run: ATE (first-pose alignment over the whole run, the errors of the class's poses),
the median drift of the segments whose midpoint lies in the class, and the fixes used / rejected there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from evo.core import metrics
from evo.core.trajectory import PoseTrajectory3D

from pierlio.benchmarks.ate import MetricsError, interpolate_poses
from pierlio.benchmarks.bench.drift import Segment
from pierlio.benchmarks.bench.results import ClassMetrics
from pierlio.core.geodesy import Datum, geodetic_to_enu
from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.sim.scenario import Scenario

FloatArray = np.ndarray
CLASSES = ("open-sea", "under-pier", "partial")
SIM_RULE = "sky visibility at the true antenna (simulator's open/blocked thresholds)"
FIX_RULE = "fix quality: RTK fixed open sea, RTK float partial, worse or no fix for 1 s under the pier"
_SKY_STEP_NS = 500_000_000
_FIX_GAP_NS = 1_000_000_000


@dataclass(frozen=True)
class Span:
    t0_ns: int
    t1_ns: int
    label: str


def scenario_of(data: dict[str, object] | None) -> Scenario | None:
    """The Scenario of a simulated bag's /sim/scenario JSON (which also carries what the run decided)."""
    if data is None:
        return None
    return Scenario.model_validate({k: v for k, v in data.items() if k != "run"})


def spans_from_sky(scenario: Scenario, truth_stamps_ns: np.ndarray, truth_T: FloatArray) -> list[Span]:
    from pierlio.sim.worlds import build_world

    if not scenario.gnss_enabled:
        return []
    order = np.argsort(truth_stamps_ns, kind="stable")
    t_all, T_all = np.asarray(truth_stamps_ns, np.int64)[order], np.asarray(truth_T)[order]
    stamps = np.arange(t_all[0], t_all[-1] + 1, _SKY_STEP_NS, dtype=np.int64)
    T = interpolate_poses(stamps, t_all, T_all)
    antenna_W = T[:, :3, 3] + np.einsum("nij,j->ni", T[:, :3, :3], np.asarray(scenario.gnss.antenna_p_B_m))
    visibility = build_world(scenario).sky_visibility(antenna_W)
    spec = scenario.gnss
    labels = np.where(
        visibility >= spec.open_sky_visibility,
        "open-sea",
        np.where(visibility < spec.blocked_visibility, "under-pier", "partial"),
    )
    return _runs(stamps, labels, int(t_all[-1]))


def spans_from_fixes(fixes: Sequence[GnssFix], start_ns: int, end_ns: int) -> list[Span]:
    stamps = np.arange(start_ns, end_ns + 1, _SKY_STEP_NS, dtype=np.int64)
    if not fixes:
        return [Span(start_ns, end_ns, "under-pier")]
    fix_t = np.array([f.stamp_ns for f in fixes], dtype=np.int64)
    quality = np.array([int(f.quality) for f in fixes])
    idx = np.clip(np.searchsorted(fix_t, stamps, side="right") - 1, 0, len(fixes) - 1)
    fresh = (stamps >= fix_t[idx]) & (stamps - fix_t[idx] <= _FIX_GAP_NS)
    q = np.where(fresh, quality[idx], int(FixQuality.NO_FIX))
    labels = np.where(
        q == FixQuality.RTK_FIXED, "open-sea", np.where(q == FixQuality.RTK_FLOAT, "partial", "under-pier")
    )
    return _runs(stamps, labels, end_ns)


def _runs(stamps: np.ndarray, labels: np.ndarray, end_ns: int) -> list[Span]:
    """Contiguous runs of one label; each sample stands for the time until the next."""
    if stamps.size == 0:
        return []
    change = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [stamps.size]])
    return [
        Span(int(stamps[a]), int(stamps[b]) if b < stamps.size else end_ns, str(labels[a]))
        for a, b in zip(starts, ends, strict=True)
    ]


def label_at(spans: Sequence[Span], stamps_ns: np.ndarray) -> np.ndarray:
    """The class of each stamp ("" outside every span)."""
    out = np.full(np.shape(stamps_ns), "", dtype=object)
    for span in spans:
        out[(stamps_ns >= span.t0_ns) & (stamps_ns <= span.t1_ns)] = span.label
    return out


def pose_errors(
    est_stamps_ns: np.ndarray, est_T: FloatArray, truth_stamps_ns: np.ndarray, truth_T: FloatArray
) -> tuple[np.ndarray, FloatArray]:
    """Per-pose position error after first-pose alignment (evo's APE), at the stamps inside the truth."""
    order = np.argsort(truth_stamps_ns, kind="stable")
    ref_t, ref_T = np.asarray(truth_stamps_ns, np.int64)[order], np.asarray(truth_T)[order]
    stamps = np.asarray(est_stamps_ns, np.int64)
    inside = (stamps >= ref_t[0]) & (stamps <= ref_t[-1])
    if inside.sum() < 2:
        raise MetricsError("the estimate and the ground truth do not overlap in time")
    stamps, est = stamps[inside], np.asarray(est_T)[inside]
    seconds = stamps / 1e9
    traj_ref = PoseTrajectory3D(poses_se3=list(interpolate_poses(stamps, ref_t, ref_T)), timestamps=seconds)
    traj_est = PoseTrajectory3D(poses_se3=list(est), timestamps=seconds)
    traj_est.align_origin(traj_ref)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((traj_ref, traj_est))
    return stamps, np.asarray(ape.error, dtype=np.float64)


def class_results(
    spans: Sequence[Span],
    error_stamps_ns: np.ndarray,
    errors_m: FloatArray,
    segs: Sequence[Segment],
    decisions: Sequence[tuple[GnssFix, bool, str]],
) -> dict[str, ClassMetrics]:
    """Per class present in ``spans``: ATE over its poses, median segment drift, fixes used / rejected."""
    pose_class = label_at(spans, error_stamps_ns)
    mid = np.array([(s.t0_ns + s.t1_ns) // 2 for s in segs], dtype=np.int64)
    seg_class = label_at(spans, mid)
    fix_class = label_at(spans, np.array([f.stamp_ns for f, _, _ in decisions], dtype=np.int64))
    used = np.array([u for _, u, _ in decisions], dtype=bool)
    drift = np.array([s.drift_pct for s in segs], dtype=np.float64)
    out: dict[str, ClassMetrics] = {}
    for name in CLASSES:
        if not any(span.label == name for span in spans):
            continue
        e = errors_m[pose_class == name]
        d = drift[seg_class == name]
        f = fix_class == name
        out[name] = ClassMetrics(
            poses=int(e.size),
            ate_rmse_m=float(np.sqrt(np.mean(e**2))) if e.size else None,
            drift_median_pct=float(np.median(d)) if d.size else None,
            segments=int(d.size),
            fixes_used=int((used & f).sum()),
            fixes_rejected=int((~used & f).sum()),
        )
    return out


def fix_positions_L(fixes: Sequence[GnssFix], T_ENU_L: FloatArray, datum: Datum) -> FloatArray:
    """(n, 3) each fix's antenna position in the estimator's L (through its GNSS alignment)."""
    if not fixes:
        return np.zeros((0, 3))
    enu = geodetic_to_enu(np.array([[f.lat_deg, f.lon_deg, f.height_m] for f in fixes]), datum).reshape(-1, 3)
    T_L_ENU = np.linalg.inv(T_ENU_L)
    return np.asarray(enu @ T_L_ENU[:3, :3].T + T_L_ENU[:3, 3])


def horizontal_errors(fixes: Sequence[GnssFix], truth: dict[int, GnssFix], datum: Datum) -> list[float | None]:
    """Each fix's horizontal distance from the true antenna position (None where the truth is unknown)."""
    out: list[float | None] = []
    for fix in fixes:
        true = truth.get(fix.stamp_ns)
        if true is None:
            out.append(None)
            continue
        pair = geodetic_to_enu(
            np.array([[fix.lat_deg, fix.lon_deg, fix.height_m], [true.lat_deg, true.lon_deg, true.height_m]]), datum
        )
        out.append(float(np.hypot(*(pair[0, :2] - pair[1, :2]))))
    return out


def scenario_json_datum(data: dict[str, object] | None) -> Datum | None:
    """The datum of a simulated world (W is ENU there), from /sim/scenario."""
    scenario = scenario_of(data)
    if scenario is None:
        return None
    g = scenario.gnss
    return Datum(g.datum_lat_deg, g.datum_lon_deg, g.datum_h_m)
