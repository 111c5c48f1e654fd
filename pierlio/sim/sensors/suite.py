"""The non-LiDAR sensors of a scenario, sampled chunk by chunk and handed to the bag in log-time order.

Topics and frames follow design section 3: `/imu/data` (frame imu_link), `/gnss/fix` and `/gnss/ubx`
(gnss_link), `/ground_truth/odom` (world -> base_link), `/tf_static` for every mount; `/sim/gnss_truth`
holds the true antenna position at each fix epoch so that corrupted fixes can be counted later.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from pierlio.drivers.types import FixQuality, GnssFix, ImuSample, OdometrySample
from pierlio.recordings.writer import BagWriter
from pierlio.sim.scenario import Scenario
from pierlio.sim.sensors.gnss import GnssBatch, GnssModel
from pierlio.sim.sensors.imu import ImuModel, to_samples
from pierlio.sim.sensors.mount import Mount
from pierlio.sim.track import MotionTrack
from pierlio.sim.world import World

Put = Callable[[int, str, Callable[[], None]], None]

IMU_LATENCY_NS = 1_000_000  # a MIP packet at 921600 baud plus the host's read
GNSS_LATENCY_NS = 40_000_000  # a ZED-F9P delivers its solution tens of ms after the epoch
WORLD_FRAME = "world"
BASE_FRAME = "base_link"


class SensorSuite:
    def __init__(self, scenario: Scenario, world: World, rng: np.random.Generator) -> None:
        imu_rng, gnss_rng = rng.spawn(2)
        self.scenario, self.world = scenario, world
        self.imu = ImuModel(scenario.imu, imu_rng)
        self.gnss = GnssModel(scenario.gnss, gnss_rng) if scenario.gnss_enabled else None
        self.truth_period_ns = round(1e9 / scenario.truth_rate_hz)

    def write_static(self, writer: BagWriter, put: Put, stamp_ns: int) -> None:
        mounts = [("velodyne", self.scenario.lidar.mount), ("imu_link", self.scenario.imu.mount)]
        if self.gnss is not None:
            mounts.append(("gnss_link", Mount(translation_m=self.scenario.gnss.antenna_p_B_m)))
        transforms = [(BASE_FRAME, child, mount.matrix()) for child, mount in mounts]
        put(stamp_ns, "/tf_static", lambda: writer.write_tf_static(stamp_ns, transforms))

    def chunk(self, track: MotionTrack, t0: int, t1: int, writer: BagWriter, put: Put) -> None:
        self._imu(track, t0, t1, writer, put)
        self._truth(track, t0, t1, writer, put)
        if self.gnss is not None:
            self._gnss(self.gnss, track, t0, t1, writer, put)

    def _imu(self, track: MotionTrack, t0: int, t1: int, writer: BagWriter, put: Put) -> None:
        times = self.imu.sample_times_ns(t0, t1)
        if times.size == 0:
            return
        for sample in to_samples(self.imu.sample(track.sample(times))):
            log = sample.stamp_ns + IMU_LATENCY_NS
            put(log, "/imu/data", _imu_writer(writer, log, sample))

    def _truth(self, track: MotionTrack, t0: int, t1: int, writer: BagWriter, put: Put) -> None:
        first = -(-t0 // self.truth_period_ns) * self.truth_period_ns
        times = np.arange(first, t1, self.truth_period_ns, dtype=np.int64)
        if times.size == 0:
            return
        motion = track.sample(times, with_alpha=False)
        xyzw = Rotation.from_matrix(motion.R_W_B).as_quat()
        v_B = np.einsum("nji,nj->ni", motion.R_W_B, motion.v_W)
        for i, stamp in enumerate(times.tolist()):
            sample = OdometrySample(
                stamp_ns=stamp,
                position_m=_triple(motion.p_W[i]),
                quat_wxyz=(float(xyzw[i, 3]), float(xyzw[i, 0]), float(xyzw[i, 1]), float(xyzw[i, 2])),
                linear_velocity_body_m_s=_triple(v_B[i]),
                angular_velocity_body_rad_s=_triple(motion.omega_B[i]),
                frame_id=WORLD_FRAME,
                child_frame_id=BASE_FRAME,
            )
            put(stamp, "/ground_truth/odom", _odometry_writer(writer, sample))

    def _gnss(self, gnss: GnssModel, track: MotionTrack, t0: int, t1: int, writer: BagWriter, put: Put) -> None:
        times = gnss.sample_times_ns(t0, t1)
        if times.size == 0:
            return
        motion = track.sample(times, with_alpha=False)
        antenna_W = motion.p_W + np.einsum("nij,j->ni", motion.R_W_B, np.asarray(gnss.spec.antenna_p_B_m))
        batch = gnss.sample(motion, self.world.sky_visibility(antenna_W), times)
        for i, fix in enumerate(batch.fixes):
            log = fix.stamp_ns + GNSS_LATENCY_NS
            truth = _truth_fix(batch, i)
            ubx = batch.ubx[i]

            def write(fix: GnssFix = fix, truth: GnssFix = truth, ubx: bytes = ubx, log: int = log) -> None:
                writer.write_gnss("/gnss/fix", log, fix, "gnss_link")
                writer.write_bytes("/gnss/ubx", log, ubx)
                writer.write_gnss("/sim/gnss_truth", log, truth, "gnss_link")

            put(log, "/gnss/fix", write)


def _imu_writer(writer: BagWriter, log_ns: int, sample: ImuSample) -> Callable[[], None]:
    return lambda: writer.write_imu("/imu/data", log_ns, sample, "imu_link")


def _odometry_writer(writer: BagWriter, sample: OdometrySample) -> Callable[[], None]:
    return lambda: writer.write_odometry("/ground_truth/odom", sample.stamp_ns, sample)


def _truth_fix(batch: GnssBatch, i: int) -> GnssFix:
    lat, lon, h = (float(v) for v in batch.antenna_lat_lon_h[i])
    zero = (0.0, 0.0, 0.0)
    return GnssFix(int(batch.stamp_ns[i]), lat, lon, h, FixQuality.RTK_FIXED, 0, (zero, zero, zero), 0.0, 0.0)


def _triple(v: np.ndarray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])
