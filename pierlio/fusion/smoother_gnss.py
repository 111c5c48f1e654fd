"""GNSS in the smoother: each fix screened, moved along its keyframe's motion, buffered until T_ENU_L can be
aligned, then gated against the estimate (or re-acquired after a lockout, fusion/reacquire.py) and added
with the robust kernel; every refusal says why.
"""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import V, X

from pierlio.core.geodesy import Datum
from pierlio.drivers.types import GnssFix
from pierlio.fusion import gnss as g
from pierlio.fusion.alignment import fit_rejecting_outliers, horizontal_baseline
from pierlio.fusion.errors import FusionError
from pierlio.fusion.gating import mahalanobis, threshold
from pierlio.fusion.graph import E, GraphCore
from pierlio.fusion.noise import FloatArray, diagonal, gaussian, matrix, robust
from pierlio.fusion.reacquire import Refused
from pierlio.fusion.records import Buffered


class GnssSmoothing(GraphCore):
    """The GNSS half of ``Smoother``: fixes in, T_ENU_L and its covariance out."""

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

    def T_ENU_L(self) -> FloatArray | None:
        """The estimator's frame in ENU at ``datum``, once GNSS has aligned (None before, or without GNSS)."""
        return matrix(self._value_pose(E)) if self._enu_committed else None

    def T_ENU_L_covariance(self) -> FloatArray | None:
        """6x6 marginal covariance of T_ENU_L (GTSAM tangent order), once aligned: as of the last update that
        added GNSS factors, the alignment or a loop closure (read-only)."""
        if not self._enu_committed:
            return None
        if self._enu_cov is not None:
            return self._enu_cov
        return self._keep_enu_cov(self._isam.marginalCovariance(E))

    def _keep_enu_cov(self, cov: FloatArray) -> FloatArray:
        """T_ENU_L's marginal as a read-only copy, kept until GNSS or a correction changes it."""
        frozen = np.array(cov, dtype=np.float64)
        frozen.flags.writeable = False
        self._enu_cov = frozen
        return frozen

    def screening_covariances(self, k: int) -> tuple[FloatArray, FloatArray] | None:
        """(X(k)'s, T_ENU_L's) 6x6 marginal covariances once aligned (None before): what a fix at keyframe
        ``k`` is screened with before its gate. Where T_ENU_L's must be read afresh (GNSS or a correction
        changed it), both come from the joint of X(k), V(k) and T_ENU_L that the gate then reads too: one
        computation instead of three, in open water at every fix."""
        if not self._enu_committed:
            return None
        self._require_committed(k)
        if self._enu_cov is None:
            joint = self._joint([X(k), V(k), E])
            return joint[:6, :6], self._keep_enu_cov(joint[9:, 9:])
        return np.asarray(self._isam.marginalCovariance(X(k)), dtype=np.float64), self._enu_cov

    @property
    def alignment_outliers(self) -> list[int]:
        """Stamps of fixes accepted while aligning ('aligning') and then dropped by the alignment's own
        consistency check, as of the last update: they never entered the graph."""
        return list(self._committed.alignment_outliers)

    @property
    def awaiting_alignment(self) -> list[int]:
        """Stamps of fixes accepted while aligning and still held, as of the last update: they enter the graph
        only once the boat has moved far enough with good fixes for L to be aligned to ENU."""
        return [b.meas.stamp_ns for b in self._committed.buffer]

    @property
    def datum(self) -> Datum | None:
        """The ENU datum: configured, or the first usable fix's position."""
        return self._book.datum
