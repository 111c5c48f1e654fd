"""The smoother's plumbing: what is pending for iSAM2, iSAM2 itself (a relinearization threshold per kind of
variable), the Python-side bookkeeping, and reading single variables back. ``Smoother`` (smoother.py) builds
and solves the graph on it, through ``GnssSmoothing`` (smoother_gnss.py), which adds the GNSS fixes.
"""

from __future__ import annotations

import gtsam
import numpy as np
import numpy.typing as npt
from gtsam.symbol_shorthand import B, V, X

from pierlio.fusion.errors import FusionError, describe_gtsam_error
from pierlio.fusion.gating import joint_covariance
from pierlio.fusion.noise import FloatArray, check_vector
from pierlio.fusion.params import FusionParams
from pierlio.fusion.reacquire import Reacquisition
from pierlio.fusion.records import Book, KeyframeState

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


class GraphCore:
    """The state every layer of the smoother shares. ``p_B_antenna`` is the GNSS antenna in base_link."""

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
        # Joint marginal covariances read since the last update, by their keys in order: a fix's screening
        # and its gate read the same one.
        self._joints: dict[tuple[int, ...], FloatArray] = {}
        # Every variable from one full back-substitution, read instead of iSAM2's own until the next update
        # (``solve_fully``).
        self._full: gtsam.Values | None = None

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
        gauss_newton = gtsam.ISAM2GaussNewtonParams()
        gauss_newton.setWildfireThreshold(sp.wildfire_threshold)
        isam_params.setOptimizationParams(gauss_newton)
        return gtsam.ISAM2(isam_params)

    def _joint(self, keys: list[int]) -> FloatArray:
        """The joint marginal covariance of ``keys`` in that order, as of the last update (read-only)."""
        cached = self._joints.get(tuple(keys))
        if cached is None:
            cached = joint_covariance(self._isam, keys)
            cached.flags.writeable = False
            self._joints[tuple(keys)] = cached
        return cached

    def _require_committed(self, k: int) -> None:
        if k not in self._committed.times_ns:
            raise FusionError(f"keyframe {k} is not in the smoother (or not optimized yet: call update())")

    def _insert_state(self, k: int, pose: gtsam.Pose3, vel: FloatArray, bias: gtsam.imuBias.ConstantBias) -> None:
        self._new_values.insert(X(k), pose)
        self._new_values.insert(V(k), np.asarray(vel, dtype=np.float64))
        self._new_values.insert(B(k), bias)

    def solve_fully(self) -> None:
        """Read every variable from one full back-substitution until the next ``update``. iSAM2's own stops
        below a clique whose solution changed by less than ``wildfire_threshold``, so an older state's estimate
        can lag behind, and the lag can build up over updates. The latest state is always solved; a read-out
        of the whole trajectory (the end of a run) wants every state exact. Costs one pass over the Bayes
        tree. Variables still pending read as their initial guesses, as before. (GTSAM's call also refreshes
        iSAM2's own solution; the reads here do not rely on that.)"""
        try:
            full = self._isam.calculateBestEstimate()
        except (RuntimeError, ValueError) as err:
            raise FusionError(f"the full back-substitution failed: {describe_gtsam_error(err)}") from err
        self._full = full
        self._states.clear()

    # A variable's value: its initial guess while pending, else the full solve's after ``solve_fully``, else
    # iSAM2's estimate of it alone (asking for the whole estimate would cost O(keyframes) per call).

    def _held(self, key: int) -> gtsam.Values | None:
        """The values ``key`` is read from: the pending ones, the full solve, or None (iSAM2's estimate)."""
        return self._new_values if self._new_values.exists(key) else self._full

    def _value_pose(self, key: int) -> gtsam.Pose3:
        held = self._held(key)
        return held.atPose3(key) if held is not None else self._isam.calculateEstimatePose3(key)

    def _value_vector(self, key: int) -> FloatArray:
        held = self._held(key)
        v = held.atVector(key) if held is not None else self._isam.calculateEstimateVector(key)
        return np.asarray(v, dtype=np.float64)

    def pose_value(self, key: int) -> gtsam.Pose3:
        """A Pose3 variable's value (e.g. a map frame added through ``add_factor``)."""
        return self._value_pose(key)

    def scalar(self, key: int) -> float:
        """A scalar variable's value (e.g. a water level added through ``add_factor``)."""
        held = self._held(key)
        return float(held.atDouble(key) if held is not None else self._isam.calculateEstimateDouble(key))

    def _value_bias(self, key: int) -> gtsam.imuBias.ConstantBias:
        held = self._held(key)
        return held.atConstantBias(key) if held is not None else self._isam.calculateEstimateConstantBias(key)

    def _current(self, keys: list[int]) -> gtsam.Values:
        """The current estimate of a few committed variables (poses are x and e keys, the rest vectors)."""
        values = gtsam.Values()
        for key in keys:
            if chr(gtsam.Symbol(key).chr()) in "xe":
                values.insert(key, self._value_pose(key))
            else:
                values.insert(key, self._value_vector(key))
        return values
