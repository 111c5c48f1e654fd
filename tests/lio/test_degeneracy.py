"""Degeneracy from point-to-plane correspondences: a long wall is weak along itself, a closed corner is not,
the pier under the deck is well conditioned, and the subspace refinement keeps the prior along the wall."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from pierlio.fusion.preintegration import ImuBias
from pierlio.lio import degeneracy as dg
from pierlio.lio import kernels, so3
from pierlio.lio.deskew import crop, deskew, reference_time_ns
from pierlio.lio.planes import PlaneMatches, match_planes
from pierlio.lio.propagation import Strapdown
from pierlio.lio.registration import FrontendParams, ScanToMap
from tests.lio.scenes import pose, scan_at, scene_points
from tests.lio.simdata import SECOND_NS, pier_run

PARAMS = dg.DegeneracyParams()


def _report(end_wall: bool, seed: int = 0) -> tuple[dg.DegeneracyReport, np.ndarray]:
    rng = np.random.default_rng(seed)
    T = pose(0.5, 0.3, 0.2, 3.0, -2.0, 20.0)
    map_points = scene_points(rng, 200_000, end_wall)
    map_points = map_points[np.linalg.norm(map_points - T[:3, 3], axis=1) < 30.0]
    scan = scan_at(rng, T, end_wall, n=3_000)
    matches = match_planes(scan, T, cKDTree(map_points), map_points, 0.5, PARAMS.planes)
    assert len(matches) > 0.9 * scan.shape[0]
    assert np.sqrt(np.mean(matches.residual_m**2)) < 0.02
    report = dg.analyse(matches, PARAMS)
    print(f"wall (end wall {end_wall}): localizability {np.round(report.localizability, 1)}")
    return report, T


def _smallest_eigen(C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows = [kernels.smallest_eigen(c[0, 0], c[1, 1], c[2, 2], c[0, 1], c[0, 2], c[1, 2]) for c in C]
    out = np.array(rows)
    return out[:, 0], out[:, 1], out[:, 2:]


def test_the_closed_form_plane_fit_matches_lapack() -> None:
    rng = np.random.default_rng(3)
    patches = rng.normal(size=(500, 6, 3)) * np.array([0.5, 0.2, 0.01])  # thin patches, random orientation
    patches = np.einsum("nij,nkj->nki", np.linalg.qr(rng.normal(size=(500, 3, 3)))[0], patches)
    centred = patches - patches.mean(axis=1, keepdims=True)
    C = np.einsum("nki,nkj->nij", centred, centred) / 6
    lam_min, lam_mid, normal = _smallest_eigen(C)
    evals, evecs = np.linalg.eigh(C)
    np.testing.assert_allclose(lam_min, evals[:, 0], atol=1e-12)
    np.testing.assert_allclose(lam_mid, evals[:, 1], atol=1e-12)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", normal, evecs[:, :, 0])), 1.0, atol=1e-9)
    # Exact planes and repeated points do not break it (the latter is then refused as no plane).
    lam_min, lam_mid, normal = _smallest_eigen(np.stack([np.diag([1.0, 2.0, 0.0]), np.zeros((3, 3))]))
    np.testing.assert_allclose(np.abs(normal[0]), [0.0, 0.0, 1.0], atol=1e-12)
    assert np.all(np.isfinite(normal)) and lam_mid[1] == 0.0


def test_a_long_wall_and_floor_leave_the_along_wall_translation_free() -> None:
    report, T = _report(end_wall=False)
    assert report.degenerate and report.degenerate_count == 1
    weak = report.weakest_direction
    along_wall_B = T[:3, :3].T @ np.array([1.0, 0.0, 0.0])  # the wall's direction seen from the boat
    assert abs(float(weak[3:] @ along_wall_B)) > 0.99, weak
    assert np.all(weak[:3] == 0.0)
    # The normals' noise alone leaves the along-wall eigenvalue far from zero: why eigenvalues do not decide.
    assert report.min_eigenvalue > 0
    across_B = T[:3, :3].T @ np.array([0.0, 1.0, 0.0])
    # The free direction gets its capped sigma: ICP's answer along the wall (a horizontal translation) is
    # worth a good point match's; where the pose keeps the IMU's prediction instead, only the weak floor,
    # since the prediction must not come back as a measurement. The constrained directions stay at mm.
    for degenerate_pose, expected_m in (
        ("registration", PARAMS.max_sigma_horizontal_m),
        ("prediction", PARAMS.max_sigma_m),
    ):
        params = PARAMS.model_copy(update={"degenerate_pose": degenerate_pose})
        cov = dg.covariance(report, params)
        sigma_along = float(np.sqrt(weak[3:] @ cov[3:, 3:] @ weak[3:]))
        assert abs(sigma_along - expected_m) < 0.05 * expected_m, (degenerate_pose, sigma_along)
        assert float(np.sqrt(across_B @ cov[3:, 3:] @ across_B)) < 0.01
    assert PARAMS.max_sigma_horizontal_m < PARAMS.max_sigma_m / 5


def test_an_end_wall_closes_the_degeneracy() -> None:
    report, _ = _report(end_wall=True)
    assert not report.degenerate
    assert report.min_localizability > 10 * PARAMS.min_localizability
    cov = dg.covariance(report, PARAMS)
    np.testing.assert_allclose(cov @ report.information, np.eye(6), atol=1e-6)  # nothing floored: the inverse


def _wall_pair(
    refine: bool, along: str = "prediction", frame_share: float = 0.5
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Two scans of the long wall, 0.8 m apart along it; the second's prediction is off by 0.3 m along the
    wall (what an IMU prediction error would be), 0.12 m across it, 6 cm in height and by up to 0.8 deg.
    The map gets the first scan at ``frame_share`` of the voxel (kiss-icp's 0.5 unless said).
    Returns (truth, prediction, result, degenerate)."""
    rng = np.random.default_rng(1)
    degeneracy = dg.DegeneracyParams.model_validate({"degenerate_pose": along})
    # kiss-icp's own iteration budget (500, not our 40): the slide along the bare wall these tests compare
    # against runs on for more than 40 iterations (it stops 0.16 m along at 40, 0.2+ at 500).
    params = FrontendParams(
        voxel_size_m=0.5, refine=refine, degeneracy=degeneracy, frame_voxel_share=frame_share, max_iterations=500
    )
    reg = ScanToMap(params)
    T0 = pose(0.0, 0.0, 0.0, 2.0, -1.0, 0.0)
    T1 = pose(0.8, 0.1, 0.05, 3.0, 0.0, 2.0)
    reg.register(scan_at(rng, T0, end_wall=False), 0, T0)
    guess = T1 @ so3.transform(so3.exp_so3(np.radians([0.3, -0.3, 0.8])), np.array([0.3, 0.12, -0.06]))
    result = reg.register(scan_at(rng, T1, end_wall=False), 100_000_000, guess)
    return T1, guess, result.T_L_B, result.degeneracy.degenerate


