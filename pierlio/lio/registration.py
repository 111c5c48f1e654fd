"""Scan-to-map registration: kiss-icp's pieces driven by the IMU-predicted pose, with degeneracy-aware output.

Per scan (points already deskewed into B at the scan's reference instant):
1. two voxel levels as kiss-icp does: the scan at a share of a voxel (what the map gets, ``frame_voxel_share``)
   and, from it, at 1.5 voxels (what ICP registers); kiss-icp's down-sampling, compiled here (voxel_grid.py);
2. kiss-icp's point-to-point ICP against the local voxel map, starting from the predicted pose, with its
   adaptive threshold (3 sigma correspondence gate, sigma the robust kernel);
3. the adaptive threshold fed with the deviation between prediction and result, as kiss-icp does;
4. point-to-plane matches against the map: the information matrix and the degeneracy report; optionally
   a Gauss-Newton point-to-plane refinement confined to the well-constrained directions, the degenerate
   horizontal translations left at ICP's answer, the other degenerate ones kept at the prediction
   (``degeneracy.degenerate_pose``);
5. the map updated with the registered scan, once the caller trusts it (``insert``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from kiss_icp.config import KISSConfig
from kiss_icp.config.config import AdaptiveThresholdConfig, DataConfig
from kiss_icp.registration import Registration
from kiss_icp.threshold import AdaptiveThreshold
from pydantic import Field, model_validator

from pierlio.core.errors import NavError
from pierlio.core.model import StrictModel
from pierlio.lio import degeneracy as dg
from pierlio.lio import so3
from pierlio.lio.local_map import LocalMap
from pierlio.lio.planes import PlaneMatches, match_planes
from pierlio.lio.voxel_grid import voxel_down_sample

FloatArray = npt.NDArray[np.float64]

_MIN_SOURCE_POINTS = 30  # fewer after voxelization: nothing to register against


class FrontendParams(StrictModel):
    """The LiDAR front end's settings (ranges from the sensor; voxel and map sizes in L)."""

    min_range_m: float = Field(1.0, ge=0.0)  # the boat's own mast, antenna and crew
    max_range_m: float = Field(60.0, gt=0.0)
    voxel_size_m: float = Field(1.0, gt=0.0, le=5.0)
    # The scan the map gets is voxelized at this share of the voxel (kiss-icp: 0.5). At 0.5 a young map
    # samples a quay wall 0.5 m apart, and point-to-point ICP along the wall snaps to those samples: on calm
    # open-sea bags beside a quay the registration chain fell 0.8 m behind in the first 3 s (kiss-icp, at
    # its 0.3 m frame, 0.18 m). At 0.2 ICP's answer along the wall is good to centimetres, which the
    # degeneracy's ``max_sigma_horizontal_m`` relies on: over 18 calm seeds (30-74 s) the ATE averaged
    # 0.085 m at 0.2 (worst 0.135) against 0.63 at 0.5 (kiss-icp 0.31); in waves and under the pier
    # 0.015-0.041 m against 0.018-0.067; in the pool (seven Table II cases) 0.043 on average against 0.059,
    # though worse on three (worst 0.099 against 0.068). 0.3 did better on three pool cases (0.020-0.037)
    # but averaged 0.15 in calm water, worse than kiss-icp on one seed.
    frame_voxel_share: float = Field(0.2, gt=0.0, le=1.0)
    max_points_per_voxel: int = Field(20, ge=1, le=100)
    map_max_distance_m: float | None = Field(None, gt=0.0)  # None: max_range_m
    # kiss-icp's default is 500, for a constant-velocity guess. From the IMU's guess ICP converges in about 10
    # (up30: 3.4 ms per scan converged, 3.0 ms capped at 10); capped at 40, the 17 evaluation bags gave the
    # same ATE to 0.1 mm (up30: 95 % of scans identical, the worst 19 mm apart). What the cap bounds is a
    # registration that slides along a degenerate direction instead of converging: under a pier deck after
    # a LiDAR outage ICP took 45 ms per scan (over a hundred iterations, at 0.3-0.4 ms each) against 3 ms elsewhere.
    # (The 300 s runs behind this had the boat adrift after its mission, a simulator fault since fixed; in one
    # the "outage" was its LiDAR passing through the quay face. The cap still bounds a registration that does
    # not converge.)
    max_iterations: int = Field(40, ge=1)
    convergence_criterion: float = Field(1e-4, gt=0.0)
    max_threads: int = Field(0, ge=0)  # 0: every core
    initial_threshold_m: float = Field(2.0, gt=0.0)
    min_motion_threshold_m: float = Field(0.1, ge=0.0)
    refine: bool = True
    refine_iterations: int = Field(2, ge=1, le=20)
    # When the plane-fitting neighbour index ("tree": a KD-tree once, now neighbours.GridIndex) is rebuilt:
    # once the map's point count has changed by this share since the last build (a young map grows by more
    # every scan), and at least every so many scans. On os_s9 it is rebuilt on one scan in 10-15; rebuilding
    # every scan did not change the ATE in waves or under the pier (see local_map.py).
    tree_refresh_change: float = Field(0.02, ge=0.0, lt=1.0)
    tree_refresh_scans: int = Field(10, ge=1, le=50)
    degeneracy: dg.DegeneracyParams = dg.DegeneracyParams()

    @model_validator(mode="after")
    def _ranges(self) -> FrontendParams:
        if self.max_range_m <= self.min_range_m:
            raise ValueError(f"max_range_m ({self.max_range_m}) must exceed min_range_m ({self.min_range_m})")
        return self

    @property
    def map_distance_m(self) -> float:
        return self.map_max_distance_m if self.map_max_distance_m is not None else self.max_range_m


