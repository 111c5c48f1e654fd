"""IMU-rate odometry off the estimator's thread: the latest optimized state carried through each new IMU sample.

The estimator hands over its latest optimized state (t, T_L_B, v_L, bias) after every scan (``rebase``); the
thread receiving the IMU calls ``on_imu`` with every sample and gets the pose at that sample at once, whatever
the estimator is doing. The model is the estimator's own (``Strapdown``, as in ``Estimator.latest_pose``):
trapezoid body rate, acceleration linear between knots, lever-arm terms from the rate's finite-difference
derivative. A re-base replays the buffered samples after the state's time with ``Strapdown.propagate``; each
later sample is one incremental step from the running state, never a re-propagation from the optimized one.

The derivative of the body rate at the newest knot is one-sided until the next sample arrives and central
after (``np.gradient`` over the whole span, as the batch computes it), so a step also redoes the previous
interval with the corrected acceleration: the running state then equals the batch propagation to rounding.

Threading: one lock guards the sample buffer and the running state; only copies and reference swaps happen
under it. The numerical work runs outside; a result is installed only if the state it started from is still
the current one (a re-base landing meanwhile makes the sample's step start again from the new state).
"""

from __future__ import annotations

import bisect
import math
import threading
from dataclasses import dataclass, replace

import numpy as np

from pierlio.core.errors import NavError
from pierlio.drivers.types import ImuSample
from pierlio.fusion.preintegration import ImuBias
from pierlio.lio import so3
from pierlio.lio.estimator import Estimator
from pierlio.lio.imu_buffer import ImuArrays
from pierlio.lio.propagation import NavState, Strapdown

FloatArray = np.ndarray
DEFAULT_RETAIN_NS = 5_000_000_000  # samples kept before the first state arrives (the first replay's span)
MAX_RETAIN_NS = 30_000_000_000  # never more, even if the estimator stalls (its next state then fails to replay)
_ATTEMPTS = 4  # a sample's step restarts at most this often when re-bases keep landing meanwhile


@dataclass(frozen=True, slots=True)
class BaseState:
    """An optimized state as the estimator produced it (copies: the estimator may move on)."""

    t_ns: int
    T_L_B: FloatArray
    v_L: FloatArray
    bias: ImuBias


@dataclass(frozen=True, slots=True)
class Propagated:
    """The pose at one IMU sample: what /odometry/imu and odom -> base_link publish."""

    t_ns: int
    T_L_B: FloatArray
    v_L: FloatArray
    state_age_ns: int  # how far past the optimized state it was carried (grows while the estimator lags)


@dataclass(frozen=True, slots=True)
class _Sample:
    seq: int
    t_ns: int
    gyro_I: FloatArray
    accel_I: FloatArray


@dataclass(frozen=True, slots=True)
class _Knot:
    """One propagation knot: the state there, the bias-corrected rate and specific force in B, the
    acceleration in L (provisional at the newest knot: its rate derivative is still one-sided)."""

    seq: int  # the IMU sample at this knot, -1 for the optimized state's own instant
    t_ns: int
    R_L_B: FloatArray
    p_L: FloatArray
    v_L: FloatArray
    omega_B: FloatArray
    f_B: FloatArray  # lever-arm terms not removed
    a_L: FloatArray


@dataclass(frozen=True, slots=True)
class _Track:
    """The running state from one base: ``last`` the newest knot, ``prev`` the one before (None until the
    first sample after the base's time was propagated). ``failed`` when the base could not be propagated."""

    base: BaseState
    prev: _Knot | None = None
    last: _Knot | None = None
    failed: str = ""


def optimized_state(est: Estimator) -> BaseState | None:
    """The estimator's latest optimized state with its bias, copied; None before initialization."""
    s = est.latest_state()
    if s is None:
        return None
    T = np.array(s.T_L_B, dtype=np.float64)
    bias = ImuBias(np.array(s.bias.accel_m_s2, dtype=np.float64), np.array(s.bias.gyro_rad_s, dtype=np.float64))
    return BaseState(int(s.t_ns), T, np.array(s.v_L, dtype=np.float64), bias)


