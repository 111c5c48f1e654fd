"""SLAM in the loop: the controller steers on the estimator's pose while the simulator keeps the truth.

The scenario is flown one control period at a time. The dynamics run with the controller's last command;
every sensor then samples a sliding window of the truth (a MotionTrack over the last second of states) for
the span it has not yet covered, and its measurements reach the estimator in log-time order. Sensing stays
``sensor_lag_ns`` behind the newest state, so the spline is never queried at its free end, and everything
a sensor says reaches the controller that much later (20 ms by default, standing in for processing time).

Until the estimator has initialized (about 2 s of LiDAR odometry) the thrusters are held at zero. The
autonomous run begins at the first estimate: its pose defines the start frame S (eqs. 9-11), and the mission
is flown in S. The score is fair to the estimator and owes it nothing: the square is placed in the world at
the TRUE pose of that same instant, and the cross-track error is the true trajectory's distance to it.
Between scans the controller sees the latest optimized state carried forward by the IMU samples since.
"""

from __future__ import annotations

import heapq
import itertools
import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pierlio.benchmarks.ate import ate
from pierlio.benchmarks.metrics import corner_miss, distance_to_polyline, rms
from pierlio.core.errors import SimError
from pierlio.drivers.t200 import T200Model
from pierlio.drivers.types import GnssFix, ImuSample, OdometrySample, PointCloud
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.estimator import Estimator
from pierlio.lio.estimator_types import Extrinsics
from pierlio.nav.controller import Controller, Switches
from pierlio.nav.mission import Mission
from pierlio.nav.start_frame import StartFrame
from pierlio.recordings.writer import BagWriter, StorageFormat
from pierlio.sim import dynamics as dyn
from pierlio.sim.boat import make_allocator, make_model
from pierlio.sim.boat_config import BoatConfig
from pierlio.sim.clearance import contact_error, first_contact, footprint_rim_B
from pierlio.sim.motion import FloatArray, rotation_zyx
from pierlio.sim.scenario import Scenario
from pierlio.sim.scenario_run import wave_field
from pierlio.sim.sensors.gnss import GnssModel
from pierlio.sim.sensors.imu import ImuModel, to_samples
from pierlio.sim.sensors.lidar import Vlp16Sim
from pierlio.sim.sensors.lidar_stream import LidarStream
from pierlio.sim.sensors.suite import BASE_FRAME, GNSS_LATENCY_NS, IMU_LATENCY_NS, WORLD_FRAME
from pierlio.sim.track import MotionTrack
from pierlio.sim.world import World
from pierlio.sim.worlds import build_world

PHYSICS_RATE_HZ = 200.0
_DONE_HOLD_NS = 2_000_000_000  # as on truth: the run ends 2 s after the last waypoint


@dataclass(frozen=True)
class SlamLoopSettings:
    """How the loop is closed; the defaults are what the benchmark reports."""

    sensor_lag_ns: int = 20_000_000
    window_s: float = 1.0  # of states behind each sensing span (the spline's reach is a few steps)
    propagate: bool = True  # between scans: the optimized state carried by the IMU (False: as optimized)
    # A deliberate error added to the estimate in S (an experiment: the true path must move by its opposite).
    estimate_offset_S_m: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class SlamLoopResult:
    """The metrics (``as_dict``: results.json) and, per control step of the autonomous run, the arrays."""

    scenario: str
    completed: bool
    duration_s: float
    autonomous_s: float
    start_defined_s: float  # when the first estimate arrived and defined S
    cross_track_rms_m: float
    cross_track_max_m: float
    corner_miss_max_m: float
    roll_rate_rms_rad_s: float
    pitch_rate_rms_rad_s: float
    nav_error_rms_m: float  # the estimate the controller used, against the truth at its stamp, in S
    nav_error_max_m: float
    ate_rmse_m: float
    ate_alignment: str
    scans: int
    recoveries: int
    lidar_rejected: int
    wall_s: dict[str, float]
    time_ns: np.ndarray = field(repr=False)  # (n,) control instants
    truth_S: np.ndarray = field(repr=False)  # (n, 3) the true pose in S placed by the truth
    estimate_S: np.ndarray = field(repr=False)  # (n, 3) what the controller was told
    estimate_truth_S: np.ndarray = field(repr=False)  # (n, 3) the truth at each estimate's own stamp

    @property
    def realtime_factor(self) -> float:
        total = sum(self.wall_s.values())
        return self.duration_s / total if total > 0 else float("inf")

    def as_dict(self) -> dict[str, object]:
        data = {k: v for k, v in asdict(self).items() if not isinstance(v, np.ndarray)}
        data["realtime_factor"] = self.realtime_factor
        return data