@dataclass(frozen=True)
class RegistrationResult:
    """One scan's registration: the pose, how well it fits, and how well it constrains each direction.

    ``information`` and ``covariance`` are 6x6 in the gtsam Pose3 tangent order [rotation, translation],
    body frame (a right perturbation of T_L_B). ``first_scan``: the map was empty, the pose is the guess
    and the information zero.
    """

    stamp_ns: int
    T_L_B: FloatArray
    T_L_B_guess: FloatArray
    correspondences: int  # point-to-plane matches
    source_points: int  # points ICP registered
    inlier_share: float  # matches with |residual| < 3 sigma, per source point
    mean_residual_m: float  # mean |point-to-plane residual| of those inliers
    threshold_m: float  # the adaptive threshold sigma used by ICP
    covariance: FloatArray
    degeneracy: dg.DegeneracyReport  # as found (reported)
    first_scan: bool = False
    timing_ms: dict[str, float] = field(default_factory=dict)
    # (6, k) the directions the pose and the covariance treated as unconstrained (see degeneracy.acting)
    weak_directions: FloatArray = field(default_factory=lambda: np.zeros((6, 0)))
    # What ``ScanToMap.insert`` needs: the scan as the map takes it (B), and ICP's own answer (before the
    # refinement), whose deviation from the guess feeds the adaptive threshold.
    map_points_B: FloatArray = field(default_factory=lambda: np.zeros((0, 3)), repr=False)
    icp_T_L_B: FloatArray | None = field(default=None, repr=False)

    @property
    def information(self) -> FloatArray:
        return self.degeneracy.information

    @property
    def correction(self) -> FloatArray:
        """(6,) Log(guess^-1 result): how far registration moved the prediction, [rotation, translation]."""
        return so3.log_se3(so3.inverse(self.T_L_B_guess) @ self.T_L_B)


