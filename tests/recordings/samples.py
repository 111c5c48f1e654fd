"""Measurement records for the recordings tests: values a bag can carry exactly, distinct log times."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pierlio.drivers.types import FixQuality, GnssFix, ImuSample, OdometrySample, PointCloud
from pierlio.drivers.vlp16 import Datagram, ReturnMode, encode_packets

T0_NS = 1_700_000_000_123_456_789
SWEEP_NS = 100_000_000


@dataclass(frozen=True)
class Written:
    kind: str
    topic: str
    log_ns: int
    record: ImuSample | GnssFix | OdometrySample | PointCloud


def v3(values: np.ndarray) -> tuple[float, float, float]:
    return (float(values[0]), float(values[1]), float(values[2]))


def v4(values: np.ndarray) -> tuple[float, float, float, float]:
    return (float(values[0]), float(values[1]), float(values[2]), float(values[3]))


def imu(rng: np.random.Generator, stamp_ns: int, with_orientation: bool) -> ImuSample:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return ImuSample(
        stamp_ns,
        v3(rng.normal(0, 0.3, 3)),
        v3(rng.normal(0, 1, 3) + np.array([0.0, 0.0, 9.81])),
        v4(q) if with_orientation else None,
    )


def fix(stamp_ns: int, quality: FixQuality, sigma_m: float, lat: float = 43.3, lon: float = 5.36) -> GnssFix:
    """A fix as NavSatFix can carry it: no satellite count, no receiver accuracies, no UTC time."""
    var = sigma_m**2
    cov = ((var, 0.0, 0.0), (0.0, var, 0.0), (0.0, 0.0, 4 * var))
    if quality == FixQuality.NO_FIX:  # no position and no covariance: NaN, as the reader gives them back
        nan = float("nan")
        lat, lon, cov = nan, nan, ((nan, nan, nan), (nan, nan, nan), (nan, nan, nan))
    return GnssFix(stamp_ns, lat, lon, 52.5, quality, 0, cov)


def odometry(rng: np.random.Generator, stamp_ns: int) -> OdometrySample:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    cov = tuple(float(v) for v in rng.uniform(0, 1e-3, 36))
    return OdometrySample(
        stamp_ns,
        v3(rng.normal(0, 10, 3)),
        v4(q),
        v3(rng.normal(0, 1, 3)),
        v3(rng.normal(0, 0.2, 3)),
        "map",
        "base_link",
        cov,
        None,
    )


def cloud(rng: np.random.Generator, stamp_ns: int, n: int) -> PointCloud:
    """Coordinates exactly representable in float32 (what PointCloud2 stores)."""
    xyz = rng.normal(0, 20, (n, 3)).astype(np.float32).astype(np.float64)
    return PointCloud(
        stamp_ns,
        xyz,
        rng.integers(0, 256, n).astype(np.uint8),
        rng.integers(0, 16, n).astype(np.uint16),
        stamp_ns + np.sort(rng.integers(0, SWEEP_NS, n)),
        rng.integers(0, 3, n).astype(np.uint8),
    )


def run(rng: np.random.Generator, seconds: int, points: int = 500) -> list[Written]:
    """10 Hz sweeps and odometry, 100 Hz IMU, 1 Hz fixes of every quality; log time = stamp + latency."""
    out: list[Written] = []
    qualities = [FixQuality.RTK_FIXED, FixQuality.RTK_FLOAT, FixQuality.SINGLE, FixQuality.DGNSS, FixQuality.NO_FIX]
    sigmas = {FixQuality.RTK_FIXED: 0.014, FixQuality.RTK_FLOAT: 0.3, FixQuality.SINGLE: 1.5, FixQuality.DGNSS: 0.8}
    for k in range(seconds * 100):
        stamp = T0_NS + k * 10_000_000
        out.append(Written("imu", "/imu/data", stamp + 1_001, imu(rng, stamp, with_orientation=k % 3 != 0)))
        if k % 10 == 0:
            out.append(Written("scan", "/velodyne_points", stamp + SWEEP_NS + 2_003, cloud(rng, stamp, points)))
            out.append(Written("truth", "/ground_truth/odom", stamp + 3_007, odometry(rng, stamp)))
        if k % 100 == 50:
            quality = qualities[(k // 100) % len(qualities)]
            out.append(Written("gnss", "/gnss/fix", stamp + 40_009, fix(stamp, quality, sigmas.get(quality, 0.0))))
    return sorted(out, key=lambda w: w.log_ns)


def packet_stream(n_packets: int, start_ns: int = T0_NS) -> list[Datagram]:
    """A VLP-16 spinning at 10 Hz (0.2 deg per firing sequence), every laser seeing a wall 5 m away."""
    sequences = np.arange(n_packets * 12).reshape(n_packets, 12) * 2
    azimuth = np.radians(((1234 + sequences * 20) % 36000) / 100.0)
    offset_us = np.arange(n_packets) * 1327
    toh = (offset_us + (start_ns // 1000) % 3_600_000_000) % 3_600_000_000
    distance = np.full((n_packets, 12, 32), 5.0)
    raw = encode_packets(distance, np.full((n_packets, 12, 32), 7), azimuth, ReturnMode.STRONGEST, toh)
    return [Datagram(start_ns + int(o) * 1000, row.tobytes()) for o, row in zip(offset_us, raw, strict=True)]
