"""Thrust allocation, eqs. (1)-(5): robot force [f_x, f_y, m_z] <-> four thruster forces, within limits.

The paper's closed-form A+ is the Moore-Penrose pseudo-inverse of A. A real T200 pushes about 30 % harder
forward than in reverse, so a command that A+ maps outside the limits is saturated *without changing its
direction*: the largest scale s <= 1 of the command is found for which some point of the allocation's null
space (the thrusters fighting each other: zero net force and moment) brings every thruster within its
asymmetric limits. Uniform scaling alone is the special case of a zero null-space component.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pierlio.nav.params import ThrusterGeometry

FloatArray = npt.NDArray[np.float64]


def allocation_matrix(geom: ThrusterGeometry) -> FloatArray:
    """A of eq. (2): f_R = A f_T, rows f_x, f_y, m_z; columns T1..T4."""
    a = geom.r1x_m + geom.r1y_m
    b = geom.r2x_m + geom.r2y_m
    return (math.sqrt(2) / 2) * np.array([[1, 1, 1, 1], [-1, 1, -1, 1], [-a, -b, b, a]], dtype=np.float64)


def paper_pseudo_inverse(geom: ThrusterGeometry) -> FloatArray:
    """A+ of eqs. (4)-(5), exactly as printed in the paper."""
    a = geom.r1x_m + geom.r1y_m
    b = geom.r2x_m + geom.r2y_m
    r_s = a + b
    return (math.sqrt(2) / (2 * r_s)) * np.array(
        [[r_s / 2, -b, -1], [r_s / 2, a, -1], [r_s / 2, -a, 1], [r_s / 2, b, 1]], dtype=np.float64
    )


def null_space(geom: ThrusterGeometry) -> FloatArray:
    """Unit vector n with A n = 0 (for this numbering it is proportional to [1, -1, -1, 1])."""
    _, _, vt = np.linalg.svd(allocation_matrix(geom))
    n = vt[-1]
    return np.asarray(n / np.sign(n[0]), dtype=np.float64)


@dataclass(frozen=True)
class Allocation:
    """Thruster forces T1..T4 (N) and the fraction of the command they realise (1.0 = all of it)."""

    forces_n: FloatArray
    scale: float


class Allocator:
    """Maps [f_x, f_y, m_z] to thruster forces within [reverse_n, forward_n] each (reverse_n < 0)."""

    def __init__(self, geom: ThrusterGeometry, reverse_n: float, forward_n: float, use_null_space: bool = True) -> None:
        if not reverse_n < 0 < forward_n:
            raise ValueError("thruster limits must satisfy reverse < 0 < forward")
        self.A = allocation_matrix(geom)
        self.A_pinv = paper_pseudo_inverse(geom)
        self.n = null_space(geom)
        self.lo = np.full(4, reverse_n)
        self.hi = np.full(4, forward_n)
        self.use_null_space = use_null_space

    def allocate(self, f_R: npt.ArrayLike) -> Allocation:
        p = self.A_pinv @ np.asarray(f_R, dtype=np.float64)
        if np.all(p >= self.lo) and np.all(p <= self.hi):
            return Allocation(p, 1.0)
        if not self.use_null_space:
            return Allocation(p * self._uniform_scale(p), self._uniform_scale(p))
        s = min(self._best_scale(p), 1.0)
        lam = self._nearest_feasible_lambda(p, s)
        return Allocation(np.clip(s * p + lam * self.n, self.lo, self.hi), s)

    def _uniform_scale(self, p: FloatArray) -> float:
        with np.errstate(divide="ignore"):
            ratio = np.where(p > 0, self.hi / p, np.where(p < 0, self.lo / p, np.inf))
        return float(min(1.0, ratio.min()))

    def _best_scale(self, p: FloatArray) -> float:
        # Feasible (s, lam) is a polygon: lo_i <= s p_i + lam n_i <= hi_i. Its largest s lies on a vertex, i.e.
        # where two of the eight bounds meet; try each pair (28 tiny 2x2 solves, vectorized).
        rows = np.concatenate([np.stack([p, self.n], 1), np.stack([p, self.n], 1)])
        rhs = np.concatenate([self.lo, self.hi])
        i, j = np.triu_indices(8, k=1)
        M = np.stack([rows[i], rows[j]], axis=1)
        det = np.linalg.det(M)
        ok = np.abs(det) > 1e-12
        sol = np.linalg.solve(M[ok], np.stack([rhs[i][ok], rhs[j][ok]], 1)[..., None])[..., 0]
        vals = sol @ rows[:4].T
        feasible = np.all((vals >= self.lo - 1e-9) & (vals <= self.hi + 1e-9), axis=1) & (sol[:, 0] >= 0)
        return float(sol[feasible, 0].max()) if feasible.any() else 0.0

    def _nearest_feasible_lambda(self, p: FloatArray, s: float) -> float:
        # Each thruster bounds lam to an interval; take the point of the intersection closest to zero.
        a = (self.lo - s * p) / self.n
        b = (self.hi - s * p) / self.n
        low, high = float(np.minimum(a, b).max()), float(np.maximum(a, b).min())
        return float(np.clip(0.0, low, high)) if low <= high else 0.5 * (low + high)
