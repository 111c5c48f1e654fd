"""What a benchmark needs from a bag besides the estimators' runs: its truth, its IMU rates, its GNSS spans.

Read once per bag (as a job of its own, beside the estimator jobs), so every estimator is scored against
exactly the same truth, rates and spans.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pierlio.benchmarks.bench.drift import ImuRates, imu_rates
from pierlio.benchmarks.bench.gnss_bench import (
    FIX_RULE,
    SIM_RULE,
    Span,
    scenario_json_datum,
    scenario_of,
    spans_from_fixes,
    spans_from_sky,
)
from pierlio.core.errors import RecordingError
from pierlio.core.geodesy import Datum
from pierlio.drivers.types import GnssFix, OdometrySample
from pierlio.lio.run import extrinsics_from_recording, sim_extras
from pierlio.recordings.recording import Recording
from pierlio.recordings.source import open_recording
from pierlio.recordings.tf import odometry_pose
from pierlio.recordings.topics import Topics


@dataclass(frozen=True)
class BagSource:
    """A bag to benchmark: its path, a short name for tables, and the sweep values that made it (if any)."""

    path: Path
    name: str
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class BagJob:
    source: BagSource
    topics: Topics


@dataclass
class BagInfo:
    source: BagSource
    truth_stamps_ns: np.ndarray
    truth_T_W_B: np.ndarray
    rates: ImuRates
    scenario: dict[str, Any] | None
    gnss_truth: dict[int, GnssFix]
    datum_W: Datum | None  # a simulated world is ENU at this datum
    spans: list[Span]
    span_rule: str
    duration_s: float


def check_bag(path: Path, topics: Topics) -> None:
    """The bag opens and has LiDAR, IMU and the ground-truth topic; else one line naming what it has."""
    with open_recording(path, topics) as recording:
        kinds = recording.present_kinds
        missing = [k for k in ("scan", "imu", "truth") if k not in kinds]
        if missing:
            found = ", ".join(sorted(t.topic for t in recording.topics_info())) or "no topics"
            want = {
                "scan": f"LiDAR ({topics.points} or {topics.packets})",
                "imu": f"IMU {topics.imu}",
                "truth": f"ground truth {topics.truth}",
            }
            raise RecordingError(
                f"{path}: no {' and no '.join(want[m] for m in missing)} topic (the bag has: {found}; "
                "name the truth topic with --truth-topic)"
            )


def prepare_bag(job: BagJob) -> BagInfo:
    """Truth, IMU rates, and the open-sea / under-pier spans of one bag (a worker-process job)."""
    with open_recording(job.source.path, job.topics) as recording:
        R_B_imu = extrinsics_from_recording(recording).T_B_imu[:3, :3]
        rates = imu_rates(recording, R_B_imu)
        truth_t, truth_T, fixes = _truth_and_fixes(recording)
        scenario, gnss_truth = sim_extras(recording)
    if truth_t.size < 2:
        raise RecordingError(f"{job.source.path}: fewer than two ground-truth poses on {job.topics.truth}")
    sim = scenario_of(scenario)
    if sim is not None:
        spans, rule = spans_from_sky(sim, truth_t, truth_T), SIM_RULE
    else:
        spans, rule = (spans_from_fixes(fixes, int(truth_t[0]), int(truth_t[-1])) if fixes else []), FIX_RULE
    return BagInfo(
        source=job.source,
        truth_stamps_ns=truth_t,
        truth_T_W_B=truth_T,
        rates=rates,
        scenario=scenario,
        gnss_truth=gnss_truth,
        datum_W=scenario_json_datum(scenario),
        spans=spans,
        span_rule=rule if spans else "no GNSS in this bag",
        duration_s=float(truth_t[-1] - truth_t[0]) / 1e9,
    )


def _truth_and_fixes(recording: Recording) -> tuple[np.ndarray, np.ndarray, list[GnssFix]]:
    kinds = [k for k in ("truth", "gnss") if k in recording.present_kinds]
    stamps: list[int] = []
    poses: list[np.ndarray] = []
    fixes: list[GnssFix] = []
    for item in recording.measurements(kinds):
        if isinstance(item.record, OdometrySample):
            stamps.append(item.record.stamp_ns)
            poses.append(odometry_pose(item.record))
        elif isinstance(item.record, GnssFix):
            fixes.append(item.record)
    order = np.argsort(np.asarray(stamps, dtype=np.int64), kind="stable")
    T = np.asarray(poses).reshape(-1, 4, 4)[order]
    return np.asarray(stamps, dtype=np.int64)[order], T, sorted(fixes, key=lambda f: f.stamp_ns)