class ScanToMap:
    """The registration state: the local map, the ICP and the adaptive threshold."""

    def __init__(self, params: FrontendParams) -> None:
        self.params = params
        self.local_map = LocalMap(
            params.voxel_size_m, params.map_distance_m, params.max_points_per_voxel, params.tree_refresh_scans,
            params.tree_refresh_change, params.degeneracy.planes.max_neighbour_distance_m,
        )  # fmt: skip
        self._icp = Registration(params.max_iterations, params.convergence_criterion, params.max_threads)
        kiss = KISSConfig(
            data=DataConfig(max_range=params.max_range_m, min_range=params.min_range_m),
            adaptive_threshold=AdaptiveThresholdConfig(
                initial_threshold=params.initial_threshold_m, min_motion_th=params.min_motion_threshold_m
            ),
        )
        self._threshold = AdaptiveThreshold(kiss)

    @property
    def threshold_m(self) -> float:
        """The adaptive threshold's sigma the next registration will use."""
        return float(self._threshold.get_threshold())

    def register(
        self, points_B: FloatArray, stamp_ns: int, T_L_B_guess: FloatArray, update_map: bool = True
    ) -> RegistrationResult:
        """Register a deskewed scan (points in B at ``stamp_ns``) starting from the predicted pose. With
        ``update_map`` False the map and the threshold are left alone until the caller, having judged the
        result, hands it to ``insert`` (a scan registered wrongly and still put in the map pollutes every
        registration after it). The first scan of an empty map always goes in: it is the map."""
        timing: dict[str, float] = {}
        tic = time.perf_counter()
        points = np.asarray(points_B, dtype=np.float64).reshape(-1, 3)
        if not np.isfinite(points.sum()):  # a NaN would poison ICP (one sum: the usual sweep has none)
            points = points[np.isfinite(points).all(axis=1)]
        frame, source = self.voxelize(points)
        timing["voxelize"] = _ms(tic)
        guess = so3.orthonormalized(T_L_B_guess)  # composed over many untrusted scans, it drifts off SO(3)
        if self.local_map.empty():
            return self._first(frame, source, stamp_ns, guess, timing)
        if source.shape[0] < _MIN_SOURCE_POINTS:
            raise NavError(f"scan at {stamp_ns} ns: {source.shape[0]} points after voxelization, too few to register")
        tic = time.perf_counter()
        sigma = self.threshold_m
        T_icp = np.asarray(self._icp.align_points_to_map(source, self.local_map.voxel_map, guess, 3 * sigma, sigma))
        timing["icp"] = _ms(tic)
        tic = time.perf_counter()
        T, matches, report = self._constrain(source, T_icp, guess, 3 * sigma)
        timing["information"] = _ms(tic)
        result = self._result(stamp_ns, T, guess, matches, report, sigma, source.shape[0], timing, frame, T_icp)
        if update_map:
            self.insert(result)
        return result

    def insert(self, result: RegistrationResult, T_L_B: FloatArray | None = None) -> None:
        """Put a registered scan into the map at its pose, and its ICP deviation into the adaptive threshold.
        With ``T_L_B`` (a registration not trusted, placed by the IMU instead) the scan goes in at that pose
        and the threshold learns nothing from an ICP answer that was not used."""
        if result.first_scan:
            return  # already there
        if result.icp_T_L_B is None:
            raise NavError(f"scan at {result.stamp_ns} ns: only a result of register() can be inserted")
        tic = time.perf_counter()
        if T_L_B is None:
            self._threshold.update_model_deviation(so3.inverse(result.T_L_B_guess) @ result.icp_T_L_B)
        self.local_map.update(result.map_points_B, result.T_L_B if T_L_B is None else T_L_B)
        result.timing_ms["map_update"] = _ms(tic)

    def voxelize(self, points_B: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(the scan for the map at ``frame_voxel_share`` of a voxel, the scan at 1.5 voxels for ICP)."""
        v = self.params.voxel_size_m
        frame = voxel_down_sample(points_B, self.params.frame_voxel_share * v)
        source = voxel_down_sample(frame, 1.5 * v)
        return frame, source

    def _constrain(
        self, source: FloatArray, T: FloatArray, guess: FloatArray, gate_m: float
    ) -> tuple[FloatArray, PlaneMatches, dg.DegeneracyReport]:
        """Point-to-plane matches and their information at the final pose (after the optional refinement)."""
        p = self.params.degeneracy
        sigma = p.planes.point_sigma_m
        tree, indexed = self.local_map.plane_index()
        matches = match_planes(source, T, tree, indexed, gate_m, p.planes)
        report = dg.analyse(matches, p)
        if not self.params.refine or len(matches) < _MIN_SOURCE_POINTS:
            return T, matches, report
        act = dg.acting(report, p)
        if p.degenerate_pose == "prediction":
            T = dg.keep_prior_along(act, T, guess)
        else:
            T = dg.keep_prior_along(dg.except_horizontal(act), T, guess)
        for _ in range(self.params.refine_iterations):
            T = T @ so3.exp_se3(dg.subspace_step(matches.at(T, sigma), act))
        matches = matches.at(T, sigma)
        return T, matches, dg.analyse(matches, p)

    def _first(
        self, frame: FloatArray, source: FloatArray, stamp_ns: int, guess: FloatArray, timing: dict[str, float]
    ) -> RegistrationResult:
        tic = time.perf_counter()
        self.local_map.update(frame, guess)
        timing["map_update"] = _ms(tic)
        p = self.params.degeneracy
        report = dg.analyse(PlaneMatches.none(source.shape[0]), p)
        sigma = self.threshold_m
        return RegistrationResult(
            stamp_ns, guess, guess, 0, source.shape[0], 0.0, float("nan"), sigma, dg.covariance(report, p), report,
            first_scan=True, timing_ms=timing,
        )  # fmt: skip

    def _result(
        self, stamp_ns: int, T: FloatArray, guess: FloatArray, matches: PlaneMatches, report: dg.DegeneracyReport,
        sigma: float, n_source: int, timing: dict[str, float], frame: FloatArray, T_icp: FloatArray,
    ) -> RegistrationResult:  # fmt: skip
        inlier = np.abs(matches.residual_m) < 3 * self.params.degeneracy.planes.point_sigma_m
        share = float(np.sum(inlier)) / max(n_source, 1)
        mean_residual = float(np.mean(np.abs(matches.residual_m[inlier]))) if inlier.any() else float("nan")
        act = dg.acting(report, self.params.degeneracy)
        cov = dg.covariance(act, self.params.degeneracy)
        return RegistrationResult(
            stamp_ns, T, guess, len(matches), n_source, share, mean_residual, sigma, cov, report, timing_ms=timing,
            weak_directions=act.degenerate_directions, map_points_B=frame, icp_T_L_B=T_icp,
        )  # fmt: skip


def _ms(tic: float) -> float:
    return (time.perf_counter() - tic) * 1e3
