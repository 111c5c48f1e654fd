"""The back end: an iSAM2 factor graph over keyframe states, fed by IMU, LiDAR, GNSS and loop-closure factors.

Variables: X(k) the pose T_L_B, V(k) the velocity v_L, B(k) the IMU bias, per keyframe k; and at most one
E = T_ENU_L, created when GNSS has aligned. Every keyframe after the first is tied to its predecessor by a
CombinedImuFactor (which also carries the bias random walk), so no state is ever left unconstrained; the
first gets priors of sane size. The calls add to a pending batch; ``update`` hands it to iSAM2. If iSAM2
fails (an indeterminate system, a NaN), the batch is dropped, iSAM2 is rebuilt from the committed graph
and a FusionError says what happened: the smoother is as it was after the last good update.
"""

from __future__ import annotations

import gtsam
import numpy as np
import numpy.typing as npt
from gtsam.symbol_shorthand import B, V, X

from pierlio.core.geodesy import Datum
from pierlio.drivers.types import GnssFix
from pierlio.fusion import gnss as g
from pierlio.fusion.alignment import fit_rejecting_outliers, horizontal_baseline
from pierlio.fusion.errors import FusionError, describe_gtsam_error
from pierlio.fusion.gating import joint_covariance, mahalanobis, threshold
from pierlio.fusion.noise import (
    FloatArray,
    check_covariance,
    check_vector,
    diagonal,
    gaussian,
    matrix,
    pose3,
    robust,
)
from pierlio.fusion.params import FusionParams, InitialPriorSigmas
from pierlio.fusion.preintegration import ImuBias, Preintegrated
from pierlio.fusion.reacquire import Reacquisition, Refused
from pierlio.fusion.records import Book, Buffered, KeyframeState

E = gtsam.symbol("e", 0)
# Every kind of variable the graph holds (its key's character) and its tangent dimension: pose, velocity,
# IMU bias, map frame, water level, T_ENU_L. iSAM2's relinearization thresholds are kept per kind, and it
# must know every kind it meets.
VARIABLE_DIMS = {"x": 6, "v": 3, "b": 6, "m": 6, "w": 1, "e": 6}


def _check_kinds(values: gtsam.Values) -> None:
    zeros, keys = values.zeroVectors(), values.keys()  # a gtsam KeyVector: Values is not iterable
    for key in keys:
        kind, dim = chr(gtsam.Symbol(key).chr()), zeros.at(key).shape[0]
        if VARIABLE_DIMS.get(kind) != dim:
            kinds = ", ".join(f"{k} ({d})" for k, d in VARIABLE_DIMS.items())
            raise FusionError(f"a new variable {kind}{gtsam.Symbol(key).index()} of dimension {dim}: the graph "
                              f"holds only these kinds (dimension): {kinds}")  # fmt: skip


RelativePose = tuple[int, npt.ArrayLike, npt.ArrayLike]  # (k_from, T_from_to 4x4, cov6 rot-then-trans)
PosePrior = tuple[npt.ArrayLike, npt.ArrayLike]  # (T_L_B 4x4, cov6 rot-then-trans)


