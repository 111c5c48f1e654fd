"""Thrust allocation, eqs. (1)-(5), against hand-derived values and its properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pierlio.nav.allocation import Allocator, allocation_matrix, null_space, paper_pseudo_inverse
from pierlio.nav.params import ThrusterGeometry

GEOM = ThrusterGeometry(r1x_m=0.4, r1y_m=0.3, r2x_m=0.35, r2y_m=0.25, depth_below_cg_m=0.2, voltage_v=16, lag_s=0.1)
REV, FWD = -39.9, 51.4


def test_paper_pseudo_inverse_is_the_moore_penrose_inverse() -> None:
    A, A_pinv = allocation_matrix(GEOM), paper_pseudo_inverse(GEOM)
    np.testing.assert_allclose(A @ A_pinv, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(A_pinv, np.linalg.pinv(A), atol=1e-12)


def test_hand_values() -> None:
    # All four thrusters at +1 N: each pushes (1, +-1)/sqrt2, the sway parts cancel, f_x = 4/sqrt2.
    A = allocation_matrix(GEOM)
    np.testing.assert_allclose(A @ np.ones(4), [4 / math.sqrt(2), 0.0, 0.0], atol=1e-12)
    # Only T4 (right-front, pushing (1, 1)/sqrt2 at (r1x, -r1y)): m_z = x F_y - y F_x = (r1x + r1y)/sqrt2.
    np.testing.assert_allclose(A @ [0, 0, 0, 1], np.array([1, 1, 0.7]) / math.sqrt(2), atol=1e-12)
    # Pure surge of sqrt2 N: A+ shares it equally, 0.5 N each.
    np.testing.assert_allclose(paper_pseudo_inverse(GEOM) @ [math.sqrt(2), 0, 0], [0.5] * 4, atol=1e-12)


def test_null_space_is_front_against_rear() -> None:
    n = null_space(GEOM)
    np.testing.assert_allclose(allocation_matrix(GEOM) @ n, 0.0, atol=1e-12)
    np.testing.assert_allclose(n, np.array([1, -1, -1, 1]) / 2, atol=1e-12)


@pytest.mark.parametrize("use_null_space", [True, False])
def test_zero_command_gives_zero_thrust(use_null_space: bool) -> None:
    out = Allocator(GEOM, REV, FWD, use_null_space).allocate([0, 0, 0])
    np.testing.assert_array_equal(out.forces_n, np.zeros(4))
    assert out.scale == 1.0


forces = st.floats(-400, 400, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(fx=forces, fy=forces, mz=st.floats(-150, 150, allow_nan=False), use_null=st.booleans())
def test_never_exceeds_limits_and_keeps_direction(fx: float, fy: float, mz: float, use_null: bool) -> None:
    alloc = Allocator(GEOM, REV, FWD, use_null)
    out = alloc.allocate([fx, fy, mz])
    assert np.all(out.forces_n >= REV - 1e-9) and np.all(out.forces_n <= FWD + 1e-9)
    realised = allocation_matrix(GEOM) @ out.forces_n
    np.testing.assert_allclose(realised, out.scale * np.array([fx, fy, mz]), atol=1e-6)
    assert 0.0 <= out.scale <= 1.0


@settings(max_examples=200, deadline=None)
@given(fx=forces, fy=forces, mz=st.floats(-150, 150, allow_nan=False))
def test_null_space_never_realises_less_than_uniform_scaling(fx: float, fy: float, mz: float) -> None:
    with_null = Allocator(GEOM, REV, FWD, True).allocate([fx, fy, mz]).scale
    uniform = Allocator(GEOM, REV, FWD, False).allocate([fx, fy, mz]).scale
    assert with_null >= uniform - 1e-9


def test_null_space_helps_a_diagonal_command() -> None:
    # Surging diagonally loads T2 and T4 forward while T1 and T3 sit near zero; trading front against rear
    # through the null space lets the two loaded thrusters share with the idle ones.
    cmd = [80.0, 80.0, 0.0]
    uniform = Allocator(GEOM, REV, FWD, False).allocate(cmd).scale
    with_null = Allocator(GEOM, REV, FWD, True).allocate(cmd).scale
    assert uniform < 1.0
    assert with_null > uniform * 1.03


def test_refuses_inverted_limits() -> None:
    with pytest.raises(ValueError):
        Allocator(GEOM, 10.0, 50.0)