def test_subspace_refinement_keeps_the_prior_along_the_wall_and_fixes_the_rest() -> None:
    """The scans cannot see the along-wall error: the result keeps the prediction there (in L, along x) and
    corrects everything else. Plain kiss-icp instead slides along the wall toward zero motion."""
    truth, guess, result, degenerate = _wall_pair(refine=True)
    assert degenerate
    predicted_along = guess[0, 3] - truth[0, 3]
    error = result[:3, 3] - truth[:3, 3]
    assert abs(error[0] - predicted_along) < 0.01, (error, predicted_along)
    assert np.all(np.abs(error[1:]) < 0.01), error  # across the wall and in height: fixed
    assert np.degrees(np.linalg.norm(so3.log_so3(truth[:3, :3].T @ result[:3, :3]))) < 0.1
    _, _, plain, _ = _wall_pair(refine=False)
    print(f"wall: along-wall error {error[0]:+.3f} m refined, {plain[0, 3] - truth[0, 3]:+.3f} m plain kiss-icp, "
          f"{predicted_along:+.3f} m predicted")  # fmt: skip
    assert abs(plain[0, 3] - guess[0, 3]) > 0.2
    # The slide is the snap to the map's samples of the wall: a map sampled at a fifth of a voxel
    # (frame_voxel_share 0.2) slides less than half as far.
    _, _, finer, _ = _wall_pair(refine=False, frame_share=0.2)
    assert abs(finer[0, 3] - guess[0, 3]) < 0.5 * abs(plain[0, 3] - guess[0, 3]), (finer[0, 3], plain[0, 3])


def test_the_registration_may_keep_icps_answer_along_the_wall_instead() -> None:
    """``degenerate_pose: registration``: along the wall the pose is point-to-point ICP's (here it slid
    toward zero motion: a bare wall has no fenders), everything else is refined as before."""
    truth, guess, result, degenerate = _wall_pair(refine=True, along="registration")
    _, _, plain, _ = _wall_pair(refine=False)
    assert degenerate
    assert abs(result[0, 3] - plain[0, 3]) < 0.02, (result[0, 3], plain[0, 3])
    assert abs(result[0, 3] - guess[0, 3]) > 0.2
    assert np.all(np.abs(result[1:3, 3] - truth[1:3, 3]) < 0.01)