class _Feed:
    """Measurements waiting for their log time (plus the lag), then handed to the estimator and the bag."""

    def __init__(self, estimator: Estimator, writer: BagWriter | None) -> None:
        self.estimator, self.writer = estimator, writer
        self._heap: list[tuple[int, int, Callable[[], None]]] = []
        self._seq = itertools.count()
        self.gyro_I: tuple[float, float, float] | None = None  # the newest IMU rate the controller may read

    def put(self, log_ns: int, deliver: Callable[[], None]) -> None:
        heapq.heappush(self._heap, (log_ns, next(self._seq), deliver))

    def release(self, until_ns: int | None) -> None:
        while self._heap and (until_ns is None or self._heap[0][0] <= until_ns):
            heapq.heappop(self._heap)[2]()

    def measurement(self, log_ns: int, record: ImuSample | PointCloud | GnssFix) -> None:
        self.put(log_ns, lambda: self._deliver(log_ns, record))

    def _deliver(self, log_ns: int, record: ImuSample | PointCloud | GnssFix) -> None:
        w = self.writer
        if isinstance(record, ImuSample):
            self.estimator.add_imu(record)
            self.gyro_I = record.angular_velocity_rad_s
            if w is not None:
                w.write_imu("/imu/data", log_ns, record, "imu_link")
        elif isinstance(record, PointCloud):
            self.estimator.add_scan(record)
            if w is not None:
                w.write_points("/velodyne_points", log_ns, record, "velodyne")
        else:
            self.estimator.add_gnss(record)
            if w is not None:
                w.write_gnss("/gnss/fix", log_ns, record, "gnss_link")


