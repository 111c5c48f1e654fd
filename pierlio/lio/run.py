"""The estimator over a whole recording: one function from a source to a result (the library API of `run`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pierlio.core.errors import RecordingError
from pierlio.drivers.types import GnssFix, ImuSample, OdometrySample, PointCloud
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.estimator import Estimator
from pierlio.lio.estimator_types import EstimatorStats, Extrinsics, ScanRecord
from pierlio.recordings.recording import Recording
from pierlio.recordings.tf import odometry_pose, tf_from_msg

FloatArray = np.ndarray


@dataclass(frozen=True)
class FrameNames:
    base: str = "base_link"
    lidar: str = "velodyne"
    imu: str = "imu_link"
    gnss: str = "gnss_link"


@dataclass
class RunResult:
    """Everything `pierlio run` writes, in memory."""

    stamps_ns: np.ndarray
    T_L_B: np.ndarray
    imu_stamps_ns: np.ndarray
    imu_T_L_B: np.ndarray
    frontend_stamps_ns: np.ndarray  # the front end's own chain, in its map frame (Estimator.frontend_trajectory)
    frontend_T_map_B: np.ndarray
    map_points: FloatArray
    records: list[ScanRecord]
    stats: EstimatorStats
    extrinsics: Extrinsics
    duration_s: float
    wall_s: float
    truth_stamps_ns: np.ndarray
    truth_T: np.ndarray
    T_ENU_L: FloatArray | None
    datum: object
    gnss_decisions: list[tuple[GnssFix, bool, str]]

    @property
    def realtime_factor(self) -> float:
        return self.duration_s / self.wall_s if self.wall_s > 0 else float("inf")


def extrinsics_from_recording(recording: Recording, frames: FrameNames = FrameNames()) -> Extrinsics:
    """Sensor mounts from the bag's /tf_static (base -> sensor), identity for what it does not hold."""
    found: dict[str, FloatArray] = {}
    try:
        for raw in recording.messages(["/tf_static"]):
            for tf in tf_from_msg(recording.decode(raw)):
                if tf.parent == frames.base:
                    found[tf.child] = tf.T_parent_child
    except RecordingError:
        found = {}
    eye = np.eye(4)
    lidar, imu, gnss = (found.get(name) for name in (frames.lidar, frames.imu, frames.gnss))
    source = "/tf_static" if found else "identity (no /tf_static with base_link -> sensors)"
    return Extrinsics(
        T_B_lidar=eye if lidar is None else lidar,
        T_B_imu=eye if imu is None else imu,
        p_B_antenna=np.zeros(3) if gnss is None else gnss[:3, 3],
        source=source,
    )


def run_estimator(
    recording: Recording,
    config: EstimatorConfig,
    extrinsics: Extrinsics | None = None,
    progress: Callable[[float], None] | None = None,
) -> RunResult:
    """Feed every measurement of ``recording`` to a fresh estimator in arrival order."""
    ex = extrinsics if extrinsics is not None else extrinsics_from_recording(recording)
    estimator = Estimator(config, ex)
    truth_t: list[int] = []
    truth_T: list[FloatArray] = []
    first = last = None
    total, scans = _expected_scans(recording), 0
    tic = time.perf_counter()
    for item in recording.measurements():
        record = item.record
        first = item.log_ns if first is None else first
        last = item.log_ns
        if isinstance(record, ImuSample):
            estimator.add_imu(record)
        elif isinstance(record, PointCloud):
            estimator.add_scan(record)
            scans += 1
            if progress is not None and total:
                progress(min(1.0, scans / total))
        elif isinstance(record, GnssFix):
            estimator.add_gnss(record)
        elif isinstance(record, OdometrySample):
            truth_t.append(record.stamp_ns)
            truth_T.append(odometry_pose(record))
    estimator.finish()
    wall = time.perf_counter() - tic
    stamps, poses = estimator.trajectory()
    imu_stamps, imu_poses = estimator.imu_rate_trajectory()
    frontend_stamps, frontend_poses = estimator.frontend_trajectory()
    return RunResult(
        stamps_ns=stamps,
        T_L_B=poses,
        imu_stamps_ns=imu_stamps,
        imu_T_L_B=imu_poses,
        frontend_stamps_ns=frontend_stamps,
        frontend_T_map_B=frontend_poses,
        map_points=estimator.map_points(),
        records=estimator.records,
        stats=estimator.stats,
        extrinsics=ex,
        duration_s=((last or 0) - (first or 0)) / 1e9,
        wall_s=wall,
        truth_stamps_ns=np.array(truth_t, dtype=np.int64),
        truth_T=np.array(truth_T).reshape(-1, 4, 4),
        T_ENU_L=estimator.T_ENU_L(),
        datum=estimator.datum(),
        gnss_decisions=estimator.gnss_decisions,
    )


def _expected_scans(recording: Recording) -> int:
    """How many sweeps to expect (the largest LiDAR topic's message count; 0 when unknown): for progress."""
    counts = [t.count for t in recording.topics_info() if t.msgtype.endswith(("PointCloud2", "VelodyneScan"))]
    return max(counts, default=0)


def sim_extras(recording: Recording) -> tuple[dict[str, object] | None, dict[int, GnssFix]]:
    """A simulated bag's scenario (parsed JSON) and its true antenna positions by fix stamp, when present."""
    import json

    from pierlio.recordings.convert import gnss_from_msg, string_from_msg

    scenario: dict[str, object] | None = None
    truth: dict[int, GnssFix] = {}
    topics = {t.topic for t in recording.topics_info()}
    if "/sim/scenario" in topics:
        for raw in recording.messages(["/sim/scenario"]):
            scenario = json.loads(string_from_msg(recording.decode(raw)))
    if "/sim/gnss_truth" in topics:
        for raw in recording.messages(["/sim/gnss_truth"]):
            fix = gnss_from_msg(recording.decode(raw))
            truth[fix.stamp_ns] = fix
    return scenario, truth
