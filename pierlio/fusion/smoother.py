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

from pierlio.fusion import gnss as g
from pierlio.fusion.errors import FusionError, describe_gtsam_error
from pierlio.fusion.gating import mahalanobis, threshold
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
from pierlio.fusion.params import InitialPriorSigmas
from pierlio.fusion.preintegration import ImuBias, Preintegrated
from pierlio.fusion.records import KeyframeState
from pierlio.fusion.smoother_gnss import GnssSmoothing

RelativePose = tuple[int, npt.ArrayLike, npt.ArrayLike]  # (k_from, T_from_to 4x4, cov6 rot-then-trans)
PosePrior = tuple[npt.ArrayLike, npt.ArrayLike]  # (T_L_B 4x4, cov6 rot-then-trans)


class Smoother(GnssSmoothing):
    """Keyframe states in L, estimated by iSAM2. ``p_B_antenna`` is the GNSS antenna in base_link."""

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

    # ---- solving ----

    def update(self) -> None:
        """Hand the pending factors and values to iSAM2 (no-op when nothing is pending)."""
        if self._new_factors.size() == 0 and self._new_values.size() == 0:
            self._committed = self._book.copy()  # fixes may have been buffered for the alignment
            return
        self._states.clear()
        self._joints.clear()
        self._full = None
        try:
            self._isam.update(self._new_factors, self._new_values)
            if self._correction:
                self._iterate()
            latest = self._check_finite()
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
        if latest is not None:
            self._cache_state(*latest)  # read once: the caller asks for the latest state next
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
        self._joints.clear()
        self._full = None
        if theta is not None:
            try:
                self._isam.update(self._graph, theta)
            except (RuntimeError, ValueError, IndexError) as err:  # the committed graph solved before
                why = describe_gtsam_error(err)
                raise FusionError(f"the smoother could not be rebuilt after a failure: {why}") from err

    def _check_finite(self) -> tuple[int, FloatArray] | None:
        """(k, T_L_B) of the latest keyframe, checked finite (None before the first)."""
        k = self._book.last_k
        if k is None:
            return None
        T_L_B = matrix(self._isam.calculateEstimatePose3(X(k)))
        if not np.all(np.isfinite(T_L_B)):
            raise FusionError(f"the estimate of keyframe {k} is not finite")
        return k, T_L_B

    # ---- reading the estimate ----

    def state(self, k: int) -> KeyframeState:
        """The optimized state of keyframe ``k`` (as of the last ``update``)."""
        cached = self._states.get(k)
        if cached is not None:
            return cached
        self._require_committed(k)
        return self._cache_state(k, matrix(self._value_pose(X(k))))

    def _cache_state(self, k: int, T_L_B: FloatArray) -> KeyframeState:
        v_L = self._value_vector(V(k))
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