class Smoother:
    """Keyframe states in L, estimated by iSAM2. ``p_B_antenna`` is the GNSS antenna in base_link."""

    def __init__(self, params: FusionParams | None = None, p_B_antenna: npt.ArrayLike = (0.0, 0.0, 0.0)) -> None:
        self.params = params if params is not None else FusionParams()
        self.p_B_antenna = check_vector(p_B_antenna, 3, "p_B_antenna")
        self._isam = self._new_isam()
        self._graph = gtsam.NonlinearFactorGraph()  # everything iSAM2 holds, to rebuild it after a failure
        self._committed_keys: list[int] = []  # every variable iSAM2 holds
        self._new_factors = gtsam.NonlinearFactorGraph()
        self._new_values = gtsam.Values()
        self._book = Book(datum=None if self.params.gnss.datum is None else self.params.gnss.datum.datum())
        self._last_fix_ns: int | None = None  # of the previous fix offered: the interval for the inflation
        gp = self.params.gnss
        self._reacquisition = Reacquisition(gp.reacquire_after_s, gp.reacquire_min_fix_quality, gp.align_slack_m,
                                            gp.gate_probability)  # fmt: skip
        self._committed = self._book.copy()
        self._enu_committed = False
        self._correction = False  # a loop or the alignment is pending: iterate more
        # States read since the last update: the estimator reads the latest one at every scan, and each read
        # is three iSAM2 back-substitutions. Their arrays are read-only, as they are shared.
        self._states: dict[int, KeyframeState] = {}
        # T_ENU_L's marginal covariance, kept until GNSS or a correction changes what is known of it: under
        # the deck no fix enters, T_ENU_L sinks deep into the Bayes tree, and its marginal took 4.9 ms per
        # fix on the demo's 220 s bag (5.4 of its 34.7 s). States added since add next to nothing about it.
        self._enu_cov: FloatArray | None = None
        self._enu_touched = False  # the pending batch has a GNSS factor or the alignment

    # ---- building the graph ----

    def initialize(
        self,
        k: int,
        t_ns: int,
        T_L_B: npt.ArrayLike,
        v_L: npt.ArrayLike,
        bias: ImuBias | None = None,
        sigmas: InitialPriorSigmas | None = None,
    ) -> None:
        """Start the graph at keyframe ``k`` with priors on its pose, velocity and bias."""
        if self._book.last_k is not None:
            raise FusionError(f"smoother already initialized (at keyframe {min(self._book.times_ns)})")
        s = sigmas if sigmas is not None else self.params.initial
        imu = self.params.imu
        bias = bias if bias is not None else ImuBias.zero()
        pose, vel = pose3(T_L_B, "initial T_L_B"), check_vector(v_L, 3, "initial v_L")
        rot = [s.roll_pitch_rad, s.roll_pitch_rad, s.yaw_rad]
        bias_sigmas = [imu.accel_bias_initial_sigma_m_s2] * 3 + [imu.gyro_bias_initial_sigma_rad_s] * 3
        self._new_factors.add(gtsam.PriorFactorPose3(X(k), pose, diagonal([*rot, *[s.position_m] * 3])))
        self._new_factors.add(gtsam.PriorFactorVector(V(k), vel, diagonal([s.velocity_m_s] * 3)))
        self._new_factors.add(gtsam.PriorFactorConstantBias(B(k), bias.to_gtsam(), diagonal(bias_sigmas)))
        self._insert_state(k, pose, vel, bias.to_gtsam())
        self._book.times_ns[k] = int(t_ns)
        self._book.last_k = k

    def add_keyframe(
        self,
        k: int,
        t_ns: int,
        imu: Preintegrated,
        lidar_between: RelativePose | None = None,
        lidar_prior: PosePrior | None = None,
    ) -> None:
        """Keyframe ``k`` at ``t_ns``, tied to the latest keyframe by ``imu`` (which must span exactly from that
        keyframe's time to ``t_ns``), optionally by a LiDAR relative pose from an earlier keyframe and a LiDAR
        pose in L (scan-to-map)."""
        prev = self._require_previous(k, t_ns, imu)
        self._new_factors.add(gtsam.CombinedImuFactor(X(prev), V(prev), X(k), V(k), B(prev), B(k), imu.pim))
        T_prev, v_prev, b_prev = self._value_pose(X(prev)), self._value_vector(V(prev)), self._value_bias(B(prev))
        predicted = imu.pim.predict(gtsam.NavState(T_prev, v_prev), b_prev)
        pose, vel = predicted.pose(), np.asarray(predicted.velocity(), dtype=np.float64)
        lidar_pose = None
        if lidar_between is not None:
            k_from, T_rel, cov = lidar_between
            if k_from not in self._book.times_ns:
                raise FusionError(f"LiDAR factor {k_from} -> {k}: keyframe {k_from} is not in the smoother")
            rel = pose3(T_rel, f"LiDAR T_{k_from}_{k}")
            noise = robust(self.params.lidar.kernel, gaussian(check_covariance(cov, 6, f"LiDAR cov {k_from}->{k}")))
            self._new_factors.add(gtsam.BetweenFactorPose3(X(k_from), X(k), rel, noise))
            lidar_pose = self._value_pose(X(k_from)).compose(rel)
        if lidar_prior is not None:
            T_map, cov = lidar_prior
            prior = pose3(T_map, f"LiDAR T_L_B of keyframe {k}")
            noise = robust(self.params.lidar.kernel, gaussian(check_covariance(cov, 6, f"LiDAR prior cov {k}")))
            self._new_factors.add(gtsam.PriorFactorPose3(X(k), prior, noise))
            lidar_pose = prior if lidar_pose is None else lidar_pose
        if lidar_pose is not None:
            # The LiDAR's pose is the better starting point; after a bridged gap, so is its velocity.
            if imu.bridged_gap:
                vel = (lidar_pose.translation() - T_prev.translation()) / ((t_ns - imu.t0_ns) / 1e9)
            pose = lidar_pose
        self._insert_state(k, pose, vel, b_prev)
        self._book.times_ns[k] = int(t_ns)
        self._book.previous[k] = prev
        self._book.last_k = k

    def add_loop(self, i: int, j: int, T_i_j: npt.ArrayLike, cov6: npt.ArrayLike) -> g.Decision:
        """A relative pose between keyframes i and j (a verified loop closure), with the robust kernel; gated
        against the estimate when ``loops.gate_probability`` is set."""
        for key in (i, j):
            if key not in self._committed.times_ns:
                raise FusionError(f"loop {i} -> {j}: keyframe {key} has not been optimized yet (call update())")
        if i == j:
            raise FusionError(f"loop {i} -> {j}: a loop needs two different keyframes")
        rel, cov = pose3(T_i_j, f"loop T_{i}_{j}"), check_covariance(cov6, 6, f"loop cov {i}->{j}")
        gate = self.params.loops.gate_probability
        distance = float("nan")
        if gate is not None:
            plain = gtsam.BetweenFactorPose3(X(i), X(j), rel, gaussian(cov))
            distance = mahalanobis(plain, self._current([X(i), X(j)]), self._joint)
            if distance > threshold(gate, 6):
                return g.Decision(False, g.GATE, distance)
        noise = robust(self.params.loops.kernel, gaussian(cov))
        self._new_factors.add(gtsam.BetweenFactorPose3(X(i), X(j), rel, noise))
        self._correction = True
        return g.Decision(True, g.ACCEPTED, distance)

    def add_factor(self, factor: gtsam.NonlinearFactor, new_values: gtsam.Values | None = None) -> None:
        """Any other factor (an AHRS attitude prior, a zero-velocity update...) with the values it introduces;
        the same failure handling applies at ``update``."""
        if new_values is not None:
            _check_kinds(new_values)
            try:
                self._new_values.insert(new_values)
            except (RuntimeError, ValueError) as err:
                raise FusionError(f"add_factor: a new value's key is already pending: {err}") from err
        self._new_factors.add(factor)

    def add_factors(self, factors: list[gtsam.NonlinearFactor], new_values: gtsam.Values) -> None:
        """Several factors and the values they introduce together (a helper chain's hand-out)."""
        for i, factor in enumerate(factors):
            self.add_factor(factor, new_values if i == 0 else None)

    # ---- GNSS ----

    def add_gnss(self, k: int, fix: GnssFix) -> g.Decision:
        """Use ``fix`` at keyframe ``k`` (already optimized), moved along its velocity to the fix's time; or
        say why not. Fixes before the alignment are buffered (reason 'aligning') and enter the graph when it
        completes ('aligned'); after it each is gated against the estimate plus its covariance."""
        if self._book.last_k is None:
            return g.Decision(False, g.NOT_INITIALIZED)
        if k not in self._committed.times_ns:
            raise FusionError(f"GNSS fix at keyframe {k}: that keyframe has not been optimized yet (call update())")
        dt_s = (fix.stamp_ns - self._committed.times_ns[k]) / 1e9
        if abs(dt_s) > self.params.gnss.max_time_offset_s:
            return g.Decision(False, g.TIME_OFFSET)
        cov, reason = g.screen(fix, self.params.gnss, aligning=not self._enu_committed)
        if cov is None:
            return g.Decision(False, reason)
        if self._book.datum is None:
            self._book.datum = Datum(fix.lat_deg, fix.lon_deg, fix.height_m)
        omega_B, rate_age_s = self._body_rate(k)
        arm = float(np.linalg.norm(self.p_B_antenna))
        extrapolation = g.extrapolation_covariance(self.params.gnss, arm, dt_s, rate_age_s)
        interval_s = None if self._last_fix_ns is None else (fix.stamp_ns - self._last_fix_ns) / 1e9
        self._last_fix_ns = fix.stamp_ns
        item = Buffered(k, dt_s, g.lever_arm(self.p_B_antenna, omega_B, dt_s),
                        g.measurement(fix, cov + extrapolation, self._book.datum),
                        g.correlation_inflation(self.params.gnss, fix.quality, interval_s))  # fmt: skip
        if not self._book.has_enu:
            return self._buffer_for_alignment(item)
        if not self._enu_committed:  # aligned in the pending batch: no covariance to gate against yet
            self._new_factors.add(self._gnss_factor(item, robust_kernel=True))
            self._enu_touched = True
            return g.Decision(True, g.ALIGNING)
        plain = self._gnss_factor(item, robust_kernel=False)
        values = self._current([X(item.k), V(item.k), E])
        distance = mahalanobis(plain, values, self._joint)
        reason = g.ACCEPTED
        if distance <= threshold(self.params.gnss.gate_probability, 3):
            self._reacquisition.passed()
        else:
            refused = Refused(fix.stamp_ns, -np.asarray(plain.unwhitenedError(values)), item.meas.cov_ENU_m2)
            if not self._reacquisition.refused(fix.quality, refused):
                return g.Decision(False, g.GATE, distance)
            reason = g.REACQUIRED
        self._new_factors.add(self._gnss_factor(item, robust_kernel=True))
        self._enu_touched = True
        return g.Decision(True, reason, distance)

    def _body_rate(self, k: int) -> tuple[FloatArray, float]:
        """The body rate over the interval ending at keyframe k, from the estimate, and how old it is at t_k
        (half that interval); zero at the first keyframe."""
        j = self._committed.previous.get(k)
        if j is None:
            return np.zeros(3), 0.0
        span_s = (self._committed.times_ns[k] - self._committed.times_ns[j]) / 1e9
        R_j, R_k = self._value_pose(X(j)).rotation(), self._value_pose(X(k)).rotation()
        return np.asarray(gtsam.Rot3.Logmap(R_j.between(R_k)), dtype=np.float64) / span_s, 0.5 * span_s

    def _gnss_factor(self, item: Buffered, robust_kernel: bool) -> gtsam.CustomFactor:
        """The factor as added (``robust_kernel``: the kernel on the correlation-inflated covariance), or the
        plain single-fix factor the gate judges the innovation with."""
        if robust_kernel:
            noise = robust(self.params.gnss.kernel, gaussian(item.meas.cov_ENU_m2 * item.inflation))
        else:
            noise = gaussian(item.meas.cov_ENU_m2)
        return g.gnss_factor((X(item.k), V(item.k), E), item.meas.p_ENU_m, item.lever_B, item.dt_s, noise)

    def _buffer_for_alignment(self, item: Buffered) -> g.Decision:
        self._book.buffer.append(item)
        buffer = self._book.buffer
        p_L = np.array([self._antenna_L(b) for b in buffer])
        gp = self.params.gnss
        if horizontal_baseline(p_L) < gp.align_baseline_m:
            return g.Decision(True, g.ALIGNING)
        p_ENU = np.array([b.meas.p_ENU_m for b in buffer])
        cov = np.array([b.meas.cov_ENU_m2 for b in buffer])
        fit, inliers = fit_rejecting_outliers(p_L, p_ENU, cov, threshold(gp.gate_probability, 3), gp.align_slack_m)
        self._book.alignment_outliers += [b.meas.stamp_ns for b, ok in zip(buffer, inliers, strict=True) if not ok]
        self._book.buffer = [b for b, ok in zip(buffer, inliers, strict=True) if ok]
        if horizontal_baseline(p_L[inliers]) < gp.align_baseline_m:
            return g.Decision(bool(inliers[-1]), g.ALIGNING if inliers[-1] else g.GATE)
        T_ENU_L = gtsam.Pose3(fit)
        sigmas = [gp.enu_roll_pitch_sigma_rad] * 2 + [gp.enu_yaw_sigma_rad] + [gp.enu_position_sigma_m] * 3
        self._new_factors.add(gtsam.PriorFactorPose3(E, T_ENU_L, diagonal(sigmas)))
        self._new_values.insert(E, T_ENU_L)
        for b in self._book.buffer:
            self._new_factors.add(self._gnss_factor(b, robust_kernel=True))
        self._book.buffer = []
        self._book.has_enu = True
        self._correction = self._enu_touched = True
        return g.Decision(bool(inliers[-1]), g.ALIGNED if inliers[-1] else g.GATE)

    def _antenna_L(self, b: Buffered) -> FloatArray:
        return g.antenna_L(self._value_pose(X(b.k)), self._value_vector(V(b.k)), b.lever_B, b.dt_s)

    # ---- solving ----

    def update(self) -> None:
        """Hand the pending factors and values to iSAM2 (no-op when nothing is pending)."""
        if self._new_factors.size() == 0 and self._new_values.size() == 0:
            self._committed = self._book.copy()  # fixes may have been buffered for the alignment
            return
        self._states.clear()
        try:
            self._isam.update(self._new_factors, self._new_values)
            if self._correction:
                self._iterate()
            self._check_finite()
        except (RuntimeError, ValueError, IndexError, FusionError) as err:  # GTSAM's exceptions map to these
            dropped = self._new_factors.size()
            self._recover()
            why = describe_gtsam_error(err) if not isinstance(err, FusionError) else str(err)
            raise FusionError(f"{why}; the {dropped} pending factors were dropped and the smoother is back at its "
                              "last good state") from err  # fmt: skip
        self._graph.push_back(self._new_factors)
        self._committed_keys += list(self._new_values.keys())
        self._new_factors, self._new_values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        self._committed = self._book.copy()
        self._enu_committed = self._book.has_enu
        if self._enu_touched or self._correction:
            self._enu_cov = None
        self._correction = self._enu_touched = False

    def _iterate(self) -> None:
        """More Gauss-Newton steps until the latest pose settles (a loop or the alignment moved everything)."""
        sp, k = self.params.smoother, self._book.last_k
        if k is None:
            return
        before = self._isam.calculateEstimatePose3(X(k)).translation()
        for _ in range(sp.max_iterations_after_correction):
            self._isam.update()
            after = self._isam.calculateEstimatePose3(X(k)).translation()
            if np.linalg.norm(after - before) < sp.convergence_tolerance_m:
                return
            before = after

    def _recover(self) -> None:
        """Drop the pending batch and rebuild iSAM2 from the committed graph at the last good estimate."""
        # The failed iSAM2's linearization point still holds the last good values of the committed variables.
        theta = self._isam.getLinearizationPoint().extract(self._committed_keys) if self._committed_keys else None
        self._new_factors, self._new_values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        self._book = self._committed.copy()
        self._correction = self._enu_touched = False
        self._enu_cov = None
        self._isam = self._new_isam()
        if theta is not None:
            try:
                self._isam.update(self._graph, theta)
            except (RuntimeError, ValueError, IndexError) as err:  # the committed graph solved before
                why = describe_gtsam_error(err)
                raise FusionError(f"the smoother could not be rebuilt after a failure: {why}") from err

    def _check_finite(self) -> None:
        k = self._book.last_k
        if k is not None and not np.all(np.isfinite(self._isam.calculateEstimatePose3(X(k)).matrix())):
            raise FusionError(f"the estimate of keyframe {k} is not finite")

    def _new_isam(self) -> gtsam.ISAM2:
        sp = self.params.smoother
        isam_params = gtsam.ISAM2Params()
        per_kind = {kind: np.full(dim, sp.relinearize_threshold) for kind, dim in VARIABLE_DIMS.items()}
        # GTSAM's bias tangent: accelerometer, then gyroscope.
        per_kind["b"] = np.array([sp.relinearize_threshold_accel_bias_m_s2] * 3
                                 + [sp.relinearize_threshold_gyro_bias_rad_s] * 3)  # fmt: skip
        thresholds = gtsam.ISAM2ThresholdMap()
        for kind, per_axis in per_kind.items():
            thresholds.insert((kind, per_axis))  # a std::map: a second insert of a kind would not replace it
        isam_params.setRelinearizeThreshold(thresholds)
        isam_params.relinearizeSkip = sp.relinearize_skip
        isam_params.setFactorization(sp.factorization.upper())
        isam_params.enablePartialRelinearizationCheck = sp.partial_relinearization_check
        return gtsam.ISAM2(isam_params)

    def _joint(self, keys: list[int]) -> FloatArray:
        return joint_covariance(self._isam, keys)

    # ---- reading the estimate ----

    def state(self, k: int) -> KeyframeState:
        """The optimized state of keyframe ``k`` (as of the last ``update``)."""
        cached = self._states.get(k)
        if cached is not None:
            return cached
        self._require_committed(k)
        T_L_B, v_L = matrix(self._value_pose(X(k))), self._value_vector(V(k))
        T_L_B.flags.writeable = v_L.flags.writeable = False
        state = KeyframeState(k=k, t_ns=self._committed.times_ns[k], T_L_B=T_L_B, v_L=v_L,
                              bias=ImuBias.from_gtsam(self._value_bias(B(k))))  # fmt: skip
        self._states[k] = state
        return state

    def pose(self, k: int) -> FloatArray:
        """(4, 4) the optimized T_L_B of keyframe ``k`` alone (``state`` reads the velocity and bias too)."""
        self._require_committed(k)
        return matrix(self._value_pose(X(k)))

    def pose_covariance(self, k: int) -> FloatArray:
        """6x6 marginal covariance of X(k), GTSAM tangent order (rotation then translation, body frame)."""
        self._require_committed(k)
        return np.asarray(self._isam.marginalCovariance(X(k)), dtype=np.float64)

    def T_ENU_L(self) -> FloatArray | None:
        """The estimator's frame in ENU at ``datum``, once GNSS has aligned (None before, or without GNSS)."""
        return matrix(self._value_pose(E)) if self._enu_committed else None

    def T_ENU_L_covariance(self) -> FloatArray | None:
        """6x6 marginal covariance of T_ENU_L (GTSAM tangent order), once aligned: as of the last update that
        added GNSS factors, the alignment or a loop closure (read-only)."""
        if not self._enu_committed:
            return None
        if self._enu_cov is None:
            self._enu_cov = np.asarray(self._isam.marginalCovariance(E), dtype=np.float64)
            self._enu_cov.flags.writeable = False
        return self._enu_cov

    @property
    def alignment_outliers(self) -> list[int]:
        """Stamps of fixes accepted while aligning ('aligning') and then dropped by the alignment's own
        consistency check: they never entered the graph."""
        return list(self._book.alignment_outliers)

    @property
    def datum(self) -> Datum | None:
        """The ENU datum: configured, or the first usable fix's position."""
        return self._book.datum

    def keyframes(self) -> list[int]:
        """The optimized keyframes, in order."""
        return sorted(self._committed.times_ns)

    def has(self, k: int) -> bool:
        """Is keyframe ``k`` optimized (committed)?"""
        return k in self._committed.times_ns

    @property
    def latest(self) -> int | None:
        """The latest optimized keyframe."""
        return self._committed.last_k

    # ---- helpers ----

    def _require_previous(self, k: int, t_ns: int, imu: Preintegrated) -> int:
        prev = self._book.last_k
        if prev is None:
            raise FusionError(f"keyframe {k}: the smoother is not initialized (call initialize() first)")
        t_prev = self._book.times_ns[prev]
        if k <= prev or t_ns <= t_prev:
            raise FusionError(f"keyframe {k} at {t_ns} ns must come after keyframe {prev} at {t_prev} ns")
        if imu.t0_ns != t_prev or imu.t1_ns != t_ns:
            raise FusionError(f"keyframe {k}: the IMU spans {imu.t0_ns}..{imu.t1_ns} ns, "
                              f"not keyframe {prev} -> {k} ({t_prev}..{t_ns} ns)")  # fmt: skip
        return prev

    def _require_committed(self, k: int) -> None:
        if k not in self._committed.times_ns:
            raise FusionError(f"keyframe {k} is not in the smoother (or not optimized yet: call update())")

    def _insert_state(self, k: int, pose: gtsam.Pose3, vel: FloatArray, bias: gtsam.imuBias.ConstantBias) -> None:
        self._new_values.insert(X(k), pose)
        self._new_values.insert(V(k), np.asarray(vel, dtype=np.float64))
        self._new_values.insert(B(k), bias)

    # A variable's value: its initial guess while pending, else iSAM2's estimate of it alone (asking for the
    # whole estimate would cost O(keyframes) per call).

    def _value_pose(self, key: int) -> gtsam.Pose3:
        return self._new_values.atPose3(key) if self._new_values.exists(key) else self._isam.calculateEstimatePose3(key)

    def _value_vector(self, key: int) -> FloatArray:
        pending = self._new_values.exists(key)
        v = self._new_values.atVector(key) if pending else self._isam.calculateEstimateVector(key)
        return np.asarray(v, dtype=np.float64)

    def pose_value(self, key: int) -> gtsam.Pose3:
        """A Pose3 variable's value (e.g. a map frame added through ``add_factor``)."""
        return self._value_pose(key)

    def scalar(self, key: int) -> float:
        """A scalar variable's value (e.g. a water level added through ``add_factor``)."""
        if self._new_values.exists(key):
            return float(self._new_values.atDouble(key))
        return float(self._isam.calculateEstimateDouble(key))

    def _value_bias(self, key: int) -> gtsam.imuBias.ConstantBias:
        pending = self._new_values.exists(key)
        return self._new_values.atConstantBias(key) if pending else self._isam.calculateEstimateConstantBias(key)

    def _current(self, keys: list[int]) -> gtsam.Values:
        """The current estimate of a few committed variables (poses are x and e keys, the rest vectors)."""
        values = gtsam.Values()
        for key in keys:
            if chr(gtsam.Symbol(key).chr()) in "xe":
                values.insert(key, self._isam.calculateEstimatePose3(key))
            else:
                values.insert(key, self._isam.calculateEstimateVector(key))
        return values
