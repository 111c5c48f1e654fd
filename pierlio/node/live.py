"""The live node: inputs -> one queue -> the estimator's thread -> outputs, mission and thrusters.

Three kinds of thread, so that no input waits on a scan registration: the backend's spinner runs the
subscriptions (they convert and enqueue), the timers (diagnostics, the safety guard) and the mission/e-stop
topics; driver threads (drivers_in.py) enqueue the same measurements; one estimator thread drains the queue
in arrival order and publishes the scan-rate products. The IMU-rate odometry does not wait for it: the
thread that received an IMU sample carries the latest optimized state through it at once (fast_odometry.py),
publishes /odometry/imu and odom -> base_link, and steps the mission's controller on that pose. The
estimator hands over each new optimized state after a scan. The node talks to ROS only through
``pierlio.ros.interface.Backend``: rclpy or the DDS backend, it cannot tell which.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pierlio.core.errors import PierlioError
from pierlio.core.model import load_model
from pierlio.drivers.types import GnssFix, ImuSample, PointCloud
from pierlio.lio import kernels
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.estimator import Estimator
from pierlio.lio.estimator_types import Extrinsics
from pierlio.node.diagnostics import (
    EstimatorSnapshot,
    diagnostic_array,
    estimator_status,
    gnss_status,
    input_status,
    thrust_status,
)
from pierlio.node.drivers_in import DriverInputs
from pierlio.node.fast_odometry import FastOdometry, Propagated, optimized_state
from pierlio.node.health import Health
from pierlio.node.inputs import Measurement, RosInputs
from pierlio.node.mission import MissionRunner
from pierlio.node.outputs import PoseOutputs
from pierlio.node.params import NodeParams, xyz_rpy_matrix
from pierlio.node.thrust_out import ThrustOutput
from pierlio.recordings.tf import StampedTransform
from pierlio.ros.interface import DEFAULT_QOS, Backend

EstimatorFactory = Callable[[EstimatorConfig, Extrinsics], Estimator]
_GUARD_HZ = 20.0
_IDLE_WAIT_S = 0.05
EMPTY, BOOL = "std_msgs/msg/Empty", "std_msgs/msg/Bool"
LIVE_IMU_HISTORY_S = 60.0


def load_estimator_config(params: NodeParams) -> EstimatorConfig:
    from pathlib import Path

    cfg = load_model(EstimatorConfig, Path(params.estimator_config)) if params.estimator_config else EstimatorConfig()
    # A node runs for hours: keep a minute of IMU history unless the configuration says otherwise.
    history = cfg.imu_history_s if cfg.imu_history_s is not None else LIVE_IMU_HISTORY_S
    return cfg.model_copy(update={"use_gnss": params.use_gnss and cfg.use_gnss, "imu_history_s": history})


def extrinsics_from_params(params: NodeParams) -> Extrinsics:
    e = params.extrinsics
    return Extrinsics(xyz_rpy_matrix(e.lidar), xyz_rpy_matrix(e.imu), np.asarray(e.gnss[:3], dtype=np.float64),
                      "parameters")  # fmt: skip


class LiveNode:
    """Build with a backend and parameters, ``start()``, spin the backend, ``close()`` at the end."""

    def __init__(self, backend: Backend, params: NodeParams, estimator_factory: EstimatorFactory = Estimator) -> None:
        self.backend, self.params = backend, params
        self.health = Health()
        self.queue: queue.Queue[tuple[str, Measurement]] = queue.Queue()
        self.config = load_estimator_config(params)
        self._factory = estimator_factory
        self.estimator: Estimator | None = None
        self.fast: FastOdometry | None = None  # set with the estimator (it needs the IMU's mounting)
        self.snapshot = EstimatorSnapshot(waiting_for="extrinsics from /tf_static")
        self._tf: dict[str, np.ndarray] = {}
        self.outputs = PoseOutputs(backend, params)
        self.thrust = ThrustOutput(backend, params, backend.now_ns)
        self.mission = MissionRunner(params.mission, self.thrust, np.eye(3))
        self.inputs: RosInputs | None = None
        self.drivers: DriverInputs | None = None
        if params.input == "ros":
            self.inputs = RosInputs(backend, params, self._enqueue, self.health)
        else:
            self.drivers = DriverInputs(params, self._enqueue, self.health, time.time_ns)
        t = params.topics
        backend.subscription(t.mission_start, EMPTY, DEFAULT_QOS, lambda _m: self.mission.request_start())
        backend.subscription(t.mission_stop, EMPTY, DEFAULT_QOS, lambda _m: self.mission.stop("stop topic"))
        backend.subscription(t.estop, BOOL, DEFAULT_QOS, self._on_estop)
        self._diag_pub = backend.publisher(t.diagnostics, "diagnostic_msgs/msg/DiagnosticArray", DEFAULT_QOS)
        self._running = threading.Event()
        self._worker = threading.Thread(target=self._work, name="estimator", daemon=True)
        self._gyro_I = np.zeros(3)
        self._imu_count = 0
        self._last_pose_mono_ns: int | None = None
        self._scans_seen = 0
        self._records_seen = 0
        self._recoveries_seen = 0
        self._next_path_ns = self._next_map_ns = 0
        self.queue_depth_max = 0
        if not params.extrinsics.from_tf_static:
            self._start_estimator(extrinsics_from_params(params), publish_static=True)
        else:
            # The estimator waits for /tf_static, which comes with the data: start numba now, not then
            # (its first call stalls ~0.6 s, with the sensors already streaming).
            kernels.warm_up()

    # -- lifecycle -------------------------------------------------------------------------------------

    def start(self) -> None:
        self._running.set()
        self._worker.start()
        if self.drivers is not None:
            self.drivers.start()
        self.backend.timer(1.0 / self.params.rates.diagnostics_hz, self.publish_diagnostics)
        self.backend.timer(1.0 / _GUARD_HZ, self.guard)

    def close(self) -> None:
        """Thrusters to neutral first, then stop the threads (idempotent)."""
        self.thrust.close()
        self._running.clear()
        if self._worker.is_alive():
            self._worker.join(5.0)
        if self.drivers is not None:
            self.drivers.stop()

    def emergency_neutral(self, reason: str) -> None:
        """From a signal handler: no waiting on the estimator, only the thrusters."""
        self.mission.stop(reason)
        self.thrust.neutral(reason)

    # -- inputs ----------------------------------------------------------------------------------------

    def _enqueue(self, kind: str, record: Measurement) -> None:
        self.queue.put((kind, record))
        if isinstance(record, ImuSample):
            self._fast_imu(record)

    def _fast_imu(self, sample: ImuSample) -> None:
        """In the thread that received the sample: the pose at it, published, and the controller's step."""
        fast = self.fast
        if fast is None or self.snapshot.failed:
            return
        try:
            pose = fast.on_imu(sample)
            if pose is not None:
                self._imu_rate(pose, np.asarray(sample.angular_velocity_rad_s, dtype=np.float64))
        except Exception as err:  # a bug here must stop the thrusters like an estimator failure would
            self.fast = None  # no pose to steer on from here; the snapshot stays the estimator thread's own
            reason = f"IMU-rate odometry failed: {type(err).__name__}: {err}"
            self.health.fault(reason)
            self.mission.stop(reason)

    def _on_estop(self, msg: Any) -> None:
        if bool(msg.data):
            self.mission.stop("e-stop")
            self.thrust.estop("e-stop topic")

    # -- the estimator's thread ------------------------------------------------------------------------

    def _work(self) -> None:
        while self._running.is_set():
            try:
                kind, record = self.queue.get(timeout=_IDLE_WAIT_S)
            except queue.Empty:
                continue
            self.queue_depth_max = max(self.queue_depth_max, self.queue.qsize() + 1)
            try:
                self._handle(kind, record)
            except Exception as err:  # the estimator broke: say so, thrusters to neutral, keep serving ROS
                self._fail(f"{type(err).__name__}: {err}")

    def _handle(self, kind: str, record: Measurement) -> None:
        if kind == "tf":
            assert isinstance(record, list)
            self._take_tf(record)
            return
        est = self.estimator
        if est is None or self.snapshot.failed:
            self.snapshot.dropped_before_start += 1
            return
        if isinstance(record, ImuSample):
            est.add_imu(record)
            self._gyro_I = np.asarray(record.angular_velocity_rad_s, dtype=np.float64)
            self._after(est)
        elif isinstance(record, PointCloud):
            est.add_scan(record)
            self._after(est)
        elif isinstance(record, GnssFix):
            est.add_gnss(record)

    def _imu_rate(self, pose: Propagated, gyro_I: np.ndarray) -> None:
        self._imu_count += 1
        if self._imu_count % self.params.rates.imu_odometry_every == 0:
            self.outputs.publish_imu_rate(pose.t_ns, pose.T_L_B, pose.v_L, self.mission.R_B_imu @ gyro_I)
        if pose.state_age_ns > self.params.timeouts.pose_s * 1e9:
            return  # carried by the IMU alone too long (the estimator lags): the guard's pose goes stale
        self._last_pose_mono_ns = time.monotonic_ns()
        step = self.mission.step(pose.t_ns, pose.T_L_B, pose.v_L, gyro_I)
        if step is not None:
            self.outputs.publish_pose_start(pose.t_ns, step.pose_S, float(pose.T_L_B[2, 3]))

    def _after(self, est: Estimator) -> None:
        """After a measurement: hand a new optimized state to the IMU-rate path, publish the scan-rate
        products when a scan was processed."""
        if est.stats.scans != self._scans_seen:  # any processed scan may have moved the latest state
            self._scans_seen = est.stats.scans
            state = optimized_state(est)
            if state is not None and self.fast is not None:
                self.fast.rebase(state)
        if len(est.records) == self._records_seen:
            return
        self._records_seen = len(est.records)
        latest = est.latest_pose(propagate=False)
        if latest is not None:
            t_ns, T_L_B, v_L = latest
            self.outputs.set_map_alignment(est.T_ENU_L())
            self.outputs.publish_scan_rate(t_ns, T_L_B, v_L, self.mission.R_B_imu @ self._gyro_I)
        if est.stats.recoveries > self._recoveries_seen:
            self._recoveries_seen = est.stats.recoveries
            self.health.fault("the estimate diverged; the estimator restarted from the last registered pose")
            self.mission.stop("estimator diverged")
        self._snapshot(est)
        self._periodic(est)

    def _periodic(self, est: Estimator) -> None:
        now = time.monotonic_ns()
        rates = self.params.rates
        if now >= self._next_path_ns:
            self._next_path_ns = now + round(1e9 / rates.path_hz)
            self.outputs.publish_path(self.backend.now_ns())
        if now >= self._next_map_ns and est.initialized:
            self._next_map_ns = now + round(1e9 / rates.map_cloud_hz)
            self.outputs.publish_map(self.backend.now_ns(), est.map_points())

    def _snapshot(self, est: Estimator) -> None:
        st = est.stats
        last = est.records[-1] if est.records else None
        decision = est.gnss_decisions[-1] if est.gnss_decisions else None
        self.snapshot = EstimatorSnapshot(
            initialized=est.initialized, failed=self.snapshot.failed, scans=st.scans, states=st.states,
            keyframes=st.keyframes, lidar_rejected=st.lidar_rejected, recoveries=st.recoveries,
            smoother_errors=st.smoother_errors, loop_closures=st.loop_closures,
            scans_dropped=dict(st.scans_dropped), gnss_used=st.gnss_used, gnss_rejected=dict(st.gnss_rejected),
            last_gnss="" if decision is None else f"{'used' if decision[1] else 'rejected'}: {decision[2]}",
            gnss_aligned=est.T_ENU_L() is not None,
            degenerate=bool(last and last.degenerate), min_eigenvalue=last.min_eigenvalue if last else 0.0,
            condition_number=last.condition_number if last else 0.0, last_reason=last.reason if last else "",
            processing_ms=1e3 * st.processing_s / max(st.scans, 1), queue_depth=self.queue.qsize(),
            extrinsics=est.ex.source, dropped_before_start=self.snapshot.dropped_before_start,
        )  # fmt: skip

    def _fail(self, reason: str) -> None:
        self.snapshot.failed = reason
        if self.fast is not None:
            self.fast.reset()
        self.health.fault(f"estimator failure: {reason}")
        self.mission.stop(f"estimator failure: {reason}")

    def _take_tf(self, transforms: list[StampedTransform]) -> None:
        f = self.params.frames
        for tf in transforms:
            if tf.parent == f.base:
                self._tf[tf.child] = tf.T_parent_child
        if self.estimator is not None or f.lidar not in self._tf or f.imu not in self._tf:
            return
        antenna = self._tf.get(f.gnss)
        source = "/tf_static" if antenna is not None else f"/tf_static (no {f.gnss}: antenna at {f.base})"
        p_B_antenna = np.zeros(3) if antenna is None else antenna[:3, 3]
        self._start_estimator(Extrinsics(self._tf[f.lidar], self._tf[f.imu], p_B_antenna, source), False)

    def _start_estimator(self, ex: Extrinsics, publish_static: bool) -> None:
        self.estimator = self._factory(self.config, ex)
        self.fast = FastOdometry(ex.T_B_imu)
        self.mission.R_B_imu = np.asarray(ex.T_B_imu[:3, :3], dtype=np.float64)
        self.snapshot.waiting_for = ""
        self.snapshot.extrinsics = ex.source
        if publish_static:
            self.outputs.publish_static(ex, self.backend.now_ns())

    # -- the spinner's timers --------------------------------------------------------------------------

    def guard(self) -> None:
        """Thrusters to neutral when what the controller steers on cannot be trusted any more."""
        if not self.mission.active:
            return
        reason = ""
        if self.snapshot.failed:
            reason = f"estimator failure: {self.snapshot.failed}"
        elif self.health.lost_required():
            reason = f"sensor lost: {', '.join(self.health.lost_required())}"
        elif self._last_pose_mono_ns is None or time.monotonic_ns() - self._last_pose_mono_ns > round(
            self.params.timeouts.pose_s * 1e9
        ):
            reason = f"pose older than {self.params.timeouts.pose_s:g} s"
        if reason:
            self.mission.stop(reason)

    def publish_diagnostics(self) -> None:
        store = self.backend.store
        snap = self.snapshot
        snap.queue_depth = self.queue.qsize()
        transport = self.inputs.transport_malformed() if self.inputs is not None else {}
        statuses = [estimator_status(store, snap, self.health), gnss_status(store, snap, self.config.use_gnss)]
        statuses += [input_status(store, s, transport.get(n, 0)) for n, s in list(self.health.inputs.items())]
        t = self.thrust
        statuses.append(thrust_status(store, t.state, t.reason, t.link_state(), t.commands, t.link_errors,
                                      self.mission.status))  # fmt: skip
        with contextlib.suppress(PierlioError):  # a node shutting down
            self._diag_pub.publish(diagnostic_array(store, self.backend.now_ns(), statuses))