def test_the_pier_under_the_deck_is_well_conditioned() -> None:
    """Simulated VLP-16 sweeps under the deck, registered from the true pose: the report's numbers. In the
    map's first second heave can be flagged (few deck points have map neighbours yet); after that nothing
    is degenerate, and the weakest directions are heave and roll (below the LiDAR there is only water),
    not the along-pier x."""
    data = pier_run(0.3)
    params = FrontendParams()
    reg = ScanToMap(params)
    strapdown = Strapdown(data.T_B_imu)
    reports, sigmas = [], []
    sweeps = [s for s in data.sweeps if s.stamp_ns > data.run.track.start_ns + SECOND_NS]
    prev = None
    for cloud in sweeps[:30]:
        c = crop(cloud, params.min_range_m, params.max_range_m)
        ref = reference_time_ns(c)
        if prev is None:
            reg.register(deskew(c, data.T_B_lidar, None, ref), ref, data.truth_T(ref))
            prev = ref
            continue
        traj = strapdown.propagate(data.truth_state(prev), ImuBias.zero(), data.imu.between(prev, ref), ref)
        result = reg.register(deskew(c, data.T_B_lidar, traj, ref), ref, data.truth_T(ref))
        prev = ref
        if ref - sweeps[0].stamp_ns < SECOND_NS:
            continue  # the map's first second
        reports.append(result.degeneracy)
        sigmas.append(np.sqrt(np.diag(result.covariance)))
    sigma = np.median(np.array(sigmas), axis=0)
    eig = np.median(np.array([r.eigenvalues for r in reports]), axis=0)
    loc = np.median(np.array([r.localizability for r in reports]), axis=0)
    print(f"pier: eigenvalues (1/m^2, median) {np.round(eig, 1)}; condition {eig[-1] / eig[0]:.0f}")
    print(f"pier: localizability (rotation axes, translation axes) {np.round(loc, 1)}")
    print(f"pier: sigma rot deg {np.round(np.degrees(sigma[:3]), 3)}, trans mm {np.round(sigma[3:] * 1e3, 1)}")
    print(f"pier: weakest directions {[np.round(r.weakest_direction, 2).tolist() for r in reports[-3:]]}")
    assert len(reports) >= 15
    assert not any(r.degenerate for r in reports)
    assert np.min(loc) > PARAMS.min_localizability
    # Along the pier (x) as well constrained as across it, to within a factor of three.
    assert sigma[3] < 3 * sigma[4], sigma
    assert np.all(sigma[3:] < 0.05) and np.all(np.degrees(sigma[:3]) < 0.5), sigma


def _matches(normals_B: np.ndarray, points_B: np.ndarray) -> PlaneMatches:
    n = normals_B.shape[0]
    return PlaneMatches(points_B, points_B, normals_B, np.eye(3), np.zeros(n), np.ones(n), n)


def test_a_few_fenders_keep_the_along_wall_translation_but_not_the_heave() -> None:
    """A quay wall (normals along y) with three fender faces (normals along x) and a floor patch of three
    points (normals along z): horizontally three aligned points are worth keeping, vertically they are not."""
    rng = np.random.default_rng(5)
    wall = np.tile([0.0, 1.0, 0.0], (200, 1))
    few_x = np.tile([1.0, 0.0, 0.0], (3, 1))
    few_z = np.tile([0.0, 0.0, 1.0], (3, 1))
    normals = np.vstack([wall, few_x, few_z])
    points = rng.uniform(-10.0, 10.0, (normals.shape[0], 3))
    params = dg.DegeneracyParams(min_localizability_share=0.0)
    report = dg.analyse(_matches(normals, points), params)
    translation_axes = report.directions[3:, 3:]
    degenerate_t = report.degenerate_mask[3:]
    along_x = np.abs(translation_axes[0]) > 0.9
    along_z = np.abs(translation_axes[2]) > 0.9
    assert not degenerate_t[along_x].any()  # 3 >= the horizontal bar of 1
    assert degenerate_t[along_z].all()  # 3 < the general bar of 5
    # The degenerate heave keeps the weak floor (the pose keeps the prediction there), not the horizontal sigma.
    cov = dg.covariance(report, params)
    z_B = np.array([0.0, 0.0, 1.0])
    assert abs(float(np.sqrt(z_B @ cov[3:, 3:] @ z_B)) - params.max_sigma_m) < 0.05 * params.max_sigma_m
    stricter = dg.analyse(_matches(normals, points), params.model_copy(update={"min_localizability_horizontal": 5.0}))
    assert stricter.degenerate_mask[3:][along_x].all()
