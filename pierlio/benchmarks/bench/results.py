"""The results folder of one benchmark run and `results.json`, which holds every number and every array the
report needs: `report.py` rebuilds report.md, the CSVs and all plots from this file alone.

Layout: ``OUT/<UTC timestamp>/`` with ``OUT/latest`` pointing at the newest; inside, ``results.json``,
``report.md``, ``*.csv``, ``*.png``, ``config.yaml`` and ``runs/<bag>/<estimator>/results.mcap``.
Trajectories are stored decimated and in the frame of the bag's ground truth (each estimate placed there by
its first pose), so that plots of different estimators overlay without any further alignment.
"""

from __future__ import annotations

import json
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, ValidationError
from scipy.spatial.transform import Rotation

from pierlio.core.errors import ConfigError
from pierlio.core.model import StrictModel, describe_validation_error

RESULTS_FILE = "results.json"
SCHEMA = "pierlio-bench/1"
SegmentClass = Literal["open-sea", "under-pier", "partial"]
Section = Literal["drift", "gnss", "speed", "table2", "trajectories"]


class TrajectoryData(StrictModel):
    name: str
    stamps_ns: list[int]
    xyz_m: list[tuple[float, float, float]]
    quat_xyzw: list[tuple[float, float, float, float]]

    def matrices(self) -> np.ndarray:
        T = np.tile(np.eye(4), (len(self.stamps_ns), 1, 1))
        if self.stamps_ns:
            T[:, :3, :3] = Rotation.from_quat(np.asarray(self.quat_xyzw)).as_matrix()
            T[:, :3, 3] = np.asarray(self.xyz_m)
        return T


class SpanData(StrictModel):
    t0_ns: int
    t1_ns: int
    label: SegmentClass


class SegmentData(StrictModel):
    """One fixed-length stretch of the truth path and what an estimator did over it."""

    t0_ns: int
    t1_ns: int
    length_m: float
    drift_pct: float
    rate_rad_s: float  # RMS of sqrt(wx^2 + wy^2) from the IMU over the segment's span
    label: SegmentClass


class GnssMarkData(StrictModel):
    stamp_ns: int
    p_m: tuple[float, float, float]  # in the truth's frame, like the trajectories
    used: bool
    reason: str
    error_m: float | None = None


class ClassMetrics(StrictModel):
    """One estimator on one bag over the poses of one segment class (open sea / under the pier)."""

    poses: int
    ate_rmse_m: float | None
    drift_median_pct: float | None
    segments: int
    fixes_used: int
    fixes_rejected: int


class RunData(StrictModel):
    bag: str
    estimator: str
    ok: bool
    error: str | None = None
    run_dir: str | None = None
    wall_s: float = 0.0
    scans: int = 0
    duration_s: float = 0.0
    processing_s: float = 0.0
    ms_per_scan: float | None = None
    realtime_factor: float | None = None
    ate_rmse_m: float | None = None
    ate_alignment: str = "first-pose"
    end_error_pct: float | None = None
    gnss_used: int = 0
    gnss_rejected: int = 0
    loop_closures: int = 0
    config: dict[str, Any] = Field(default_factory=dict)
    segments: list[SegmentData] = Field(default_factory=list)
    classes: dict[str, ClassMetrics] = Field(default_factory=dict)
    trajectory: TrajectoryData | None = None
    gnss_marks: list[GnssMarkData] = Field(default_factory=list)


class BagData(StrictModel):
    name: str
    path: str
    params: dict[str, Any] = Field(default_factory=dict)
    simulated: bool
    duration_s: float
    imu_rate_rms_rad_s: float
    span_rule: str
    spans: list[SpanData] = Field(default_factory=list)
    truth: TrajectoryData
    map_xyz_m: list[tuple[float, float, float]] = Field(default_factory=list)


class DriftCurveData(StrictModel):
    rate_centers_rad_s: list[float]
    median_pct: list[float]
    q25_pct: list[float]
    q75_pct: list[float]
    counts: list[int]
    slope_pct_per_rad_s: float
    segment_rates_rad_s: list[float]
    segment_drift_pct: list[float]


class GnssRow(StrictModel):
    estimator: str
    segment_class: SegmentClass
    bags: int
    poses: int
    ate_rmse_m: float | None
    drift_median_pct: float | None
    fixes_used: int
    fixes_rejected: int


class SpeedRow(StrictModel):
    estimator: str
    runs: int
    scans: int
    ms_per_scan: float
    realtime_factor: float
    ratio_to_kiss_icp: float | None