class _Sensors:
    """Every sensor of the scenario, sampling consecutive spans of the truth (same seeds as ``record``)."""

    def __init__(self, scenario: Scenario, world: World, feed: _Feed) -> None:
        lidar_rng, suite_rng = np.random.default_rng(scenario.seed).spawn(2)
        imu_rng, gnss_rng = suite_rng.spawn(2)
        self.world, self.feed = world, feed
        self.lidar = Vlp16Sim(scenario.lidar, world, wave_field(scenario), lidar_rng, scenario.start_ns)
        self.stream = LidarStream()
        self.imu = ImuModel(scenario.imu, imu_rng)
        self.gnss = GnssModel(scenario.gnss, gnss_rng) if scenario.gnss_enabled else None
        self.truth_period_ns = round(1e9 / scenario.truth_rate_hz)

    def sense(self, track: MotionTrack, t0: int, t1: int) -> None:
        writer = self.feed.writer
        messages, sweeps = self.stream.push(self.lidar.packets(track, t0, t1))
        for sweep in sweeps:
            self.feed.measurement(sweep.log_ns, sweep.cloud)
        times = self.imu.sample_times_ns(t0, t1)
        if times.size:
            for sample in to_samples(self.imu.sample(track.sample(times))):
                self.feed.measurement(sample.stamp_ns + IMU_LATENCY_NS, sample)
        if self.gnss is not None:
            self._gnss(self.gnss, track, t0, t1)
        if writer is None:
            return
        for m in messages:
            self.feed.put(m.stamp_ns, partial(writer.write_packets, "/velodyne_packets", m.stamp_ns, m.stamp_ns,
                                              m.raw, m.packet_stamps_ns, "velodyne"))  # fmt: skip
        first = -(-t0 // self.truth_period_ns) * self.truth_period_ns
        stamps = np.arange(first, t1, self.truth_period_ns, dtype=np.int64)
        if stamps.size:
            motion = track.sample(stamps, with_alpha=False)
            for i, stamp in enumerate(stamps.tolist()):
                odom = _odometry(stamp, motion.R_W_B[i], motion.p_W[i], motion.v_W[i], motion.omega_B[i],
                                 WORLD_FRAME)  # fmt: skip
                self.feed.put(stamp, partial(writer.write_odometry, "/ground_truth/odom", stamp, odom))

    def _gnss(self, gnss: GnssModel, track: MotionTrack, t0: int, t1: int) -> None:
        times = gnss.sample_times_ns(t0, t1)
        if times.size == 0:
            return
        motion = track.sample(times, with_alpha=False)
        antenna_W = motion.p_W + np.einsum("nij,j->ni", motion.R_W_B, np.asarray(gnss.spec.antenna_p_B_m))
        for fix in gnss.sample(motion, self.world.sky_visibility(antenna_W), times).fixes:
            self.feed.measurement(fix.stamp_ns + GNSS_LATENCY_NS, fix)


class _Pilot:
    """The controller on the estimator's pose: S from the first estimate, zero thrust until then."""

    def __init__(self, controller: Controller, estimator: Estimator, feed: _Feed, settings: SlamLoopSettings,
                 control_rate_hz: float, writer: BagWriter | None) -> None:  # fmt: skip
        self.controller, self.estimator, self.feed, self.settings = controller, estimator, feed, settings
        self.dt_s = 1.0 / control_rate_hz
        self.writer = writer
        self.R_B_imu = estimator.ex.T_B_imu[:3, :3]
        self.start: StartFrame | None = None
        self.start_true: StartFrame | None = None  # S placed in the world by the truth, for the score
        self.start_ns = 0
        self.done_ns: int | None = None
        # Per control step of the autonomous run: (stamp, true state, estimate in S, truth at its stamp in W).
        self.log: list[tuple[int, list[float], FloatArray, FloatArray]] = []

    def command(self, stamp_ns: int, states: list[list[float]], t0_ns: int, h_ns: int) -> FloatArray:
        """Four thruster forces; ``states`` are the truth on a grid of ``h_ns`` from ``t0_ns`` (for the log)."""
        latest = self.estimator.latest_pose(self.settings.propagate)
        if latest is None or self.feed.gyro_I is None:
            return np.zeros(4)
        t_est, T_L_B, v_L = latest
        pose_L = np.array([T_L_B[0, 3], T_L_B[1, 3], math.atan2(T_L_B[1, 0], T_L_B[0, 0])])
        true_at_est = _true_pose(states, (t_est - t0_ns) / h_ns)
        if self.start is None:
            self.start, self.start_true = StartFrame.at_pose(pose_L), StartFrame.at_pose(true_at_est)
            self.start_ns = stamp_ns
        pose_S = self.start.to_start(pose_L)
        pose_S[:2] += self.settings.estimate_offset_S_m
        vel_S = self.start.velocity_to_start(v_L[:2])
        omega_B = self.R_B_imu @ np.asarray(self.feed.gyro_I)  # sway suppression reads the raw gyro, as on the boat
        out = self.controller.step(stamp_ns, pose_S, vel_S, omega_B, self.dt_s)
        self.log.append((stamp_ns, states[-1], pose_S, true_at_est))
        if self.writer is not None:
            odom = _odometry(t_est, T_L_B[:3, :3], T_L_B[:3, 3], v_L, omega_B, "map")  # stamped when it held
            self.feed.put(stamp_ns, partial(self.writer.write_odometry, "/slam/odom", stamp_ns, odom))
        if out.done and self.done_ns is None:
            self.done_ns = stamp_ns
        return out.forces_n


def run_slam_in_loop(
    scenario: Scenario,
    config: BoatConfig,
    t200: T200Model,
    estimator_config: EstimatorConfig,
    out: Path | None = None,
    settings: SlamLoopSettings = SlamLoopSettings(),
    progress: Callable[[float, float], None] | None = None,
    storage: StorageFormat = "mcap",
) -> SlamLoopResult:
    """Fly ``scenario`` on the estimator's pose; with ``out`` write the bag too (truth and estimate);
    ``progress`` sees (simulated seconds, share of the mission's segments done)."""
    if out is None:
        return _Flight(scenario, config, t200, estimator_config, None, settings).fly(progress)
    with BagWriter(out, storage) as writer:
        writer.set_metadata("pierlio.scenario", scenario.model_dump_json())
        return _Flight(scenario, config, t200, estimator_config, writer, settings).fly(progress)


class _Flight:
    """The boat, its sensors, the estimator and the pilot, advanced one control period at a time."""

    def __init__(self, scenario: Scenario, config: BoatConfig, t200: T200Model, estimator_config: EstimatorConfig,
                 writer: BagWriter | None, settings: SlamLoopSettings) -> None:  # fmt: skip
        self.scenario, self.config, self.t200, self.writer, self.settings = scenario, config, t200, writer, settings
        ex = Extrinsics(scenario.lidar.mount.matrix(), scenario.imu.T_B_I, np.asarray(scenario.gnss.antenna_p_B_m),
                        "scenario")  # fmt: skip
        use_gnss = estimator_config.use_gnss and scenario.gnss_enabled
        self.estimator = Estimator(estimator_config.model_copy(update={"use_gnss": use_gnss}), ex)
        self.feed = _Feed(self.estimator, writer)
        self.world, self.rim_B = build_world(scenario), footprint_rim_B(config.hull)
        self.sensors = _Sensors(scenario, self.world, self.feed)
        gains = config.controller
        self.mission = Mission(name=scenario.name, waypoints_m=list(scenario.mission_S_m))
        switches = Switches(sway_suppression=scenario.sway_suppression, path_following=scenario.path_following)
        allocator = make_allocator(config.thrusters, t200, gains.use_null_space)
        self.controller = Controller(gains, allocator, self.mission, switches)
        self.pilot = _Pilot(self.controller, self.estimator, self.feed, settings, gains.control_rate_hz, writer)
        current = dyn.Current(scenario.current.speed_m_s, math.radians(scenario.current.heading_deg))
        self.model = make_model(config.hull, config.hydro, config.seakeeping, config.thrusters, wave_field(scenario),
                                current)  # fmt: skip
        self.h_ns = round(1e9 / PHYSICS_RATE_HZ)
        self.sub = round(PHYSICS_RATE_HZ / gains.control_rate_hz)
        self.t0_ns = scenario.start_ns
        start = scenario.start
        self.states: list[list[float]] = [dyn.initial_state(start.x_m, start.y_m, scenario.start_yaw_rad)]
        self.sensed_ns = self.t0_ns
        self.wall = {"dynamics": 0.0, "sensors": 0.0, "estimator": 0.0, "control": 0.0}
        if writer is not None:
            _write_static(writer, scenario, ex)

    def fly(self, progress: Callable[[float, float], None] | None) -> SlamLoopResult:
        fixed = self.scenario.duration_s is not None
        n_ctrl = int((self.scenario.duration_s or self.scenario.timeout_s) * self.config.controller.control_rate_hz)
        segments = max(len(self.mission.points()) - 1, 1)
        for i in range(n_ctrl):
            now_ns = self.t0_ns + i * self.sub * self.h_ns
            forces = self._control(now_ns)
            done_ns = self.pilot.done_ns
            if not fixed and done_ns is not None and now_ns - done_ns > _DONE_HOLD_NS:
                break
            self._integrate(forces)
            if progress is not None and i % 50 == 0:
                progress((now_ns - self.t0_ns) / 1e9, self.controller.state.segment / segments)
        self.feed.release(None)
        self.estimator.finish()
        result = _score(self.scenario, self.pilot, self.mission, self.estimator, np.asarray(self.states), self.h_ns,
                        self.wall)  # fmt: skip
        if self.writer is not None:
            end_ns = self.t0_ns + (len(self.states) - 1) * self.h_ns
            self.writer.write_string("/sim/slam_loop", end_ns, json.dumps(result.as_dict()))
        return result

    def _control(self, now_ns: int) -> FloatArray:
        """Sense what the truth allows, deliver what has arrived, and ask the pilot."""
        frontier_ns = now_ns - self.settings.sensor_lag_ns
        tic = time.perf_counter()
        if len(self.states) >= 4 and frontier_ns > self.sensed_ns:
            j0 = max(0, len(self.states) - max(4, round(self.settings.window_s * PHYSICS_RATE_HZ)))
            track = MotionTrack(np.asarray(self.states[j0:]), PHYSICS_RATE_HZ, self.t0_ns + j0 * self.h_ns)
            self.sensors.sense(track, self.sensed_ns, frontier_ns)
            self.sensed_ns = frontier_ns
        toc = time.perf_counter()
        self.feed.release(frontier_ns)
        tac = time.perf_counter()
        forces = self.pilot.command(now_ns, self.states, self.t0_ns, self.h_ns)
        self.wall["sensors"] += toc - tic
        self.wall["estimator"] += tac - toc
        self.wall["control"] += time.perf_counter() - tac
        return forces

    def _integrate(self, forces: FloatArray) -> None:
        # The ESCs only know PWM: a force becomes the pulse width that gives it, then the force that gives.
        tic = time.perf_counter()
        volts = self.config.thrusters.voltage_v
        cmd = self.t200.thrust_n(self.t200.pwm_us(forces, volts), volts).tolist()
        h = 1.0 / PHYSICS_RATE_HZ
        state = self.states[-1]
        for _ in range(self.sub):
            state = self.model.step((len(self.states) - 1) * h, state, cmd, h)
            self.states.append(state)
        if not all(math.isfinite(v) for v in state):
            raise SimError(f"the simulation diverged at t = {len(self.states) * h:.2f} s (check the boat's parameters)")
        # No contact forces here either: a boat steered onto the quay would fly on inside it (sim/clearance.py).
        pose = np.array([state[dyn.X], state[dyn.Y], state[dyn.PSI]])
        contact = first_contact(self.world, pose, self.rim_B)
        if contact is not None:
            raise contact_error(contact[1], (len(self.states) - 1) * h, float(pose[0]), float(pose[1]))
        self.wall["dynamics"] += time.perf_counter() - tic


def _score(scenario: Scenario, pilot: _Pilot, mission: Mission, estimator: Estimator, states: FloatArray,
           h_ns: int, wall: dict[str, float]) -> SlamLoopResult:  # fmt: skip
    if pilot.start_true is None or not pilot.log:
        raise SimError(f"{scenario.name}: the estimator never initialized, so the autonomous run never began")
    stamps_ns = np.array([row[0] for row in pilot.log], dtype=np.int64)
    true = np.array([row[1] for row in pilot.log])
    truth_S = _to_start(pilot.start_true, true[:, [dyn.X, dyn.Y, dyn.PSI]])
    estimate_S = np.array([row[2] for row in pilot.log])
    estimate_truth_S = _to_start(pilot.start_true, np.array([row[3] for row in pilot.log]))
    pts = mission.points()
    xtrack = distance_to_polyline(truth_S[:, :2], pts)
    offset = np.asarray(pilot.settings.estimate_offset_S_m)
    nav_error = np.hypot(*(estimate_S[:, :2] - offset - estimate_truth_S[:, :2]).T)
    rates = np.array([dyn.body_rates(row[1]) for row in pilot.log])
    stamps, T_est = estimator.trajectory()
    truth_t = scenario.start_ns + np.arange(states.shape[0], dtype=np.int64) * h_ns
    T_true = np.tile(np.eye(4), (states.shape[0], 1, 1))
    T_true[:, :3, :3] = rotation_zyx(states[:, dyn.PHI], states[:, dyn.THETA], states[:, dyn.PSI])
    T_true[:, :3, 3] = states[:, [dyn.X, dyn.Y, dyn.Z]]
    error = ate(stamps, T_est, truth_t, T_true, "first-pose")
    st = estimator.stats
    return SlamLoopResult(
        scenario=scenario.name, completed=pilot.controller.done, duration_s=(states.shape[0] - 1) * h_ns / 1e9,
        autonomous_s=float(stamps_ns[-1] - stamps_ns[0]) / 1e9,
        start_defined_s=(pilot.start_ns - scenario.start_ns) / 1e9,
        cross_track_rms_m=rms(xtrack), cross_track_max_m=float(xtrack.max()),
        corner_miss_max_m=float(corner_miss(truth_S[:, :2], pts[1:]).max()),
        roll_rate_rms_rad_s=rms(rates[:, 0]), pitch_rate_rms_rad_s=rms(rates[:, 1]),
        nav_error_rms_m=rms(nav_error), nav_error_max_m=float(nav_error.max()),
        ate_rmse_m=error.rmse_m, ate_alignment=error.alignment, scans=st.scans, recoveries=st.recoveries,
        lidar_rejected=st.lidar_rejected, wall_s={k: round(v, 3) for k, v in wall.items()},
        time_ns=stamps_ns, truth_S=truth_S, estimate_S=estimate_S,
        estimate_truth_S=estimate_truth_S,
    )  # fmt: skip


def _true_pose(states: list[list[float]], index: float) -> FloatArray:
    """[x, y, yaw] of the truth at a fractional physics step (linear between the two neighbours)."""
    k = min(max(math.floor(index), 0), len(states) - 2)
    w = min(max(index - k, 0.0), 1.0)
    a, b = np.asarray(states[k])[[dyn.X, dyn.Y, dyn.PSI]], np.asarray(states[k + 1])[[dyn.X, dyn.Y, dyn.PSI]]
    return np.asarray(a + w * (b - a), dtype=np.float64)


def _to_start(start: StartFrame, poses_W: FloatArray) -> FloatArray:
    """Rows [x, y, yaw] in the world -> in S (eq. 10, vectorized)."""
    c, s = math.cos(start.theta_L_S), math.sin(start.theta_L_S)
    d = poses_W[:, :2] - start.p_L_S
    yaw = np.mod(poses_W[:, 2] - start.theta_L_S + math.pi, 2 * math.pi) - math.pi
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], yaw])


def _odometry(t_ns: int, R: FloatArray, p: FloatArray, v: FloatArray, w_B: FloatArray, frame: str) -> OdometrySample:
    x, y, z, w = (float(q) for q in Rotation.from_matrix(R).as_quat())
    return OdometrySample(t_ns, _triple(p), (w, x, y, z), _triple(R.T @ v), _triple(w_B), frame, BASE_FRAME)


def _triple(v: FloatArray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def _write_static(writer: BagWriter, scenario: Scenario, ex: Extrinsics) -> None:
    antenna = np.eye(4)
    antenna[:3, 3] = ex.p_B_antenna
    mounts = [("velodyne", ex.T_B_lidar), ("imu_link", ex.T_B_imu)]
    mounts += [("gnss_link", antenna)] if scenario.gnss_enabled else []
    writer.write_tf_static(scenario.start_ns, [(BASE_FRAME, child, T) for child, T in mounts])
    writer.write_string("/sim/scenario", scenario.start_ns, scenario.model_dump_json())
