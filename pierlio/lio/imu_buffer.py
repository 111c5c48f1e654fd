"""A time-ordered IMU buffer held as arrays: what propagation and preintegration read between two instants.

The buffer never reorders history: a sample older than the newest one is dropped and counted, as is a
repeated stamp or a non-finite reading, so that every consumer sees the same strictly increasing series.
A step longer than ``gap_periods`` nominal periods is recorded as a gap (the caller decides whether the
IMU can bridge it). The nominal period is configured, or estimated as the median of the first intervals.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pierlio.core.errors import ConfigError
from pierlio.drivers.types import ImuSample

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_PERIOD_ESTIMATE_INTERVALS = 16  # intervals whose median sets the nominal period when none is configured


@dataclass(frozen=True, slots=True)
class ImuArrays:
    """Consecutive IMU samples in the IMU frame (copies: safe to keep)."""

    stamp_ns: IntArray  # (n,) strictly increasing
    gyro_rad_s: FloatArray  # (n, 3)
    accel_m_s2: FloatArray  # (n, 3) specific force, gravity included

    def __len__(self) -> int:
        return int(self.stamp_ns.shape[0])

    @property
    def max_step_ns(self) -> int:
        """The longest interval between consecutive samples (0 with fewer than two)."""
        return int(np.max(np.diff(self.stamp_ns))) if len(self) > 1 else 0


@dataclass(frozen=True, slots=True)
class ImuGap:
    """No sample arrived between ``after_ns`` (the last before the gap) and ``before_ns`` (the first after)."""

    after_ns: int
    before_ns: int

    @property
    def duration_ns(self) -> int:
        return self.before_ns - self.after_ns


@dataclass
class ImuBufferStats:
    """What the buffer kept and why it dropped the rest."""

    accepted: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    non_finite: int = 0
    trimmed: int = 0
    gaps: list[ImuGap] = field(default_factory=list)

    @property
    def dropped(self) -> int:
        return self.duplicates + self.out_of_order + self.non_finite


class ImuBuffer:
    """Append samples in arrival order; read any span as arrays; trim what no consumer needs any more."""

    def __init__(self, period_ns: int | None = None, gap_periods: float = 5.0, initial_capacity: int = 4096) -> None:
        if period_ns is not None and period_ns <= 0:
            raise ConfigError(f"IMU period must be positive, got {period_ns} ns")
        if not gap_periods > 1.0:
            raise ConfigError(f"gap_periods must exceed 1, got {gap_periods}")
        self._period_ns = period_ns
        self._gap_periods = gap_periods
        capacity = max(int(initial_capacity), 16)
        self._t = np.zeros(capacity, dtype=np.int64)
        self._w = np.zeros((capacity, 3))
        self._f = np.zeros((capacity, 3))
        self._start = 0
        self._end = 0
        self._last_ns: int | None = None  # the newest stamp as a Python int: read on every sample
        self.stats = ImuBufferStats()

    def __len__(self) -> int:
        return self._end - self._start

    @property
    def period_ns(self) -> int | None:
        """The nominal sample period: configured, or estimated once enough samples arrived (else None)."""
        return self._period_ns

    @property
    def first_ns(self) -> int | None:
        return int(self._t[self._start]) if len(self) else None

    @property
    def last_ns(self) -> int | None:
        return self._last_ns

    def append(self, sample: ImuSample) -> bool:
        """Add one sample; False when it was dropped (duplicate, out of order or not finite)."""
        return self.append_values(sample.stamp_ns, sample.angular_velocity_rad_s, sample.linear_acceleration_m_s2)

    def extend(self, samples: Iterable[ImuSample]) -> int:
        """Add samples in order; returns how many were kept."""
        return sum(self.append(s) for s in samples)

    def append_values(self, stamp_ns: int, gyro_rad_s: Sequence[float], accel_m_s2: Sequence[float]) -> bool:
        """Add one reading given as plain values (the same rules as ``append``)."""
        # One sum first (a NaN or an infinity anywhere makes it non-finite); the values one by one only then,
        # as six finite values can also overflow their sum.
        if not math.isfinite(sum(gyro_rad_s) + sum(accel_m_s2)) and not all(
            math.isfinite(v) for v in (*gyro_rad_s, *accel_m_s2)
        ):
            self.stats.non_finite += 1
            return False
        last = self._last_ns
        if last is not None and stamp_ns <= last:
            if stamp_ns == last:
                self.stats.duplicates += 1
            else:
                self.stats.out_of_order += 1
            return False
        if self._end == self._t.shape[0]:
            self._make_room()
        i = self._end
        self._t[i] = stamp_ns
        self._w[i] = gyro_rad_s
        self._f[i] = accel_m_s2
        self._end += 1
        self._last_ns = int(stamp_ns)
        self.stats.accepted += 1
        if last is not None:
            self._check_gap(last, stamp_ns)
        return True

    def between(self, t0_ns: int, t1_ns: int) -> ImuArrays:
        """The samples covering [t0, t1]: those inside, plus the last one at or before t0 and the first one at
        or after t1 when the buffer has them (so an integrator can interpolate at both ends)."""
        t = self._t[self._start : self._end]
        i0 = max(int(np.searchsorted(t, t0_ns, side="right")) - 1, 0)
        i1 = min(int(np.searchsorted(t, t1_ns, side="left")) + 1, t.shape[0])
        s, e = self._start + i0, self._start + max(i1, i0)
        return ImuArrays(self._t[s:e].copy(), self._w[s:e].copy(), self._f[s:e].copy())

    def gaps_between(self, t0_ns: int, t1_ns: int) -> list[ImuGap]:
        """The recorded gaps that overlap [t0, t1]."""
        return [g for g in self.stats.gaps if g.before_ns > t0_ns and g.after_ns < t1_ns]

    def trim_before(self, t_ns: int) -> int:
        """Forget samples older than ``t_ns``, keeping the last one at or before it (the interpolation anchor);
        returns how many were dropped. Gaps that ended before the kept history go too."""
        t = self._t[self._start : self._end]
        keep_from = max(int(np.searchsorted(t, t_ns, side="right")) - 1, 0)
        self._start += keep_from
        self.stats.trimmed += keep_from
        first = self.first_ns
        if first is not None:
            self.stats.gaps = [g for g in self.stats.gaps if g.before_ns > first]
        return keep_from

    def _check_gap(self, previous_ns: int, stamp_ns: int) -> None:
        if self._period_ns is None:
            self._estimate_period()
            return
        if stamp_ns - previous_ns > self._gap_periods * self._period_ns:
            self.stats.gaps.append(ImuGap(previous_ns, stamp_ns))

    def _estimate_period(self) -> None:
        """Once enough intervals arrived, fix the period and look back for gaps among them."""
        t = self._t[self._start : self._end]
        if t.shape[0] <= _PERIOD_ESTIMATE_INTERVALS:
            return
        steps = np.diff(t)
        self._period_ns = int(np.median(steps))
        for i in np.flatnonzero(steps > self._gap_periods * self._period_ns).tolist():
            self.stats.gaps.append(ImuGap(int(t[i]), int(t[i + 1])))

    def _make_room(self) -> None:
        """Compact when the trimmed head frees at least half; otherwise double the capacity."""
        n = len(self)
        capacity = self._t.shape[0]
        if self._start >= capacity // 2:
            new_t, new_w, new_f = self._t, self._w, self._f
        else:
            new_t = np.zeros(2 * capacity, dtype=np.int64)
            new_w, new_f = np.zeros((2 * capacity, 3)), np.zeros((2 * capacity, 3))
        new_t[:n] = self._t[self._start : self._end]
        new_w[:n] = self._w[self._start : self._end]
        new_f[:n] = self._f[self._start : self._end]
        self._t, self._w, self._f = new_t, new_w, new_f
        self._start, self._end = 0, n
