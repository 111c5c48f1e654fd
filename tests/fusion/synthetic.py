"""A synthetic LiDAR-inertial run for the back end: the simulator's truth, its IMU model, and measurements
made from the truth (noisy relative-pose "LiDAR" factors, RTK or corrupted GNSS fixes).

The motion is a closed-loop simulator run in 30 cm / 2 s waves (the boat surges and sways along a square,
holding its heading) with a yaw profile laid over it: straight, a 90 degree turn left, straight, a 60 degree
turn right. MotionTrack derives velocity from the body speeds rotated by the yaw, and attitude from the
integrated rates, so changing the yaw column and its rate together keeps the truth self-consistent.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation

from pierlio.core.geodesy import Datum, enu_to_geodetic
from pierlio.drivers.t200 import T200Model
from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.fusion.gnss import Decision
from pierlio.fusion.params import DatumConfig, FusionParams, GnssParams
from pierlio.fusion.preintegration import ImuPreintegrator, Preintegrated
from pierlio.fusion.smoother import Smoother
from pierlio.sim import dynamics as dyn
from pierlio.sim.boat_config import load_boat_config
from pierlio.sim.scenario import WaveSpec, builtin_scenario
from pierlio.sim.scenario_run import run_scenario
from pierlio.sim.sensors.imu import ImuBatch, ImuModel, ImuSpec
from pierlio.sim.sensors.mount import Mount
from pierlio.sim.track import MotionTrack

FloatArray = npt.NDArray[np.float64]
DATUM = Datum(35.1, 129.04, 30.0)  # the simulator's world W is ENU here
P_B_ANTENNA = np.array([-0.2, 0.0, 0.8])
IMU_MOUNT = Mount(translation_m=(0.1, -0.05, 0.2), rpy_deg=(180.0, 0.0, 90.0))  # upside down and turned
KEYFRAME_PERIOD_NS = 100_000_000
GNSS_PERIOD_NS = 200_000_000
PHYSICS_RATE_HZ = 200.0


def gnss_params(**update: object) -> FusionParams:
    """Default parameters with the datum configured (so ENU is the simulator's W)."""
    datum = DatumConfig(lat_deg=DATUM.lat_deg, lon_deg=DATUM.lon_deg, h_m=DATUM.h_m)
    return FusionParams(gnss=GnssParams(datum=datum).model_copy(update=update))


def _smoothstep(t: FloatArray, t0: float, t1: float) -> tuple[FloatArray, FloatArray]:
    """0 -> 1 over [t0, t1] with zero slope at both ends, and its derivative."""
    u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return u * u * (3 - 2 * u), np.where((u > 0) & (u < 1), 6 * u * (1 - u) / (t1 - t0), 0.0)


@cache
def wave_track(duration_s: float, seed: int) -> MotionTrack:
    waves = WaveSpec(height_m=0.3, period_s=2.0, heading_deg=-60.0)
    scenario = builtin_scenario("open-sea-square").model_copy(
        update={"duration_s": duration_s, "waves": waves, "seed": seed}
    )
    run = run_scenario(scenario, load_boat_config(), T200Model.default())
    assert run.trajectory.states is not None
    states = run.trajectory.states.copy()
    t = np.arange(states.shape[0]) / PHYSICS_RATE_HZ
    left, d_left = _smoothstep(t, 0.25 * duration_s, 0.45 * duration_s)
    right, d_right = _smoothstep(t, 0.6 * duration_s, 0.8 * duration_s)
    states[:, dyn.PSI] += math.radians(90.0) * left - math.radians(60.0) * right
    states[:, dyn.R] += math.radians(90.0) * d_left - math.radians(60.0) * d_right
    return MotionTrack(states, PHYSICS_RATE_HZ, scenario.start_ns)


@dataclass
class Run:
    """The truth in the estimator's frame L (origin at the first keyframe, its heading, gravity aligned)."""

    track: MotionTrack
    imu: ImuBatch
    imu_spec: ImuSpec
    keyframe_ns: npt.NDArray[np.int64]
    T_W_L: FloatArray
    seed: int
    lidar_sigma_rot_rad: float = 5e-4
    lidar_sigma_pos_m: float = 5e-3

    def T_W_B(self, t_ns: int) -> FloatArray:
        m = self.track.sample(np.array([t_ns], dtype=np.int64), with_alpha=False)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = m.R_W_B[0], m.p_W[0]
        return T

    def T_L_B(self, t_ns: int) -> FloatArray:
        return np.asarray(np.linalg.inv(self.T_W_L) @ self.T_W_B(t_ns), dtype=np.float64)

    def v_L(self, t_ns: int) -> FloatArray:
        m = self.track.sample(np.array([t_ns], dtype=np.int64), with_alpha=False)
        return np.asarray(self.T_W_L[:3, :3].T @ m.v_W[0], dtype=np.float64)

    def true_bias(self, t_ns: int) -> tuple[FloatArray, FloatArray]:
        """(accel, gyro) total bias of the simulated IMU at t."""
        i = int(np.searchsorted(self.imu.stamp_ns, t_ns))
        return self.imu.accel_bias_m_s2[i], self.imu.gyro_bias_rad_s[i]

    def lidar_between(self, k: int) -> tuple[int, FloatArray, FloatArray]:
        """Keyframe k-1 -> k from the truth, perturbed on the right by the factor's own covariance (the same
        draw for the same k, so runs with and without other sensors see the same LiDAR)."""
        T_rel = np.linalg.inv(self.T_L_B(int(self.keyframe_ns[k - 1]))) @ self.T_L_B(int(self.keyframe_ns[k]))
        sigmas = np.array([self.lidar_sigma_rot_rad] * 3 + [self.lidar_sigma_pos_m] * 3)
        xi = np.random.default_rng((self.seed, k)).standard_normal(6) * sigmas
        return k - 1, T_rel @ exp_se3(xi), np.diag(sigmas**2)

    def lidar_chain(self) -> list[FloatArray]:
        """The LiDAR factors alone, composed from the true first pose."""
        T = self.T_L_B(int(self.keyframe_ns[0]))
        poses = [T]
        for k in range(1, len(self.keyframe_ns)):
            T = T @ self.lidar_between(k)[1]
            poses.append(T)
        return poses

    def fix(self, t_ns: int, sigma_h_m: float = 0.01, sigma_v_m: float = 0.02, offset_ENU_m: FloatArray | None = None,
            quality: FixQuality = FixQuality.RTK_FIXED, claimed_h_m: float | None = None) -> GnssFix:  # fmt: skip
        """A fix of the antenna with white noise of the given sigmas, optionally off by ``offset_ENU_m`` and
        claiming ``claimed_h_m`` (on each horizontal axis, vertical twice that) instead of its true sigma."""
        T = self.T_W_B(t_ns)
        p = T[:3, :3] @ P_B_ANTENNA + T[:3, 3]
        rng = np.random.default_rng((self.seed, t_ns % 1_000_000_007))
        p = p + rng.standard_normal(3) * [sigma_h_m, sigma_h_m, sigma_v_m]
        if offset_ENU_m is not None:
            p = p + offset_ENU_m
        lat, lon, h = enu_to_geodetic(p, DATUM)
        ch = claimed_h_m if claimed_h_m is not None else sigma_h_m
        cv = claimed_h_m * 2 if claimed_h_m is not None else sigma_v_m
        cov = ((ch * ch, 0.0, 0.0), (0.0, ch * ch, 0.0), (0.0, 0.0, cv * cv))
        return GnssFix(t_ns, float(lat), float(lon), float(h), quality, 20, cov, ch, cv)

    def fix_times(self, k: int) -> list[int]:
        """The 5 Hz GNSS epochs from keyframe k's time until the next keyframe's (they attach to k)."""
        t0 = int(self.keyframe_ns[k])
        first = -(-t0 // GNSS_PERIOD_NS) * GNSS_PERIOD_NS
        return [t for t in range(first, t0 + KEYFRAME_PERIOD_NS, GNSS_PERIOD_NS) if t < self.track.end_ns]

    def seconds(self, t_ns: int) -> float:
        return (t_ns - self.track.start_ns) / 1e9


def exp_se3(xi: FloatArray) -> FloatArray:
    """A small (rot, trans) perturbation as a 4x4 (first order in the translation: the sigmas are small)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(xi[:3]).as_matrix()
    T[:3, 3] = xi[3:]
    return T


def make_run(duration_s: float = 40.0, seed: int = 7, imu_mount: Mount = IMU_MOUNT) -> Run:
    track = wave_track(duration_s, seed)
    spec = ImuSpec(mount=imu_mount, output_orientation=False)
    model = ImuModel(spec, np.random.default_rng(seed))
    batch = model.sample(track.sample(model.sample_times_ns(track.start_ns, track.end_ns)))
    # Keyframes at 10 Hz, off the IMU's grid on purpose (preintegration interpolates at the ends).
    first = track.start_ns + 500_000_000 + 1_234_567
    keyframe_ns = np.arange(first, track.end_ns - 200_000_000, KEYFRAME_PERIOD_NS, dtype=np.int64)
    R0 = track.sample(keyframe_ns[:1], with_alpha=False)
    T_W_L = np.eye(4)
    T_W_L[:3, :3] = Rotation.from_euler("z", math.atan2(R0.R_W_B[0][1, 0], R0.R_W_B[0][0, 0])).as_matrix()
    T_W_L[:3, 3] = R0.p_W[0]
    return Run(track, batch, spec, keyframe_ns, T_W_L, seed)


FixSource = Callable[[Run, int], list[GnssFix]]  # the fixes to attach to keyframe k (already optimized)


def rtk(run: Run, k: int) -> list[GnssFix]:
    return [run.fix(t) for t in run.fix_times(k)]


@dataclass
class Result:
    smoother: Smoother
    intervals: list[Preintegrated]
    decisions: list[tuple[GnssFix, Decision]]
    update_s: list[float]

    def position_error_L_m(self, run: Run) -> FloatArray:
        """Per keyframe, |p_L estimated - p_L true|."""
        sm = self.smoother
        err = [sm.state(k).T_L_B[:3, 3] - run.T_L_B(int(run.keyframe_ns[k]))[:3, 3] for k in sm.keyframes()]
        return np.asarray(np.linalg.norm(np.array(err), axis=1), dtype=np.float64)

    def position_error_ENU_m(self, run: Run) -> FloatArray:
        T_ENU_L = self.smoother.T_ENU_L()
        assert T_ENU_L is not None
        sm = self.smoother
        return np.array(
            [np.linalg.norm((T_ENU_L @ sm.state(k).T_L_B)[:3, 3] - run.T_W_B(int(run.keyframe_ns[k]))[:3, 3])
             for k in sm.keyframes()]
        )  # fmt: skip


def estimate(run: Run, params: FusionParams | None = None, fixes: FixSource | None = None,
             imu_keep: npt.NDArray[np.bool_] | None = None) -> Result:  # fmt: skip
    """The back end over the whole run, as the estimator drives it: per keyframe, preintegrate from the
    previous keyframe with its latest bias, add the keyframe with its LiDAR factor, update, then attach the
    GNSS fixes that arrive before the next keyframe."""
    params = params if params is not None else FusionParams()
    pre = ImuPreintegrator(params.imu, run.imu_spec.T_B_I)
    sm = Smoother(params, P_B_ANTENNA)
    kf = run.keyframe_ns
    sm.initialize(0, int(kf[0]), run.T_L_B(int(kf[0])), run.v_L(int(kf[0])))
    sm.update()
    t_imu, gyro, accel = run.imu.stamp_ns, run.imu.gyro_rad_s, run.imu.accel_m_s2
    if imu_keep is not None:
        t_imu, gyro, accel = t_imu[imu_keep], gyro[imu_keep], accel[imu_keep]
    result = Result(sm, [], [], [])
    for k in range(1, len(kf)):
        t0, t1 = int(kf[k - 1]), int(kf[k])
        lo, hi = np.searchsorted(t_imu, [t0, t1])
        window = slice(max(int(lo) - 1, 0), int(hi) + 1)
        p = pre.preintegrate(t_imu[window], gyro[window], accel[window], t0, t1, sm.state(k - 1).bias)
        result.intervals.append(p)
        sm.add_keyframe(k, t1, p, lidar_between=run.lidar_between(k))
        start = time.perf_counter()
        sm.update()
        result.update_s.append(time.perf_counter() - start)
        for f in fixes(run, k) if fixes is not None else []:
            result.decisions.append((f, sm.add_gnss(k, f)))
    return result
