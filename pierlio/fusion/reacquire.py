"""Re-acquiring GNSS after a lockout: precise fixes the gate keeps refusing, that agree with one another.

The chi-square gate judges a fix against the estimate and the estimate's own covariance. When that
covariance is overconfident (registrations that claim more than they know, as beside a lone quay wall
in beam seas), the estimate drifts past what it admits, every fix after that lands outside the gate,
and GNSS is never used again: LIO-SAM's users report it as "GPS never used". On a simulated open-sea
square in beam seas the gate refused every RTK fixed fix from 44 s to the end (the innovation's
Mahalanobis distance growing from 4 to 10): the ENU error was 0.197 m RMS and 0.37 m at worst.

A lockout is told apart from a corrupted receiver by two things: only fixes of the configured quality
(RTK fixed: integer ambiguities, centimetres) count as evidence, and their innovations (fix minus estimate)
must agree with each other within the fixes' covariances plus the odometry's drift over the window
(``slack_m``). A drifting estimate moves its innovations slowly; multipath moves them by metres between
spells. After ``after_s`` of such refused fixes, the ones that still agree are used (with the factor's
robust kernel) until a fix passes the gate on its own again, which ends the lockout.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from pierlio.core.timebase import NS_PER_S
from pierlio.drivers.types import FixQuality
from pierlio.fusion.gating import threshold
from pierlio.fusion.noise import FloatArray


@dataclass(frozen=True, slots=True)
class Refused:
    """One fix the gate refused: its stamp, its innovation z - h(x) in ENU and its covariance."""

    stamp_ns: int
    innovation_m: FloatArray  # (3,)
    cov_m2: FloatArray  # (3, 3)


def agree(refused: list[Refused], slack_m: float, probability: float) -> bool:
    """Do the innovations share one offset, within their covariances plus ``slack_m`` (per axis)?

    The weighted mean offset is removed, and the rest is chi-square tested with 3 (n - 1) degrees of
    freedom at ``probability``."""
    if len(refused) < 2:
        return False
    r = np.array([f.innovation_m for f in refused])
    weights = np.linalg.inv(np.array([f.cov_m2 for f in refused]) + slack_m**2 * np.eye(3))
    mean = np.linalg.solve(weights.sum(axis=0), np.einsum("nij,nj->i", weights, r))
    d = r - mean
    chi2 = float(np.einsum("ni,nij,nj->", d, weights, d))
    return chi2 <= threshold(probability, 3 * (len(refused) - 1)) ** 2


class Reacquisition:
    """The current run of refused fixes. ``after_s`` None: never re-acquire (the gate alone decides)."""

    def __init__(self, after_s: float | None, min_quality: FixQuality, slack_m: float, probability: float) -> None:
        self.after_s = after_s
        self.min_quality = min_quality
        self.slack_m = slack_m
        self.probability = probability
        self._run: deque[Refused] = deque()
        self._run_start_ns: int | None = None

    def passed(self) -> None:
        """A fix passed the gate: the estimate and GNSS agree, no lockout."""
        self._restart()

    def _restart(self) -> None:
        self._run.clear()
        self._run_start_ns = None

    def refused(self, quality: FixQuality, fix: Refused) -> bool:
        """A fix the gate refused: should it be used anyway, as the estimate is what drifted?"""
        if self.after_s is None:
            return False
        if quality < self.min_quality:
            self._restart()  # less precise fixes are no evidence, and break the run
            return False
        window_ns = round(self.after_s * NS_PER_S)
        if self._run and fix.stamp_ns - self._run[-1].stamp_ns > window_ns // 2:
            self._restart()  # a silence (no fix, or only screened-out ones) in between: start over
        if self._run_start_ns is None:
            self._run_start_ns = fix.stamp_ns
        self._run.append(fix)
        while self._run and self._run[0].stamp_ns < fix.stamp_ns - window_ns:
            self._run.popleft()
        if fix.stamp_ns - self._run_start_ns < window_ns:
            return False
        return agree(list(self._run), self.slack_m, self.probability)