class Table2Row(StrictModel):
    case: str
    seed: int
    ok: bool
    error: str | None = None
    values: dict[str, Any] = Field(default_factory=dict)


class Finding(StrictModel):
    case: str
    claim: str
    rule: str
    reproduced: bool | None
    detail: str


class Results(StrictModel):
    schema_version: str = SCHEMA
    kind: str
    title: str
    created_utc: str
    command: str
    sections: list[Section]
    config: dict[str, Any] = Field(default_factory=dict)
    bags: list[BagData] = Field(default_factory=list)
    runs: list[RunData] = Field(default_factory=list)
    drift: dict[str, DriftCurveData] = Field(default_factory=dict)
    drift_bins_rad_s: list[float] = Field(default_factory=list)
    gnss: list[GnssRow] = Field(default_factory=list)
    speed: list[SpeedRow] = Field(default_factory=list)
    table2: list[Table2Row] = Field(default_factory=list)
    findings: list[Finding] = Field(default_factory=list)
    wall_s: float = 0.0


def utc_stamp() -> str:
    return datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")


def create_results_dir(out: Path, stamp: str | None = None) -> Path:
    """``out/<stamp>/`` (made new) and ``out/latest`` pointing at it (a relative link, so ``out`` may move)."""
    stamp = stamp or utc_stamp()
    target = out / stamp
    suffix = 1
    while target.exists():  # two runs within the same second
        target = out / f"{stamp}-{suffix}"
        suffix += 1
    try:
        target.mkdir(parents=True)
        latest = out / "latest"
        if latest.is_symlink() or latest.exists():
            latest.unlink()
        os.symlink(target.name, latest)
    except OSError as err:
        raise ConfigError(f"{out}: cannot create the results folder: {err.strerror or err}") from err
    return target


def write_results(folder: Path, results: Results) -> Path:
    path = folder / RESULTS_FILE
    # Compact: the arrays dominate (an indented list puts every number on a line of its own, doubling the size).
    path.write_text(json.dumps(results.model_dump(mode="json"), separators=(",", ":"), allow_nan=True) + "\n")
    return path


def read_results(folder: Path) -> Results:
    """A results folder (or its results.json, or OUT whose ``latest`` points at one)."""
    path = folder if folder.is_file() else folder / RESULTS_FILE
    if not path.is_file() and (folder / "latest" / RESULTS_FILE).is_file():
        path = folder / "latest" / RESULTS_FILE
    try:
        data = json.loads(path.read_text())
    except OSError as err:
        raise ConfigError(f"{folder}: no {RESULTS_FILE} to report from ({err.strerror or err})") from err
    except json.JSONDecodeError as err:
        raise ConfigError(f"{path}: not valid JSON (line {err.lineno})") from err
    if not isinstance(data, dict) or data.get("schema_version") != SCHEMA:
        raise ConfigError(f"{path}: not a pierlio bench results file (expected schema {SCHEMA})")
    try:
        return Results.model_validate(data)
    except ValidationError as err:
        raise ConfigError(describe_validation_error(err, str(path))) from err


def trajectory_data(name: str, stamps_ns: np.ndarray, T: np.ndarray, max_poses: int = 2000) -> TrajectoryData:
    """Decimated to at most ``max_poses`` (evenly by index; the last pose kept) for plots."""
    n = len(stamps_ns)
    keep = np.unique(np.linspace(0, n - 1, min(n, max_poses)).round().astype(int)) if n else np.zeros(0, int)
    T = np.asarray(T).reshape(-1, 4, 4)[keep]
    quat = Rotation.from_matrix(T[:, :3, :3]).as_quat() if len(keep) else np.zeros((0, 4))
    return TrajectoryData(
        name=name,
        stamps_ns=[int(s) for s in np.asarray(stamps_ns)[keep]],
        xyz_m=[(float(x), float(y), float(z)) for x, y, z in np.round(T[:, :3, 3], 4)],
        quat_xyzw=[(float(a), float(b), float(c), float(d)) for a, b, c, d in np.round(quat, 6)],
    )


def decimate_points(points: np.ndarray, max_points: int = 20000, seed: int = 0) -> list[tuple[float, float, float]]:
    """A seeded random subset of at most ``max_points`` (the map only needs to show the structure)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) > max_points:
        pts = pts[np.sort(np.random.default_rng(seed).choice(len(pts), max_points, replace=False))]
    return [(float(x), float(y), float(z)) for x, y, z in np.round(pts, 3)]