class FastOdometry:
    """Feed every IMU sample (``on_imu``, one producer thread) and each new optimized state (``rebase``)."""

    def __init__(self, T_B_imu: FloatArray, retain_ns: int = DEFAULT_RETAIN_NS) -> None:
        self.strapdown = Strapdown(T_B_imu)
        self._lever = bool(np.any(self.strapdown.p_B_imu))
        self._retain_ns = retain_ns
        self._lock = threading.Lock()
        self._samples: list[_Sample] = []
        self._seq = 0
        self._track: _Track | None = None
        self.rebases = 0
        self.dropped = 0  # samples not after the newest one, or not finite (the estimator's buffer drops them too)
        self.last_failure = ""

    # ---- the two inputs ----------------------------------------------------------------------------------

    def on_imu(self, sample: ImuSample) -> Propagated | None:
        """The pose at this sample, or None (no state yet, the sample dropped, or the base not propagatable)."""
        values = (*sample.angular_velocity_rad_s, *sample.linear_acceleration_m_s2)
        if not all(math.isfinite(v) for v in values):
            self.dropped += 1
            return None
        gyro = np.array(sample.angular_velocity_rad_s, dtype=np.float64)
        accel = np.array(sample.linear_acceleration_m_s2, dtype=np.float64)
        with self._lock:
            if self._samples and sample.stamp_ns <= self._samples[-1].t_ns:
                self.dropped += 1
                return None
            self._samples.append(_Sample(self._seq, int(sample.stamp_ns), gyro, accel))
            self._seq += 1
        for _ in range(_ATTEMPTS):
            with self._lock:
                track = self._track
                todo = self._todo(track)
            if track is None:
                return None
            moved = self._advance(track, todo)
            with self._lock:
                if self._track is track:
                    self._track = moved
                    self._trim()
                    return _pose(moved)
        return None

    def rebase(self, state: BaseState) -> None:
        """A new optimized state: replay the buffered samples after its time, then carry on from there."""
        with self._lock:
            todo = self._todo(_Track(state))
        moved = self._advance(_Track(state), todo)
        with self._lock:
            self._track = moved  # the IMU thread, if it was stepping the old track, restarts from this one
            self.rebases += 1
            self._trim()

    def reset(self) -> None:
        """Forget the state (the estimator failed): nothing is published until the next ``rebase``."""
        with self._lock:
            self._track = None

    def latest(self) -> Propagated | None:
        with self._lock:
            track = self._track
        return None if track is None else _pose(track)

    # ---- under the lock ----------------------------------------------------------------------------------

    def _todo(self, track: _Track | None) -> list[_Sample]:
        """The samples a track still has to go through: after its newest knot, or for a fresh base from the
        last one at or before its time (the interpolation anchor) on."""
        if track is None or track.failed or not self._samples:
            return []
        first = self._samples[0].seq
        if track.last is not None:
            return self._samples[max(track.last.seq + 1 - first, 0) :]
        return self._samples[max(self._at_or_before(track.base.t_ns), 0) :]

    def _at_or_before(self, t_ns: int) -> int:
        """Index of the last sample at or before ``t_ns`` (-1 when none is)."""
        return bisect.bisect_right(self._samples, t_ns, key=_stamp) - 1

    def _trim(self) -> None:
        """Drop samples no replay can need: before the current base's anchor, or older than the retention."""
        samples = self._samples
        if not samples:
            return
        newest = samples[-1].t_ns
        limit = newest - (self._retain_ns if self._track is None else MAX_RETAIN_NS)
        if self._track is not None:
            limit = max(limit, min(self._track.base.t_ns, newest))
        cut = max(self._at_or_before(limit), 0)  # the anchor at or before the limit stays
        if cut > 64 or (cut and len(samples) > 4096):  # amortized: a list head deletion copies the rest
            del samples[:cut]

    # ---- outside the lock --------------------------------------------------------------------------------

    def _advance(self, track: _Track, todo: list[_Sample]) -> _Track:
        if track.failed or not todo:
            return track
        if track.last is None:
            return self._replay(track, todo)
        for sample in todo:
            track = self._step(track, sample)
        return track

    def _replay(self, track: _Track, todo: list[_Sample]) -> _Track:
        """The batch propagation from the base through ``todo`` (what latest_pose computes), kept as two knots."""
        base = track.base
        end_ns = todo[-1].t_ns
        if end_ns <= base.t_ns:
            return track  # no sample after the state's time yet
        arrays = ImuArrays(np.array([s.t_ns for s in todo], dtype=np.int64), np.array([s.gyro_I for s in todo]),
                           np.array([s.accel_I for s in todo]))  # fmt: skip
        nav = NavState(base.t_ns, base.T_L_B[:3, :3], base.T_L_B[:3, 3], base.v_L)
        try:
            traj = self.strapdown.propagate(nav, base.bias, arrays, end_ns)
        except NavError as err:
            self.last_failure = str(err)
            return replace(track, failed=str(err))
        knots = traj.knots_ns
        t_prev = int(knots[-2])
        prev_seq = next((s.seq for s in todo if s.t_ns == t_prev), -1)
        accel_prev = np.array([np.interp(t_prev, arrays.stamp_ns, arrays.accel_m_s2[:, i]) for i in range(3)])
        R_B_imu = self.strapdown.R_B_imu
        prev = _Knot(prev_seq, t_prev, traj.R_L_B[-2], traj.p_L[-2], traj.v_L[-2], traj.omega_B[-2],
                     R_B_imu @ (accel_prev - base.bias.accel_m_s2), traj.a_L[-2])  # fmt: skip
        last = _Knot(todo[-1].seq, end_ns, traj.R_L_B[-1], traj.p_L[-1], traj.v_L[-1], traj.omega_B[-1],
                     R_B_imu @ (todo[-1].accel_I - base.bias.accel_m_s2), traj.a_L[-1])  # fmt: skip
        return replace(track, prev=prev, last=last)

    def _step(self, track: _Track, sample: _Sample) -> _Track:
        """One more knot; the previous newest one gets its central rate derivative (and its interval redone)."""
        prev, last = track.prev, track.last
        assert prev is not None and last is not None
        sd, bias = self.strapdown, track.base.bias
        omega = sd.R_B_imu @ (sample.gyro_I - bias.gyro_rad_s)
        f_B = sd.R_B_imu @ (sample.accel_I - bias.accel_m_s2)
        h0, h1 = (last.t_ns - prev.t_ns) / 1e9, (sample.t_ns - last.t_ns) / 1e9
        if self._lever:
            alpha_last = _central(prev.omega_B, last.omega_B, omega, h0, h1)
            a_last = self._accel_L(last.R_L_B, last.f_B, alpha_last, last.omega_B)
            v_last, p_last = _interval(prev.v_L, prev.p_L, prev.a_L, a_last, h0)
            last = replace(last, v_L=v_last, p_L=p_last, a_L=a_last)
        R = last.R_L_B @ so3.exp_so3((last.omega_B + omega) / 2 * h1)
        a = self._accel_L(R, f_B, (omega - last.omega_B) / h1, omega)
        v, p = _interval(last.v_L, last.p_L, last.a_L, a, h1)
        return replace(track, prev=last, last=_Knot(sample.seq, sample.t_ns, R, p, v, omega, f_B, a))

    def _accel_L(self, R_L_B: FloatArray, f_B: FloatArray, alpha_B: FloatArray, omega_B: FloatArray) -> FloatArray:
        """The base frame's acceleration in L: the specific force moved to B's origin, rotated, plus gravity."""
        if self._lever:
            r = self.strapdown.p_B_imu
            f_B = f_B - (np.cross(alpha_B, r) + np.cross(omega_B, np.cross(omega_B, r)))
        return np.asarray(R_L_B @ f_B + self.strapdown.gravity_L, dtype=np.float64)


def _central(w0: FloatArray, w1: FloatArray, w2: FloatArray, h0: float, h1: float) -> FloatArray:
    """The second-order derivative at the middle of three unevenly spaced values (np.gradient's interior)."""
    return np.asarray((-h1 / (h0 * (h0 + h1))) * w0 + ((h1 - h0) / (h0 * h1)) * w1 + (h0 / (h1 * (h0 + h1))) * w2)


def _interval(
    v0: FloatArray, p0: FloatArray, a0: FloatArray, a1: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray]:
    """Velocity and position after ``dt`` for an acceleration linear from a0 to a1 (exact integrals)."""
    return v0 + (a0 + a1) / 2 * dt, p0 + v0 * dt + (2 * a0 + a1) * dt * dt / 6


def _stamp(sample: _Sample) -> int:
    return sample.t_ns


def _pose(track: _Track) -> Propagated | None:
    last = track.last
    if track.failed or last is None:
        return None
    return Propagated(last.t_ns, so3.transform(last.R_L_B, last.p_L), last.v_L, last.t_ns - track.base.t_ns)
