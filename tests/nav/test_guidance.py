"""Path following (eqs. 12-22), sway suppression (6-8) and the start frame (9-11) against hand values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pierlio.core.errors import NavError
from pierlio.nav.params import ControllerGains
from pierlio.nav.path_follow import Case, cross_track_m, direction
from pierlio.nav.start_frame import StartFrame
from pierlio.nav.sway import suppress_sway

P1, P2, R = np.array([0.0, 0.0]), np.array([5.0, 0.0]), 0.6


@pytest.mark.parametrize(
    ("p_R", "case", "d"),
    [
        # Behind the start and outside the circle: back to the start point.
        ((-1.0, 0.5), Case.BACK_TO_START, (1.0, -0.5)),
        # Within r of the end: straight to the end.
        ((4.7, 0.2), Case.TO_END, (0.3, -0.2)),
        # Past the end (n > |l|) even though far away: to the end.
        ((6.0, 2.0), Case.TO_END, (-1.0, -2.0)),
        # Far from the line: perpendicular to it.
        ((2.0, 1.5), Case.TO_LINE, (0.0, -1.5)),
        # Near the line: k2 = d0 + sqrt(r^2 - |d0|^2) u, here d0 = (0, -0.36), sqrt(0.36 - 0.1296) = 0.48.
        ((2.0, 0.36), Case.ALONG_LINE, (0.48, -0.36)),
    ],
)
def test_each_case_is_reached_with_the_right_direction(
    p_R: tuple[float, float], case: Case, d: tuple[float, float]
) -> None:
    got, got_case = direction(p_R, P1, P2, R)
    assert got_case is case
    np.testing.assert_allclose(got, d, atol=1e-12)


def test_cases_are_tried_in_the_papers_order() -> None:
    # Behind the start AND within r of the end of a short segment: -d1 comes first.
    _, case = direction((-0.7, 0.0), (0.0, 0.0), (0.3, 0.0), 0.6)
    assert case is Case.BACK_TO_START
    # Inside the circle around the start but behind it: not case 1 (|d1| < r), falls to the line cases.
    _, case = direction((-0.2, 0.1), P1, P2, R)
    assert case is Case.ALONG_LINE


def test_k2_lies_on_the_circle_and_the_line() -> None:
    p_R = np.array([1.3, -0.25])
    d, case = direction(p_R, P1, P2, R)
    assert case is Case.ALONG_LINE
    assert math.isclose(float(np.hypot(*d)), R, rel_tol=1e-12)
    assert abs((p_R + d)[1]) < 1e-12


def test_degenerate_segment_is_an_error() -> None:
    with pytest.raises(NavError):
        direction((1, 1), (2, 2), (2, 2), R)


def test_cross_track_sign() -> None:
    assert cross_track_m((2.0, 0.3), P1, P2) == pytest.approx(0.3)
    assert cross_track_m((2.0, -0.3), P1, P2) == pytest.approx(-0.3)


def gains(**kw: float) -> ControllerGains:
    base = dict(
        K_P=1,
        K_D=1,
        K_I=0,
        K_theta=1,
        K_theta_d=0,
        K_p=2.0,
        K_r=3.0,
        K_y=4.0,
        circle_radius_m=0.5,
        reach_radius_m=0.1,
        max_force_n=50,
        integral_limit_m_s=1,
        use_null_space=True,
        control_rate_hz=50,
        observer=dict(
            gain=0.0,
            cutoff_hz=4.0,
            mean_cutoff_hz=0.05,
            mass_kg=(58.0, 130.0),
            damping_linear=(8.0, 30.0),
            damping_quadratic=(25.0, 180.0),
            thrust_lag_s=0.1,
            lead_thrust_lag=False,
            max_force_n=80.0,
        ),
    )
    base.update(kw)
    return ControllerGains.model_validate(base)


def test_sway_suppression_hand_values() -> None:
    out = suppress_sway([10.0, -5.0, 1.0], [0.1, -0.2, 0.3], gains())
    # f_x + K_p w_p, f_y - K_r w_r, m_z - K_y w_y
    np.testing.assert_allclose(out, [10.0 - 0.4, -5.0 - 0.3, 1.0 - 1.2])


def test_start_frame_hand_values_and_round_trip() -> None:
    frame = StartFrame.at_pose([2.0, 1.0, math.pi / 2])
    # A point 1 m ahead of the start pose (which faces +y in L) is (2, 2) in L and (1, 0) in S.
    np.testing.assert_allclose(frame.to_start([2.0, 2.0, math.pi / 2]), [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(frame.to_estimator([1.0, 0.0, 0.0]), [2.0, 2.0, math.pi / 2], atol=1e-12)
    rng = np.random.default_rng(3)
    for pose in rng.uniform(-10, 10, (20, 3)):
        back = frame.to_estimator(frame.to_start(pose))
        np.testing.assert_allclose(back[:2], pose[:2], atol=1e-9)
        assert math.isclose(math.remainder(back[2] - pose[2], 2 * math.pi), 0.0, abs_tol=1e-9)
