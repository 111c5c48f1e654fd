"""The LiDAR-inertial estimator: IMU propagation, per-point deskew, scan-to-map registration, GTSAM smoothing.

Per scan: propagate the latest optimized state through the IMU to every point's instant (bias-corrected),
deskew the sweep to its last point, and register it against the local map starting from the IMU prediction.
Every ``state_interval_s`` (and at every keyframe and every untrusted registration) the scan becomes a
smoother state, tied to the previous state by a CombinedImuFactor and by the LiDAR's relative pose between
them (with the registration's own, degeneracy-aware covariance); the scans in between hang from the state
before them (see scan_chain.py). GNSS fixes (when enabled) go to the smoother's gate at the nearer state,
once that is solved, in the next state's batch; map keyframes feed loop closure. A scan whose registration
is not trusted adds no LiDAR factor (the IMU bridges it), and the map takes the scan only where what it
sees is unmapped, then at the IMU's pose, not at ICP's (``scan_health.sees_the_unmapped``).

The registration lives in its own frame (the map's): poses it returns drift with the map, the smoother's do
not. The guess is the last registered pose moved by the IMU's predicted increment; the LiDAR factors are the
increment between consecutive registrations and each state's registered position in the map, a frame the
graph estimates and lets drift slowly (fusion/map_frame.py).
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from pierlio.core.errors import PierlioError
from pierlio.drivers.types import GnssFix, ImuSample, PointCloud
from pierlio.fusion.preintegration import ImuBias, ImuPreintegrator
from pierlio.fusion.records import KeyframeState
from pierlio.fusion.smoother import Smoother
from pierlio.lio import kernels, scan_health, so3
from pierlio.lio.config import EstimatorConfig
from pierlio.lio.deskew import ClampedMotion, crop, deskew, reference_time_ns
from pierlio.lio.estimator_readout import EstimatorReadout
from pierlio.lio.estimator_types import INIT_REASON, EstimatorStats, Extrinsics, ScanRecord
from pierlio.lio.gnss_feed import GNSS_BATCH_FAILED, GnssFeed
from pierlio.lio.imu_buffer import ImuBuffer
from pierlio.lio.initialization import Initializer, InitResult
from pierlio.lio.loop_closure import LoopCloser
from pierlio.lio.propagation import Strapdown
from pierlio.lio.registration import RegistrationResult, ScanToMap
from pierlio.lio.scan_chain import AnchoredScan, ScanChain, compose_covariance
from pierlio.lio.state_priors import StatePriors

FloatArray = np.ndarray


class Estimator(EstimatorReadout):
    """Feed measurements in arrival order; read the trajectory at the end (or the latest state at any time)."""

    def __init__(self, config: EstimatorConfig, extrinsics: Extrinsics) -> None:
        self.config, self.ex = config, extrinsics
        self.imu = ImuBuffer()
        self.stats = EstimatorStats()
        self.records: list[ScanRecord] = []
        self._pending: deque[PointCloud] = deque()
        self._gnss = GnssFeed(config.gnss, self.stats)
        self._strapdown = Strapdown(extrinsics.T_B_imu)
        self._preint = ImuPreintegrator(config.fusion.imu, extrinsics.T_B_imu)
        self._frontend = ScanToMap(config.frontend)
        kernels.warm_up()
        self._init = Initializer(config.init, config.fusion.imu, self._frontend, extrinsics.T_B_lidar,
                                 extrinsics.T_B_imu)  # fmt: skip
        self._smoother: Smoother | None = None
        self._k = -1
        self._T_reg_last = np.eye(4)  # the registration's pose of the last scan
        self._T_reg_state = np.eye(4)  # ...and of the latest state
        self._t_scan_last = -1  # the last scan's reference time
        self._chain_cov = np.zeros((6, 6))  # of the registration increment from the latest state to the last scan
        self._chain = ScanChain()
        self._loops = LoopCloser(config.loops, config.keyframes, config.frontend)
        self._last_keyframe: tuple[int, FloatArray] | None = None
        self._finished = []  # typed and described in EstimatorReadout
        self._frontend_poses = []
        self._priors = StatePriors(config, extrinsics.T_B_imu[:3, :3], self.stats)
        self._state_records: dict[int, ScanRecord] = {}  # each state's own record, for its GNSS counts

    # ---- input -------------------------------------------------------------------------------------------

    # Each entry point books its own time to ``stats.processing_s``: the IMU's buffering at 200 Hz is part
    # of the estimator's work (about 2 % of it), not only the scans it releases.

    def add_imu(self, sample: ImuSample) -> None:
        tic = time.perf_counter()
        self.imu.append(sample)
        if sample.quat_wxyz is not None:
            self._priors.add_ahrs(sample.stamp_ns, sample.quat_wxyz)
        self._process_ready()
        self.stats.processing_s += time.perf_counter() - tic

    def add_gnss(self, fix: GnssFix) -> None:
        tic = time.perf_counter()
        if self.config.use_gnss:
            self._gnss.add(fix)
        self.stats.processing_s += time.perf_counter() - tic

    def add_scan(self, cloud: PointCloud) -> None:
        tic = time.perf_counter()
        if len(cloud) == 0:
            self.stats.scans_dropped["empty"] += 1
        elif self._pending and reference_time_ns(cloud) <= reference_time_ns(self._pending[-1]):
            self.stats.scans_dropped["time went backwards"] += 1
        else:
            self._pending.append(cloud)
            self._process_ready()
        self.stats.processing_s += time.perf_counter() - tic

    def finish(self) -> None:
        """Process what is still waiting for IMU samples (the end of a recording)."""
        tic = time.perf_counter()
        self._finish()
        self.stats.processing_s += time.perf_counter() - tic

    def _finish(self) -> None:
        while self._pending:
            self._process(self._pending.popleft())
        if self._smoother is not None and self._gnss.waiting:
            # The fixes after the last state wait for a state that will not come: offer them to the last one
            # (those too far from it are refused for their time offset, and counted).
            until = self._gnss.last_waiting_ns()
            offered = len(self.gnss_decisions)
            try:
                used, rejected, reasons = self._gnss.offer(self._smoother, until, self._k)
                self._update(self._smoother, gnss_offered=offered)
                record = self._state_records.get(self._k)
                if record is not None:  # in the last state's counts, as the fixes offered at every other state
                    record.count_gnss(used, rejected, reasons)
            except PierlioError as err:
                self.stats.scans_dropped["the last GNSS fixes: " + str(err)[:80]] += 1
        if self._smoother is not None:
            self._settle_gnss(self._smoother, final=True)
            self._solve_fully(self._smoother)

    def _solve_fully(self, smoother: Smoother) -> None:
        """Every state exactly solved for the read-out (fusion.graph.GraphCore.solve_fully); if that fails,
        the read-out is iSAM2's own estimate, as during the run, and the failure is counted."""
        try:
            smoother.solve_fully()
        except PierlioError:
            self.stats.smoother_errors += 1

    # ---- processing --------------------------------------------------------------------------------------

    def _process_ready(self) -> None:
        if not self._pending:  # most IMU samples find no scan waiting for them: skip the lookups
            return
        last = self.imu.last_ns
        while self._pending and last is not None and reference_time_ns(self._pending[0]) <= last:
            self._process(self._pending.popleft())

    def _process(self, cloud: PointCloud) -> None:
        tic = time.perf_counter()
        self.stats.scans += 1
        cloud = crop(cloud, self.config.frontend.min_range_m, self.config.frontend.max_range_m)
        initializing = self._smoother is None
        if not initializing:
            self._stage("crop", tic)
        try:
            if initializing:
                self._initialize(cloud)
            else:
                self._track(cloud, tic)
        except PierlioError as err:
            # One bad scan must not end the run: count it, keep the state, go on with the next.
            self.stats.scans_dropped[type(err).__name__ + ": " + str(err)[:80]] += 1
        if initializing:
            self._stage("initialization", tic)  # on a short bag a visible share: the window is registered twice

    def _initialize(self, cloud: PointCloud) -> None:
        if self.imu.last_ns is None or self.imu.first_ns is None or int(cloud.time_ns.min()) < self.imu.first_ns:
            self.stats.scans_dropped["before the first IMU sample"] += 1
            return
        self._init.add_scan(cloud, self.imu)
        self.stats.init_attempts = self._init.attempts
        self.stats.init_failure = self._init.last_failure
        if self._init.result is None:
            return
        try:
            self._start_smoother(self._init.result)
        except PierlioError as err:
            # The window's smoother could not be solved: start a new window from scratch (its map too, now in
            # a frame that no longer exists). Trying again with the same scans plus one, at every scan, made
            # the window grow, each attempt registering all of it again: a reset loop slower than real time.
            self.stats.smoother_errors += 1
            self._init.restart(f"the smoother could not start from the window: {str(err)[:120]}")
            self.stats.init_failure = self._init.last_failure
            self._frontend.local_map.clear()
            raise
        self._offer_window_fixes(self._init.result)

    def _offer_window_fixes(self, result: InitResult) -> None:
        """The fixes that came during the initialization window, each at the window's state nearest it.
        Offered at its last state (as the first tracked state offers what waits), those were refused for
        their time offset: the first 2 s went without GNSS, the window where LiDAR and IMU alone put it."""
        assert self._smoother is not None
        if not self._gnss.waiting:
            return
        offered = len(self.gnss_decisions)
        counts = self._gnss.offer_along(self._smoother, [scan.stamp_ns for scan in result.scans])
        try:
            if len(self.gnss_decisions) > offered:
                self._update(self._smoother, gnss_offered=offered)
        except PierlioError as err:  # the fixes went down with the batch (relabelled by _update); tracking goes on
            self.stats.scans_dropped["the initialization window's GNSS fixes: " + str(err)[:80]] += 1
            counts = [(i, 0, used + rejected, f"{why};{GNSS_BATCH_FAILED}:{used}" if used else why)
                      for i, used, rejected, why in counts]  # fmt: skip
        for i, used, rejected, why in counts:
            self._state_records[i].count_gnss(used, rejected, why)

    def _start_smoother(self, result: InitResult) -> None:
        smoother = Smoother(self.config.fusion, self.ex.p_B_antenna)
        # The map was built in the provisional frame: rebuild it in L from the same deskewed scans.
        self._frontend.local_map.clear()
        bias = ImuBias.of(np.zeros(3), result.gyro_bias_rad_s)
        first = result.scans[0]
        smoother.initialize(0, first.stamp_ns, result.T_L_B[0], result.v_L[0], bias)
        self._frontend.local_map.update(first.points_B, result.T_L_B[0])
        for i in range(1, len(result.scans)):
            scan, prev = result.scans[i], result.scans[i - 1]
            imu = self.imu.between(prev.stamp_ns, scan.stamp_ns)
            pim = self._preint.preintegrate(imu.stamp_ns, imu.gyro_rad_s, imu.accel_m_s2, prev.stamp_ns,
                                            scan.stamp_ns, bias)  # fmt: skip
            T_rel = so3.inverse(result.T_L_B[i - 1]) @ result.T_L_B[i]
            smoother.add_keyframe(
                i, scan.stamp_ns, pim, lidar_between=(i - 1, T_rel, self._lidar_cov(scan.registration))
            )
            self._frontend.local_map.update(scan.points_B, result.T_L_B[i])
        smoother.update()
        self._smoother = smoother
        self._k = len(result.scans) - 1
        self._T_reg_last = self._T_reg_state = result.T_L_B[-1]
        self._t_scan_last = result.scans[-1].stamp_ns
        self._frontend_poses += [(scan.stamp_ns, T) for scan, T in zip(result.scans, result.T_L_B, strict=True)]
        for i, scan in enumerate(result.scans):
            self._loops.consider(i, scan.stamp_ns, scan.points_B, result.T_L_B[i][:3, 3])
            self.records.append(ScanRecord.of(scan.stamp_ns, i, scan.registration, True, INIT_REASON, 0.0))
            self._state_records[i] = self.records[-1]
        self.stats.states = len(result.scans)

    def _track(self, cloud: PointCloud, tic: float) -> None:
        assert self._smoother is not None
        smoother = self._smoother
        ref = reference_time_ns(cloud)
        prev = smoother.state(self._k)
        if ref <= self._t_scan_last:
            self.stats.scans_dropped["not after the last scan"] += 1
            return
        stage = time.perf_counter()
        imu = self.imu.between(prev.t_ns, ref)
        traj = self._strapdown.propagate_from(prev, imu, ref)
        stage = self._stage("propagation", stage)
        motion = ClampedMotion(traj, prev.t_ns) if self.config.deskew == "imu" else None
        points = deskew(cloud, self.ex.T_B_lidar, motion, ref)
        stage = self._stage("deskew", stage)
        T_L_ref = traj.pose_at(ref)
        increment = so3.inverse(traj.pose_at(max(self._t_scan_last, prev.t_ns))) @ T_L_ref
        guess = self._T_reg_last @ increment
        reg = self._frontend.register(points, ref, guess, update_map=False)
        healthy, reason = scan_health.judge(reg, self.config.health)
        if healthy:
            self._frontend.insert(reg)
        elif scan_health.sees_the_unmapped(reg, self.config.health):
            self._frontend.insert(reg, guess)
        self._stage("registration", stage)
        for name, ms in reg.timing_ms.items():
            self.stats.stage_s["registration: " + name] += ms / 1e3
        scan_period_ns = ref - self._t_scan_last
        if healthy:
            step = so3.inverse(self._T_reg_last) @ reg.T_L_B
            self._chain_cov = compose_covariance(self._chain_cov, step, self._lidar_cov(reg))
        self._T_reg_last, self._t_scan_last = (reg.T_L_B if healthy else guess), ref
        self._frontend_poses.append((ref, self._T_reg_last))
        T_prev_scan = so3.inverse(self._T_reg_state) @ self._T_reg_last
        keyframe = healthy and self._is_keyframe(prev.T_L_B @ T_prev_scan, ref)
        # A state when the interval is up (within half a scan), at a keyframe, and where the IMU must bridge.
        due = ref - prev.t_ns + scan_period_ns // 2 >= round(self.config.state_interval_s * 1e9)
        if not (due or keyframe or not healthy):
            self._chain.add(AnchoredScan(ref, self._k, T_prev_scan, traj.state_at(ref).v_L))
            self._trim_imu(prev.t_ns)
            self.records.append(ScanRecord.of(ref, self._k, reg, healthy, reason, (time.perf_counter() - tic) * 1e3))
            return
        # The fixes nearer the latest state than this scan go to it now, in this state's batch: one iSAM2 update
        # per state (a second one, for the fixes alone, doubled the smoother's time with GNSS on). Those
        # nearer this scan wait until its state is solved, so a fix is gated against the state it is at.
        offered = len(self.gnss_decisions)
        stage = time.perf_counter()
        used, rejected, reasons = self._gnss.offer(smoother, prev.t_ns + (ref - prev.t_ns) // 2, prev.k)
        stage = self._stage("gnss", stage)
        pim = self._preint.preintegrate(imu.stamp_ns, imu.gyro_rad_s, imu.accel_m_s2, prev.t_ns, ref, prev.bias)
        k = self._k + 1
        between = None
        if healthy:
            between = (self._k, T_prev_scan, self._chain_cov)
        else:
            self.stats.lidar_rejected += 1
        smoother.add_keyframe(k, ref, pim, lidar_between=between)
        anchor = (self._T_reg_last, self._lidar_cov(reg)[3:, 3:], keyframe) if healthy else None
        self._priors.add(smoother, k, ref, anchor)
        self._stage("factors", stage)  # the preintegration, the state's factors and priors
        self._k = k
        self._update(smoother, gnss_offered=offered)
        self._settle_gnss(smoother, final=False)
        self._T_reg_state, self._chain_cov = self._T_reg_last, np.zeros((6, 6))
        loop = ""
        state = smoother.state(k)
        if keyframe:
            self._loops.consider(k, ref, points, state.T_L_B[:3, 3])
            loop = self._close_loop(smoother, k, points, state.T_L_B)
        self._check_divergence(smoother, state)
        self._trim_imu(prev.t_ns)
        self.stats.states += 1
        record = ScanRecord.of(ref, k, reg, healthy, reason, (time.perf_counter() - tic) * 1e3)
        record.count_gnss(used, rejected, reasons)
        record.loop_closure = loop
        record.keyframe = keyframe
        self.records.append(record)
        self._state_records[k] = record

    def _trim_imu(self, t_ns: int) -> None:
        history = self.config.imu_history_s
        if history is not None:
            self.imu.trim_before(t_ns - int(history * 1e9))

    def _stage(self, name: str, since: float) -> float:
        """Book the time since ``since`` to stage ``name``; return now (the next stage's start)."""
        now = time.perf_counter()
        self.stats.stage_s[name] += now - since
        return now

    def _update(self, smoother: Smoother, gnss_offered: int | None = None) -> None:
        """Solve the pending batch; if it fails, roll back what went with it (the level and map frame
        chains, and the fixes decided on since decision ``gnss_offered``, which were in the batch)."""
        since = time.perf_counter()
        try:
            smoother.update()
        except PierlioError:
            self._priors.rollback()
            if gnss_offered is not None:
                self._gnss.unuse(gnss_offered)
            # The failed batch (and the state it added) is gone: continue from the last good state.
            self.stats.smoother_errors += 1
            latest = smoother.latest
            self._k = latest if latest is not None else self._k
            raise
        finally:
            self._stage("smoother", since)
        self._priors.committed()

    def _is_keyframe(self, T: FloatArray, t_ns: int) -> bool:
        if self._last_keyframe is None:
            self._last_keyframe = (t_ns, T)
            return True
        t0, T0 = self._last_keyframe
        rel = so3.inverse(T0) @ T
        kp = self.config.keyframes
        moved = np.linalg.norm(rel[:3, 3]) >= kp.distance_m
        turned = np.degrees(np.linalg.norm(so3.log_so3(rel[:3, :3]))) >= kp.rotation_deg
        if moved or turned or (t_ns - t0) / 1e9 >= kp.time_s:
            self._last_keyframe = (t_ns, T)
            self.stats.keyframes += 1
            return True
        return False

    def _close_loop(self, smoother: Smoother, k: int, points_B: FloatArray, T: FloatArray) -> str:
        since = time.perf_counter()
        found = self._loops.search(k, points_B, T, lambda keys: {i: smoother.pose(i) for i in keys if smoother.has(i)})
        self._stage("loop search", since)
        if found is None:
            return ""
        self.stats.loop_candidates += 1
        i, T_i_k, cov = found
        decision = smoother.add_loop(i, k, T_i_k, cov)
        if not decision.used:
            return f"{i} rejected ({decision.reason})"
        self._update(smoother)
        self.stats.loop_closures += 1
        return f"{i} accepted"

    def _check_divergence(self, smoother: Smoother, state: KeyframeState) -> None:
        k = state.k
        speed = float(np.linalg.norm(state.v_L))
        if speed <= self.config.health.max_speed_m_s:
            return
        # Diverged: keep what was estimated so far, restart the smoother at the last registered pose, at rest
        # under the loose initial velocity prior, with the last bias. No re-initialization window is needed.
        self.stats.recoveries += 1
        self._settle_gnss(smoother, final=True)
        self._solve_fully(smoother)
        keys, poses = self._keyed_poses()
        self._finished += [(smoother.state(key).t_ns, pose) for key, pose in zip(keys, poses, strict=True)]
        self._finished += self._chain.retire(self._state_pose)
        fresh = Smoother(self.config.fusion, self.ex.p_B_antenna)
        fresh.initialize(k + 1, state.t_ns + 1, self._T_reg_last, np.zeros(3), state.bias)
        fresh.update()
        self._priors.reset()
        self._smoother, self._k = fresh, k + 1
        self._T_reg_state, self._t_scan_last = self._T_reg_last, state.t_ns + 1
        self._chain_cov = np.zeros((6, 6))

    def _settle_gnss(self, smoother: Smoother, final: bool) -> None:
        """The fixes held for the alignment that never entered the graph: no longer counted as used, in the
        decisions and in the records of the states they were offered at (gnss_feed.GnssFeed.settle)."""
        for k, reason in self._gnss.settle(smoother, final):
            record = self._state_records.get(k)
            if record is not None:
                record.count_gnss(-1, 1, f"{reason}:1")

    def _lidar_cov(self, reg: RegistrationResult) -> FloatArray:
        return scan_health.lidar_covariance(reg, self.config.health)
