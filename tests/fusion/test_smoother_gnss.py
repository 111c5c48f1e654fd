"""GNSS in the smoother: RTK fixes align T_ENU_L and tie the trajectory to ENU; corrupted fixes under the
deck (metres off while claiming a metre) are gated out and leave the trajectory no worse; a jump among the
alignment fixes is dropped; every refusal has its reason."""

from __future__ import annotations

import math
from collections import Counter
from typing import cast

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import X
from scipy.spatial.transform import Rotation

from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.fusion.params import CorrelationTimes, FusionParams
from tests.fusion.synthetic import Result, Run, estimate, gnss_params, make_run, rtk

UNDER_DECK_S = 15.0  # open sky before, under the pier after
CORRUPTED = (FixQuality.SINGLE, FixQuality.DGNSS, FixQuality.RTK_FLOAT)


@pytest.fixture(scope="module")
def run() -> Run:
    return make_run(40.0, seed=7)


@pytest.fixture(scope="module")
def without(run: Run) -> Result:
    return estimate(run)


@pytest.fixture(scope="module")
def with_rtk(run: Run) -> Result:
    return estimate(run, gnss_params(), rtk)


def _yaw_error_deg(run: Run, T_ENU_L: np.ndarray) -> float:
    dT = np.linalg.inv(run.T_W_L) @ T_ENU_L
    return float(np.degrees(Rotation.from_matrix(dT[:3, :3]).as_rotvec()[2]))


def _travelled_m(run: Run) -> float:
    p = np.array([run.T_W_B(int(t))[:3, 3] for t in run.keyframe_ns])
    return float(np.sum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)))


def test_rtk_fixes_align_T_ENU_L(run: Run, with_rtk: Result, without: Result) -> None:
    sm = with_rtk.smoother
    reasons = Counter(d.reason for _, d in with_rtk.decisions)
    # Buffered until 3 m of baseline, aligned once, then every fix gated and accepted.
    assert reasons["aligned"] == 1 and reasons["aligning"] > 10 and reasons["accepted"] > 100
    assert sum(not d.used for _, d in with_rtk.decisions) <= 2
    T = sm.T_ENU_L()
    assert T is not None and sm.datum is not None
    assert _travelled_m(run) > 10.0
    # Measured 0.14 deg and 1-2 cm; the yaw is limited by how well the LiDAR ties heading to track.
    assert abs(_yaw_error_deg(run, T)) < 1.0
    np.testing.assert_allclose(T[:3, 3], run.T_W_L[:3, 3], atol=0.05)
    # Both frames are gravity aligned: the fixes' vertical errors must not tilt one against the other
    # (measured 0.005 deg; 0.21 with the roll/pitch prior at 0.01 rad, and 0.53 before that).
    assert abs(math.degrees(math.atan2(math.hypot(T[2, 0], T[2, 1]), T[2, 2]))) < 0.05
    enu = with_rtk.position_error_ENU_m(run)
    assert np.sqrt(np.mean(enu**2)) < 0.03 and enu.max() < 0.06  # measured 0.010 and 0.017 m
    # The fixes also straighten the trajectory in L (measured 0.040 against 0.069 m RMS).
    assert np.mean(with_rtk.position_error_L_m(run) ** 2) < np.mean(without.position_error_L_m(run) ** 2)
    cov = sm.T_ENU_L_covariance()
    assert cov is not None and math.degrees(math.sqrt(cov[2, 2])) < 1.0


