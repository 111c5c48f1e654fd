"""Point-to-plane correspondences between a registered scan and the local map.

For each scan point p (in B) placed at T_L_B, the map's k nearest points give a local plane by PCA (normal
n, centroid c); the residual is n_L . (T_L_B p - c). Under a right perturbation T_L_B Exp(xi), xi = [omega, t]
in the gtsam Pose3 tangent order (rotation first, body frame), it changes by J = [(p x n_B)^T, n_B^T] with
n_B = R_L_B^T n_L. The planes are fitted once per scan and kept while the pose is refined by centimetres
(``PlaneMatches.at``): re-querying the map per iteration would cost more than the refinement itself.
The per-point arithmetic (the fit, the residuals, the normal equations) runs compiled (``kernels``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt
from pydantic import Field

from pierlio.core.model import StrictModel
from pierlio.lio import kernels, so3

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_MIN_SPREAD_RATIO = 2.0  # a patch's in-plane spread (sqrt of its middle eigenvalue) over its thickness
_MIN_SPREAD_M = 1e-3  # and at least this: a cluster of repeated points has no plane


class NeighbourIndex(Protocol):
    """What the plane fit needs of the map's index: cKDTree's query (``neighbours.GridIndex``, or cKDTree)."""

    def query(self, x: FloatArray, k: int, distance_upper_bound: float) -> tuple[FloatArray, IntArray]:
        """(distances (m, k) ascending, indices (m, k); inf and the point count where none)."""


class PlaneParams(StrictModel):
    neighbours: int = Field(6, ge=4, le=32)
    max_neighbour_distance_m: float = Field(1.5, gt=0.0)  # the k-th neighbour farther: no plane here
    max_plane_rms_m: float = Field(0.05, gt=0.0)  # the patch's thickness (sqrt of its smallest eigenvalue)
    point_sigma_m: float = Field(0.03, gt=0.0)  # 1-sigma point-to-plane residual of a good match


@dataclass(frozen=True, slots=True)
class PlaneMatches:
    """The scan points that found a plane in the map, evaluated at one pose."""

    points_B: FloatArray  # (m, 3)
    centroid_L: FloatArray  # (m, 3) of the plane's map points
    normal_L: FloatArray  # (m, 3) unit
    R_L_B: FloatArray  # (3, 3) the attitude the residuals are evaluated at
    residual_m: FloatArray  # (m,) signed point-to-plane distance
    weight: FloatArray  # (m,) robust weight in [0, 1]
    queried: int  # how many points looked for a plane
    # Median distance of the matched points from B's origin: the length that turns radians into metres
    # (the median, not the RMS: a few far returns should not decide what a typical lever is). Found once
    # from points_B (0: not yet) and carried by ``at``, which keeps the points.
    lever_m: float = 0.0
    # The weighted normal equations at this pose, sum w J^T J (6, 6) and sum w r J (6,): what the
    # information, the degeneracy analysis and the refinement step are built from.
    hessian_w: FloatArray = field(init=False, repr=False)
    gradient_w: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.lever_m <= 0.0:
            lever = float(np.median(np.linalg.norm(self.points_B, axis=1))) if self.points_B.shape[0] else 1.0
            object.__setattr__(self, "lever_m", max(lever, 1.0))
        H, g = kernels.plane_normal_equations(self.points_B, self.normal_L, self.R_L_B, self.weight, self.residual_m)
        object.__setattr__(self, "hessian_w", H)
        object.__setattr__(self, "gradient_w", g)

    def __len__(self) -> int:
        return int(self.residual_m.shape[0])

    @staticmethod
    def none(queried: int) -> PlaneMatches:
        """No point found a plane (an empty map, an empty scan)."""
        empty = np.zeros((0, 3))
        return PlaneMatches(empty, empty, empty, np.eye(3), np.zeros(0), np.zeros(0), queried)

    @property
    def normals_B(self) -> FloatArray:
        return np.asarray(self.normal_L @ self.R_L_B, dtype=np.float64)

    def jacobian(self) -> FloatArray:
        """(m, 6) d residual / d xi, xi = [omega, t] right-perturbing T_L_B."""
        n_B = self.normals_B
        return np.hstack([so3.cross(self.points_B, n_B), n_B])

    @staticmethod
    def pairs(
        points_B: FloatArray, centroid_L: FloatArray, normal_L: FloatArray, T_L_B: FloatArray, point_sigma_m: float,
        queried: int, lever_m: float = 0.0,
    ) -> PlaneMatches:  # fmt: skip
        """Point-plane pairs evaluated at T_L_B: residuals, and their Geman-McClure weights at
        ``point_sigma_m`` (1 at zero, 1/4 at one sigma, ~0 for a far outlier)."""
        T = np.ascontiguousarray(T_L_B, dtype=np.float64)
        residual, weight = kernels.plane_residuals(points_B, centroid_L, normal_L, T, point_sigma_m)
        return PlaneMatches(points_B, centroid_L, normal_L, T[:3, :3].copy(), residual, weight, queried, lever_m)

    def at(self, T_L_B: FloatArray, point_sigma_m: float) -> PlaneMatches:
        """The same point-plane pairs with residuals and weights at another pose."""
        return PlaneMatches.pairs(
            self.points_B, self.centroid_L, self.normal_L, T_L_B, point_sigma_m, self.queried, self.lever_m
        )


def match_planes(
    points_B: FloatArray, T_L_B: FloatArray, tree: NeighbourIndex, map_points: FloatArray, max_distance_m: float,
    params: PlaneParams,
) -> PlaneMatches:  # fmt: skip
    """Fit a plane to the map's neighbours of each point placed at T_L_B; keep those that found one
    (the nearest neighbour within ``max_distance_m``, all k within ``max_neighbour_distance_m``, thin)."""
    k = min(params.neighbours, map_points.shape[0])
    if k < 3 or points_B.shape[0] == 0:
        return PlaneMatches.none(points_B.shape[0])
    q_L = points_B @ T_L_B[:3, :3].T + T_L_B[:3, 3]
    dist, idx = tree.query(q_L, k=k, distance_upper_bound=params.max_neighbour_distance_m)
    found, centroid, normal = kernels.fit_planes(
        idx, dist, map_points, max_distance_m, params.max_plane_rms_m, _MIN_SPREAD_RATIO, _MIN_SPREAD_M
    )
    return PlaneMatches.pairs(
        np.ascontiguousarray(points_B[found]), centroid[found], normal[found], T_L_B, params.point_sigma_m,
        points_B.shape[0],
    )  # fmt: skip
