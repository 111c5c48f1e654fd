"""GNSS after a lockout: when the estimate has drifted past what its covariance admits, precise fixes that
agree with one another are used again after a few seconds; fixes that jump about, or are less precise,
never are."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, fields

import numpy as np
import pytest

from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.fusion.gnss import REACQUIRED
from pierlio.fusion.reacquire import Reacquisition, Refused, agree
from tests.fusion.synthetic import Result, Run, estimate, exp_se3, gnss_params, make_run

COV_1CM = np.diag([1e-4, 1e-4, 4e-4])
S = 1_000_000_000
OUTAGE_S = (15.0, 25.0)  # no fixes; meanwhile the LiDAR drifts
DRIFT_M_PER_KEYFRAME = 0.004  # along the body's x, while each factor still claims 5 mm: 0.4 m over the outage


def _refused(t_s: float, offset: tuple[float, float, float], seed: int = 0) -> Refused:
    noise = np.random.default_rng(seed).standard_normal(3) * [0.01, 0.01, 0.02]
    return Refused(round(t_s * S), np.asarray(offset) + noise, COV_1CM)


def test_innovations_that_share_an_offset_agree_and_jumps_do_not() -> None:
    steady = [_refused(0.2 * i, (0.4, -0.2, 0.1), seed=i) for i in range(20)]
    assert agree(steady, slack_m=0.1, probability=0.999)
    drifting = [_refused(0.2 * i, (0.4 + 0.005 * i, -0.2, 0.1), seed=i) for i in range(20)]  # 10 cm over 4 s
    assert agree(drifting, slack_m=0.1, probability=0.999)
    jumping = [_refused(0.2 * i, (3.0, 1.0, 0.0) if i % 10 < 5 else (-2.0, 4.0, 1.0), seed=i) for i in range(20)]
    assert not agree(jumping, slack_m=0.1, probability=0.999)
    assert not agree(steady[:1], slack_m=0.1, probability=0.999)  # one fix agrees with nothing


def _lockout(after_s: float | None = 3.0) -> Reacquisition:
    return Reacquisition(after_s, FixQuality.RTK_FIXED, slack_m=0.1, probability=0.999)


def test_refused_fixes_are_used_only_after_the_lockout_has_lasted() -> None:
    lockout = _lockout()
    used = [lockout.refused(FixQuality.RTK_FIXED, _refused(0.2 * i, (0.4, 0.0, 0.0), seed=i)) for i in range(25)]
    first = used.index(True)
    assert first == 15 and all(used[first:])  # 3 s after the first refusal, and from then on
    lockout.passed()  # a fix the gate took: no lockout, the wait starts again
    assert not lockout.refused(FixQuality.RTK_FIXED, _refused(5.2, (0.4, 0.0, 0.0)))


def test_less_precise_fixes_and_silences_restart_the_wait_and_none_disables_it() -> None:
    lockout = _lockout()
    for i in range(14):
        assert not lockout.refused(FixQuality.RTK_FIXED, _refused(0.2 * i, (0.4, 0.0, 0.0), seed=i))
    assert not lockout.refused(FixQuality.RTK_FLOAT, _refused(2.8, (0.4, 0.0, 0.0)))  # float: no evidence
    assert not any(lockout.refused(FixQuality.RTK_FIXED, _refused(3.0 + 0.2 * i, (0.4, 0.0, 0.0), seed=i))
                   for i in range(14))  # fmt: skip
    assert not lockout.refused(FixQuality.RTK_FIXED, _refused(10.0, (0.4, 0.0, 0.0)))  # after 4 s of silence
    never = _lockout(None)
    assert not any(never.refused(FixQuality.RTK_FIXED, _refused(0.2 * i, (0.4, 0.0, 0.0), seed=i)) for i in range(50))


@dataclass
class _DriftingLidar(Run):
    """The same run, but during the outage each LiDAR factor is 4 mm too long while claiming 5 mm."""

    def lidar_between(self, k: int) -> tuple[int, np.ndarray, np.ndarray]:
        k_from, T, cov = super().lidar_between(k)
        if OUTAGE_S[0] <= self.seconds(int(self.keyframe_ns[k])) < OUTAGE_S[1]:
            T = T @ exp_se3(np.array([0.0, 0.0, 0.0, DRIFT_M_PER_KEYFRAME, 0.0, 0.0]))
        return k_from, T, cov


def _outage(run: Run, k: int) -> list[GnssFix]:
    return [run.fix(t, quality=FixQuality.NO_FIX) if OUTAGE_S[0] <= run.seconds(t) < OUTAGE_S[1] else run.fix(t)
            for t in run.fix_times(k)]  # fmt: skip


def _with_jumps(run: Run, k: int) -> list[GnssFix]:
    """After the outage, RTK fixed fixes that jump by 2 m every second: no shared offset to re-acquire."""
    out = []
    for f in _outage(run, k):
        s = run.seconds(f.stamp_ns)
        if s >= OUTAGE_S[1]:
            angle = 2.4 * int(s)
            f = run.fix(f.stamp_ns, offset_ENU_m=2.0 * np.array([np.cos(angle), np.sin(angle), 0.0]))
        out.append(f)
    return out


@pytest.fixture(scope="module")
def drifting() -> Run:
    run = make_run(40.0, seed=7)
    return _DriftingLidar(**{f.name: getattr(run, f.name) for f in fields(run)})


def _final_error_m(run: Run, res: Result) -> float:
    return float(np.median(res.position_error_ENU_m(run)[-50:]))  # the last 5 s


def test_a_drifted_estimate_takes_gnss_back_and_a_lockout_without_it_does_not(drifting: Run) -> None:
    locked = estimate(drifting, gnss_params(reacquire_after_s=None), _outage)
    after = [d for f, d in locked.decisions if drifting.seconds(f.stamp_ns) >= OUTAGE_S[1]]
    assert len(after) > 50 and not any(d.used for d in after)  # the gate alone: every fix refused
    assert _final_error_m(drifting, locked) > 0.3  # measured 0.47 m

    res = estimate(drifting, gnss_params(), _outage)
    reasons = Counter(d.reason for f, d in res.decisions if drifting.seconds(f.stamp_ns) >= OUTAGE_S[1])
    # 3 s of refusals (15 fixes at 5 Hz), then a few used past the gate, then the gate takes them again.
    assert reasons["gate"] == 15 and 1 <= reasons[REACQUIRED] <= 10 and reasons["accepted"] > 40, reasons
    assert _final_error_m(drifting, res) < 0.03, _final_error_m(drifting, res)  # measured 0.021 m


def test_fixes_that_jump_about_are_never_reacquired(drifting: Run) -> None:
    res = estimate(drifting, gnss_params(), _with_jumps)
    after = [d for f, d in res.decisions if drifting.seconds(f.stamp_ns) >= OUTAGE_S[1]]
    assert len(after) > 50 and not any(d.used for d in after)