def _under_the_deck(run: Run, k: int) -> list[GnssFix]:
    """Open sky RTK, then under the deck in 4 s spells: 2 s without a fix, 2 s of a multipath jump of 5 m
    (a new direction each spell) while the receiver claims 1 m and a modest quality."""
    out = []
    for t in run.fix_times(k):
        s = run.seconds(t)
        if s < UNDER_DECK_S:
            out.append(run.fix(t))
            continue
        spell = int((s - UNDER_DECK_S) // 4.0)
        if (s - UNDER_DECK_S) % 4.0 < 2.0:
            out.append(run.fix(t, quality=FixQuality.NO_FIX))
            continue
        angle = 2.4 * spell
        jump = 5.0 * np.array([math.cos(angle), math.sin(angle), 0.2])
        out.append(run.fix(t, 0.3, 0.3, jump, CORRUPTED[spell % 3], claimed_h_m=1.0))
    return out


def _open_sky_only(run: Run, k: int) -> list[GnssFix]:
    return [f for f in _under_the_deck(run, k) if run.seconds(f.stamp_ns) < UNDER_DECK_S]


def test_corrupted_fixes_are_rejected_and_do_no_harm(run: Run, without: Result) -> None:
    res = estimate(run, gnss_params(), _under_the_deck)
    corrupted = [d for f, d in res.decisions if f.quality in CORRUPTED]
    assert len(corrupted) > 40
    rejected = [d for d in corrupted if not d.used]
    assert len(rejected) >= 0.95 * len(corrupted)  # measured: all of them
    assert {d.reason for d in rejected} == {"gate"} and min(d.mahalanobis for d in rejected) > 4.0
    assert Counter(d.reason for f, d in res.decisions if f.quality == FixQuality.NO_FIX)["no fix"] > 40
    # No worse than the same open-sky fixes without the corrupted ones, nor than no GNSS at all.
    clean = estimate(run, gnss_params(), _open_sky_only)
    err, clean_err = res.position_error_L_m(run), clean.position_error_L_m(run)
    assert np.sqrt(np.mean(err**2)) < np.sqrt(np.mean(clean_err**2)) + 0.005
    assert np.sqrt(np.mean(err**2)) <= np.sqrt(np.mean(without.position_error_L_m(run) ** 2)) + 0.005
    np.testing.assert_allclose(res.position_error_ENU_m(run), clean.position_error_ENU_m(run), atol=0.02)


def test_a_jump_among_the_alignment_fixes_is_dropped(run: Run) -> None:
    jump_at = next(ts for k in range(15, 30) if (ts := run.fix_times(k)))[0]  # 2 s in: inside the alignment buffer

    def with_jump(r: Run, k: int) -> list[GnssFix]:
        # Claiming RTK fixed and 1 cm: the quality screen lets it through; only the fit can catch it.
        return [r.fix(t, offset_ENU_m=np.array([4.0, -3.0, 0.0])) if t == jump_at else r.fix(t) for t in r.fix_times(k)]

    res = estimate(run, gnss_params(), with_jump)
    sm = res.smoother
    assert sm.alignment_outliers == [jump_at]
    T = sm.T_ENU_L()
    assert T is not None and abs(_yaw_error_deg(run, T)) < 1.0


def test_the_datum_is_the_first_usable_fix_and_stale_fixes_are_refused(run: Run) -> None:
    first_k = 15

    def late(r: Run, k: int) -> list[GnssFix]:
        if k < first_k:
            return [r.fix(t, quality=FixQuality.NO_FIX) for t in r.fix_times(k)]
        # One fix a second too late for its keyframe, then good ones.
        stale = [r.fix(int(r.keyframe_ns[k]) - 1_000_000_000)] if k == first_k else []
        return stale + [r.fix(t) for t in r.fix_times(k)]

    res = estimate(run, FusionParams(), late)
    reasons = [d.reason for _, d in res.decisions]
    assert reasons[: reasons.index("time offset")].count("no fix") > 0 and "time offset" in reasons
    first_used = next(f for f, d in res.decisions if d.used)
    datum = res.smoother.datum
    assert datum is not None and (datum.lat_deg, datum.lon_deg, datum.h_m) == (
        first_used.lat_deg, first_used.lon_deg, first_used.height_m,
    )  # fmt: skip
    T = res.smoother.T_ENU_L()
    assert T is not None and abs(_yaw_error_deg(run, T)) < 1.0  # ENU at another origin: the same yaw


def _float_spell_after_rtk(run: Run, k: int) -> list[GnssFix]:
    """RTK until UNDER_DECK_S, then a float solution whose 0.5 m error stays the same for 6 s (a deck edge's
    multipath) while it claims 0.4 m: each fix alone is consistent, together they are one measurement."""
    out = []
    for t in run.fix_times(k):
        s = run.seconds(t)
        if s < UNDER_DECK_S:
            out.append(run.fix(t))
        elif s < UNDER_DECK_S + 6.0:
            out.append(run.fix(t, 0.02, 0.02, np.array([0.5, 0.0, 0.0]), FixQuality.RTK_FLOAT, claimed_h_m=0.4))
    return out


def _positions_ENU(res: Result, keys: list[int]) -> np.ndarray:
    T_ENU_L = res.smoother.T_ENU_L()
    assert T_ENU_L is not None
    return np.array([(T_ENU_L @ res.smoother.state(k).T_L_B)[:3, 3] for k in keys])


def test_time_correlated_fixes_count_once_not_per_fix(run: Run) -> None:
    white = gnss_params(correlation=CorrelationTimes(rtk_fixed_s=0.0, rtk_float_s=0.0, dgnss_s=0.0, single_s=0.0))
    correlated = estimate(run, gnss_params(), _float_spell_after_rtk)
    naive = estimate(run, white, _float_spell_after_rtk)
    none = estimate(run, gnss_params(), _open_sky_only)  # RTK, then nothing
    floats = [d for f, d in correlated.decisions if f.quality == FixQuality.RTK_FLOAT]
    assert len(floats) >= 25 and all(d.used for d in floats)  # the gate passes every one of them
    keys = [k for k in none.smoother.keyframes() if run.seconds(int(run.keyframe_ns[k])) >= UNDER_DECK_S]
    # How far the float spell moved the estimate along its error, against no fixes at all after the RTK.
    pull_c = _positions_ENU(correlated, keys)[:, 0] - _positions_ENU(none, keys)[:, 0]
    pull_n = _positions_ENU(naive, keys)[:, 0] - _positions_ENU(none, keys)[:, 0]
    # Treated as 30 independent fixes the shared 0.5 m drags the estimate toward it; counted as the one
    # measurement they are, it moves the estimate far less (measured: 72 mm against 1 mm).
    assert np.abs(pull_c).max() < 0.5 * np.abs(pull_n).max(), (pull_c.max(), pull_n.max())


def test_the_enu_covariance_is_kept_until_gnss_or_a_correction_changes_it(run: Run) -> None:
    sm = estimate(run, gnss_params(), rtk).smoother  # its last keyframe's fixes are still pending
    before = sm.T_ENU_L_covariance()
    assert before is not None and sm.T_ENU_L_covariance() is before  # read twice: computed once
    with pytest.raises(ValueError, match="read-only"):
        before[0, 0] = 1.0
    sm.update()  # the pending fixes enter: what is known of T_ENU_L changed
    after = sm.T_ENU_L_covariance()
    assert after is not None and after is not before
    k = sm.latest
    assert k is not None
    T_k = sm.pose(k)
    sm.add_factor(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(T_k), gtsam.noiseModel.Isotropic.Sigma(6, 1.0)))
    sm.update()  # nothing about T_ENU_L: kept
    assert sm.T_ENU_L_covariance() is after
    # A loop closure moves everything (here a consistent one, between the last two keyframes).
    T_rel = np.linalg.inv(sm.pose(k - 1)) @ T_k
    assert sm.add_loop(k - 1, k, T_rel, np.eye(6) * 1e-4).used
    sm.update()
    fresh = sm.T_ENU_L_covariance()
    assert fresh is not None and fresh is not after
    np.testing.assert_allclose(fresh, after, atol=1e-6)  # a consistent loop changed it by next to nothing


