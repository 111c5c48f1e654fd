"""The GNSS fixes on their way into the graph: held until the state nearest them is solved, screened, offered.

Every fix offered is decided on once and the decision kept (``decisions``): used, or rejected with a reason. A
fix the smoother's gate took but whose batch then failed is re-labelled, not counted as used; so is a fix held
for the ENU alignment ('aligning') that the alignment then dropped as inconsistent, or that was still held when
its smoother ended (the boat never travelled far enough with good fixes to align): neither entered the graph.
"""

from __future__ import annotations

from collections import Counter, deque
from itertools import pairwise
from typing import Protocol

import numpy as np
import numpy.typing as npt

from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.fusion.gnss import ALIGNING, Decision, fix_covariance
from pierlio.lio.config import GnssUseParams
from pierlio.lio.estimator_types import EstimatorStats

GNSS_BATCH_FAILED = "dropped with its state's failed smoother update"  # a fix the gate took, lost with its batch
LESS_PRECISE = "less precise than the estimate"
ALIGNMENT_OUTLIER = "dropped by the ENU alignment as inconsistent"
NEVER_ALIGNED = "held for an ENU alignment that never came"


class GnssGraph(Protocol):
    """What the feed needs of the smoother (fusion/smoother_gnss.py)."""

    def screening_covariances(self, k: int) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]] | None: ...

    def add_gnss(self, k: int, fix: GnssFix) -> Decision: ...

    @property
    def alignment_outliers(self) -> list[int]: ...

    @property
    def awaiting_alignment(self) -> list[int]: ...


class GnssFeed:
    def __init__(self, params: GnssUseParams, stats: EstimatorStats) -> None:
        self._params, self._stats = params, stats
        self._waiting: deque[GnssFix] = deque()
        self.decisions: list[tuple[GnssFix, bool, str]] = []  # every fix offered to the smoother, in order
        self._states: list[int] = []  # the state each decision's fix was offered at
        self._outliers_seen = 0

    def add(self, fix: GnssFix) -> None:
        self._waiting.append(fix)

    @property
    def waiting(self) -> bool:
        return bool(self._waiting)

    def last_waiting_ns(self) -> int:
        return max(fix.stamp_ns for fix in self._waiting)

    def offer(self, smoother: GnssGraph, until_ns: int, k: int) -> tuple[int, int, str]:
        """Offer the fixes up to ``until_ns`` to the graph at state ``k`` (already solved), each moved along
        its velocity to the fix's time; the smoother's next update takes those it used. Returns (used,
        rejected, the reasons with their counts as ``why:n;...``)."""
        used = rejected = 0
        reasons: Counter[str] = Counter()
        while self._waiting and self._waiting[0].stamp_ns <= until_ns:
            fix = self._waiting.popleft()
            if self._less_precise_than_estimate(smoother, k, fix):
                self._decide(fix, k, False, LESS_PRECISE)
                rejected += 1
                reasons[LESS_PRECISE] += 1
                continue
            decision = smoother.add_gnss(k, fix)
            self._decide(fix, k, decision.used, decision.reason)
            if decision.used:
                used += 1
            else:
                rejected += 1
                reasons[decision.reason] += 1
        self._stats.gnss_used += used
        self._stats.gnss_rejected.update(reasons)
        return used, rejected, ";".join(f"{why}:{n}" for why, n in reasons.items())

    def offer_along(self, smoother: GnssGraph, stamps_ns: list[int]) -> list[tuple[int, int, int, str]]:
        """Offer the waiting fixes to states 0, 1, ... at ``stamps_ns`` (all solved), each to the state nearest
        it; those nearer the last state wait for the next state's batch, as at every state. Per state offered
        at: (state, used, rejected, reasons)."""
        mids = [(a + b) // 2 for a, b in pairwise(stamps_ns)]
        return [(i, *self.offer(smoother, until_ns, i)) for i, until_ns in enumerate(mids)]

    def unuse(self, offered: int) -> None:
        """The fixes offered since decision ``offered`` went down with their failed batch: say so, in the
        decisions and the counts, instead of calling them used."""
        for i in range(offered, len(self.decisions)):
            self._relabel(i, GNSS_BATCH_FAILED)

    def settle(self, smoother: GnssGraph, final: bool) -> list[tuple[int, str]]:
        """Re-label the fixes held for the alignment that never entered ``smoother``'s graph (after a
        successful update): those the alignment dropped, and, when ``final`` (the smoother ends), those still
        held. Returns (the state each was offered at, the new reason)."""
        outliers = smoother.alignment_outliers
        dropped = set(outliers[self._outliers_seen :])
        self._outliers_seen = len(outliers)
        held = set(smoother.awaiting_alignment) if final else set()
        if final:
            self._outliers_seen = 0  # the next smoother's list starts empty
        if not (dropped or held):
            return []
        changed = []
        for i, (fix, used, why) in enumerate(self.decisions):
            if not used or why != ALIGNING:
                continue
            if fix.stamp_ns in dropped or fix.stamp_ns in held:
                reason = ALIGNMENT_OUTLIER if fix.stamp_ns in dropped else NEVER_ALIGNED
                self._relabel(i, reason)
                changed.append((self._states[i], reason))
        return changed

    def _decide(self, fix: GnssFix, k: int, used: bool, why: str) -> None:
        self.decisions.append((fix, used, why))
        self._states.append(k)

    def _relabel(self, i: int, reason: str) -> None:
        fix, used, _ = self.decisions[i]
        if used:
            self.decisions[i] = (fix, False, reason)
            self._stats.gnss_used -= 1
            self._stats.gnss_rejected[reason] += 1

    def _less_precise_than_estimate(self, smoother: GnssGraph, k: int, fix: GnssFix) -> bool:
        """Once GNSS has aligned L to ENU: is the fix's claimed sigma many times the estimate's own?"""
        if fix.quality == FixQuality.NO_FIX:
            return False  # the smoother refuses it with its own reason
        cov = fix_covariance(fix)
        if cov is None:
            return False  # likewise
        covariances = smoother.screening_covariances(k)
        if covariances is None:
            return False  # still aligning: the alignment screens its fixes itself
        pose_cov, enu_cov = covariances
        fix_sigma = float(np.sqrt(np.max(np.linalg.eigvalsh(cov[:2, :2]))))
        pose = pose_cov[3:, 3:]
        est_var = float(np.max(np.linalg.eigvalsh(pose))) + float(np.max(np.linalg.eigvalsh(enu_cov[3:, 3:])))
        p = self._params
        est_sigma = max(float(np.sqrt(max(est_var, 0.0))), p.estimate_sigma_floor_m)
        return fix_sigma > p.max_sigma_ratio * est_sigma
