"""Peer estimators behind one small adapter each, run on exactly the same recordings as ours.

Plain kiss-icp is its own pipeline (`kiss_icp.kiss_icp.KissICP`: constant-velocity deskew, its adaptive
threshold, its voxel map) fed the same sweeps; its LiDAR-frame poses are re-expressed as base-frame poses
so that they compare with ours and with the truth.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from kiss_icp.config import KISSConfig
from kiss_icp.config.config import DataConfig
from kiss_icp.kiss_icp import KissICP

from pierlio.drivers.types import OdometrySample, PointCloud
from pierlio.lio.run import extrinsics_from_recording
from pierlio.recordings.recording import Recording
from pierlio.recordings.tf import odometry_pose

FloatArray = np.ndarray


@dataclass
class PeerResult:
    name: str
    stamps_ns: np.ndarray
    T_L_B: np.ndarray
    truth_stamps_ns: np.ndarray
    truth_T: np.ndarray
    processing_s: float
    duration_s: float

    @property
    def realtime_factor(self) -> float:
        return self.duration_s / self.processing_s if self.processing_s > 0 else float("inf")


class SweepOdometry(Protocol):
    """kiss-icp's pipeline interface, shared by its derivatives (genz-icp): one sweep at a time, per-point
    times normalized to the sweep, the LiDAR's pose after it."""

    last_pose: FloatArray

    def register_frame(self, frame: FloatArray, timestamps: FloatArray) -> Any: ...


def run_kiss_icp(recording: Recording, max_range_m: float = 60.0, min_range_m: float = 1.0) -> PeerResult:
    """kiss-icp's own pipeline on every sweep of ``recording`` (deskew on, default config otherwise)."""
    config = KISSConfig(data=DataConfig(max_range=max_range_m, min_range=min_range_m, deskew=True))
    config.mapping.voxel_size = max_range_m / 100.0
    return run_sweep_odometry(recording, "kiss-icp", KissICP(config))


def run_sweep_odometry(recording: Recording, name: str, odometry: SweepOdometry) -> PeerResult:
    """A kiss-icp-style pipeline on every sweep of ``recording``, its poses re-expressed in base_link."""
    T_B_lidar = extrinsics_from_recording(recording).T_B_lidar
    stamps: list[int] = []
    poses: list[FloatArray] = []
    truth_t: list[int] = []
    truth_T: list[FloatArray] = []
    spent = 0.0
    first = last = None
    for item in recording.measurements():
        first = item.log_ns if first is None else first
        last = item.log_ns
        record = item.record
        if isinstance(record, OdometrySample):
            truth_t.append(record.stamp_ns)
            truth_T.append(odometry_pose(record))
        if not isinstance(record, PointCloud) or len(record) == 0:
            continue
        t = record.time_ns
        t0, t1 = int(t.min()), int(t.max())
        tic = time.perf_counter()
        # kiss-icp wants per-point times normalized to the sweep and deskews to its middle.
        odometry.register_frame(np.asarray(record.xyz_m, np.float64), (t - t0) / max(t1 - t0, 1))
        spent += time.perf_counter() - tic
        stamps.append((t0 + t1) // 2)
        poses.append(T_B_lidar @ odometry.last_pose @ np.linalg.inv(T_B_lidar))
    return PeerResult(
        name=name,
        stamps_ns=np.array(stamps, dtype=np.int64),
        T_L_B=np.array(poses).reshape(-1, 4, 4),
        truth_stamps_ns=np.array(truth_t, dtype=np.int64),
        truth_T=np.array(truth_T).reshape(-1, 4, 4),
        processing_s=spent,
        duration_s=((last or 0) - (first or 0)) / 1e9,
    )