def test_screening_reads_the_gates_joint_covariance_once(run: Run) -> None:
    sm = estimate(run, gnss_params(), rtk).smoother
    sm.update()  # the pending fixes enter: T_ENU_L's covariance must be read afresh
    k = sm.latest
    assert k is not None
    covariances = sm.screening_covariances(k)
    assert covariances is not None
    pose_cov, enu_cov = covariances
    # Blocks of the joint of X(k), V(k), T_ENU_L: the same as each variable's own marginal.
    np.testing.assert_allclose(pose_cov, sm.pose_covariance(k), rtol=1e-6, atol=1e-12)
    assert sm.T_ENU_L_covariance() is enu_cov  # kept for the next fixes
    calls: list[list[int]] = []
    real = sm._isam.jointMarginalCovariance

    def counted(keys: list[int]) -> gtsam.JointMarginal:
        calls.append(list(keys))
        return real(keys)

    sm._isam = cast(gtsam.ISAM2, _Spy(sm._isam, counted))
    fix = run.fix(int(run.keyframe_ns[k]) + 50_000_000)
    decision = sm.add_gnss(k, fix)
    assert decision.used and calls == []  # the gate found the joint the screening had read
    sm.update()  # a new estimate: the joint is read again
    sm.screening_covariances(k)
    assert len(calls) == 1


class _Spy:
    """An ISAM2 whose jointMarginalCovariance is counted; everything else is the real one."""

    def __init__(self, isam: gtsam.ISAM2, joint: object) -> None:
        self._isam, self.jointMarginalCovariance = isam, joint

    def __getattr__(self, name: str) -> object:
        return getattr(self._isam, name)
