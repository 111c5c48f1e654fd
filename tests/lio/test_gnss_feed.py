"""The GNSS feed's bookkeeping: what it reports as used is what entered the graph."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.fusion.gnss import ACCEPTED, ALIGNING, Decision
from pierlio.lio.config import GnssUseParams
from pierlio.lio.estimator_types import EstimatorStats
from pierlio.lio.gnss_feed import ALIGNMENT_OUTLIER, NEVER_ALIGNED, GnssFeed

FloatArray = npt.NDArray[np.float64]
_COV = ((1e-4, 0.0, 0.0), (0.0, 1e-4, 0.0), (0.0, 0.0, 4e-4))


@dataclass
class _AligningSmoother:
    """The smoother's side of the feed's protocol, scripted: each fix is held for the alignment until
    ``aligned_from`` (then accepted); the alignment dropped ``outliers`` and still holds ``held``."""

    aligned_from: int
    outliers: list[int] = field(default_factory=list)
    held: list[int] = field(default_factory=list)

    def screening_covariances(self, k: int) -> tuple[FloatArray, FloatArray] | None:
        return None  # not aligned: the feed leaves the screening to the alignment

    def add_gnss(self, k: int, fix: GnssFix) -> Decision:
        return Decision(True, ALIGNING if fix.stamp_ns < self.aligned_from else ACCEPTED)

    @property
    def alignment_outliers(self) -> list[int]:
        return list(self.outliers)

    @property
    def awaiting_alignment(self) -> list[int]:
        return list(self.held)


def _fixes(stamps: range) -> Iterator[GnssFix]:
    for t in stamps:
        yield GnssFix(t, 36.0, 127.0, 10.0, FixQuality.RTK_FIXED, 20, _COV)


def test_fixes_the_alignment_dropped_or_never_took_are_relabelled_once() -> None:
    stats = EstimatorStats()
    feed = GnssFeed(GnssUseParams(), stats)
    smoother = _AligningSmoother(aligned_from=50)
    for fix in _fixes(range(0, 100, 10)):
        feed.add(fix)
    feed.offer(smoother, 40, k=3)
    feed.offer(smoother, 100, k=4)
    assert stats.gnss_used == 10

    smoother.outliers = [10, 30]
    assert sorted(feed.settle(smoother, final=False)) == [(3, ALIGNMENT_OUTLIER), (3, ALIGNMENT_OUTLIER)]
    assert feed.settle(smoother, final=False) == []  # each outlier once
    smoother.held = [40]  # the alignment never completed for this one: only said when the smoother ends
    assert feed.settle(smoother, final=False) == []
    assert feed.settle(smoother, final=True) == [(3, NEVER_ALIGNED)]

    why = {fix.stamp_ns: (used, reason) for fix, used, reason in feed.decisions}
    assert why[10] == why[30] == (False, ALIGNMENT_OUTLIER) and why[40] == (False, NEVER_ALIGNED)
    assert why[0] == why[20] == (True, ALIGNING) and why[50] == (True, ACCEPTED)  # in the graph
    assert stats.gnss_used == 7
    assert stats.gnss_rejected == {ALIGNMENT_OUTLIER: 2, NEVER_ALIGNED: 1}
