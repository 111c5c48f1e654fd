"""Scan-to-map registration driven by the IMU prediction, on simulated under-pier sweeps in waves."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import pytest

from pierlio.core.errors import ConfigError, NavError
from pierlio.core.model import validate_mapping
from pierlio.fusion.preintegration import ImuBias
from pierlio.lio import so3
from pierlio.lio.deskew import DeskewMode, crop, deskew, reference_time_ns
from pierlio.lio.local_map import LocalMap
from pierlio.lio.propagation import NavState, Strapdown
from pierlio.lio.registration import FrontendParams, RegistrationResult, ScanToMap
from tests.lio.simdata import pier_run


@dataclass(frozen=True)
class Chain:
    results: list[RegistrationResult]
    errors: np.ndarray  # (n, 6) Log(T_true^-1 T_result), [rotation, translation]


@cache
def _chain(wave_height_m: float, mode: DeskewMode = "imu", refine: bool = True) -> Chain:
    """Every sweep registered in turn, as the estimator will: propagate from the previous result (with the
    true velocity standing in for the back end's), deskew, register from the predicted pose."""
    data = pier_run(wave_height_m)
    params = FrontendParams(refine=refine)
    reg = ScanToMap(params)
    strapdown = Strapdown(data.T_B_imu)
    results: list[RegistrationResult] = []
    errors = []
    for cloud in data.sweeps:
        c = crop(cloud, params.min_range_m, params.max_range_m)
        ref = reference_time_ns(c)
        if not results:
            results.append(reg.register(deskew(c, data.T_B_lidar, None, ref), ref, data.truth_T(ref)))
            continue
        prev = results[-1]
        v = data.truth_state(prev.stamp_ns).v_L
        state = NavState(prev.stamp_ns, prev.T_L_B[:3, :3], prev.T_L_B[:3, 3], v)
        traj = strapdown.propagate(state, ImuBias.zero(), data.imu.between(prev.stamp_ns, ref), ref)
        points = deskew(c, data.T_B_lidar, traj if mode == "imu" else None, ref)
        results.append(reg.register(points, ref, traj.pose_at(ref)))
        errors.append(so3.log_se3(so3.inverse(data.truth_T(ref)) @ results[-1].T_L_B))
    return Chain(results, np.array(errors))


def test_the_imu_predicted_chain_tracks_the_truth_in_waves() -> None:
    chain = _chain(0.3)
    final = chain.errors[-1]
    print(f"chain: {len(chain.results)} scans, final error {np.round(final[3:], 3)} m, "
          f"{np.round(np.degrees(final[:3]), 3)} deg")  # fmt: skip
    assert np.linalg.norm(chain.errors[:, 3:], axis=1).max() < 0.1
    # Measured 0.57 deg, then 1.37 deg once the controller's disturbance observer made the boat roll ~30 % more.
    assert np.degrees(np.linalg.norm(chain.errors[:, :3], axis=1)).max() < 1.6
    later = chain.results[5:]
    assert np.median([r.inlier_share for r in later]) > 0.6
    assert np.median([r.mean_residual_m for r in later]) < 0.03
    assert not any(r.degeneracy.degenerate for r in later)
    assert all({"voxelize", "icp", "information", "map_update"} <= r.timing_ms.keys() for r in later)
    # The IMU prediction is good but not perfect: registration does move it.
    assert np.median([np.linalg.norm(r.correction[3:]) for r in later]) > 1e-4


def test_the_covariance_matches_the_per_scan_errors() -> None:
    """What a scan adds to the error (its error minus the previous scan's) against the covariance's sigma:
    the normalized RMS per axis never above 2 (not overconfident) nor below 0.1 (not uselessly timid).
    The default share is calibrated on these runs; calm water is the easier case, where it is cautious."""
    for height in (0.3, 0.0):
        chain = _chain(height)
        increments = np.diff(chain.errors, axis=0)
        sigma = np.array([np.sqrt(np.diag(r.covariance)) for r in chain.results[2:]])
        normalized = np.sqrt(np.mean((increments / sigma) ** 2, axis=0))
        print(f"chain {height} m waves: normalized per-scan error RMS {np.round(normalized, 2)}")
        assert np.all(normalized > 0.1) and np.all(normalized < 2.0), normalized


def test_without_deskew_the_sweeps_fit_the_map_worse_in_waves() -> None:
    rigid = _chain(0.3, "none")
    imu = _chain(0.3)
    res_rigid = np.median([r.mean_residual_m for r in rigid.results[5:]])
    res_imu = np.median([r.mean_residual_m for r in imu.results[5:]])
    print(f"median point-to-plane residual: {res_imu * 1e3:.1f} mm deskewed, {res_rigid * 1e3:.1f} mm rigid")
    assert res_rigid > 1.1 * res_imu
    err_rigid = np.sqrt(np.mean(np.sum(rigid.errors[:, 3:] ** 2, axis=1)))
    err_imu = np.sqrt(np.mean(np.sum(imu.errors[:, 3:] ** 2, axis=1)))
    print(f"position error RMS: {err_imu:.3f} m deskewed, {err_rigid:.3f} m rigid")
    assert err_rigid > err_imu


def test_the_first_scan_starts_the_map_and_a_bare_scan_is_refused() -> None:
    params = FrontendParams()
    reg = ScanToMap(params)
    rng = np.random.default_rng(0)
    scan = rng.uniform(-20, 20, (5000, 3))
    scan[::100] = np.nan  # a driver's invalid returns, if nobody cropped them
    guess = so3.exp_se3(np.array([0.1, 0.0, 0.3, 1.0, 2.0, 0.0]))
    first = reg.register(scan, 7, guess)
    assert np.isfinite(reg.local_map.points()).all() and len(reg.local_map) > 1000
    assert first.first_scan and first.stamp_ns == 7
    np.testing.assert_allclose(first.T_L_B, guess, atol=1e-12)  # the guess, its rotation re-projected on SO(3)
    assert np.all(first.information == 0.0) and first.degeneracy.degenerate_count == 6
    # Nothing seen: every direction at the weak floor, never a singular matrix.
    np.testing.assert_allclose(np.sqrt(np.diag(first.covariance)), params.degeneracy.max_sigma_m)
    assert not reg.local_map.empty()
    with pytest.raises(NavError, match="too few"):
        reg.register(scan[:10], 8, guess)


def test_a_scan_goes_into_the_map_only_once_it_is_inserted() -> None:
    """The estimator judges a registration before the map takes the scan, so that one it refuses (e.g. matched
    by 2 % of its points) is not placed in the map at ICP's pose. Until ``insert`` the map and the adaptive
    threshold are untouched; after it, they are as if the scan had gone in at once."""
    data = pier_run(0.3)
    params = FrontendParams()
    clouds = [crop(c, params.min_range_m, params.max_range_m) for c in data.sweeps[:3]]
    refs = [reference_time_ns(c) for c in clouds]
    scans = [deskew(c, data.T_B_lidar, None, r) for c, r in zip(clouds, refs, strict=True)]
    held, eager = ScanToMap(params), ScanToMap(params)
    for reg in (held, eager):
        reg.register(scans[0], refs[0], data.truth_T(refs[0]))
        reg.register(scans[1], refs[1], data.truth_T(refs[1]))
    before, threshold = held.local_map.points().copy(), held.threshold_m
    offset = so3.exp_se3(np.array([0.0, 0.0, 0.02, 0.3, 0.0, 0.0]))  # a guess off by 0.3 m and a degree
    result = held.register(scans[2], refs[2], data.truth_T(refs[2]) @ offset, update_map=False)
    np.testing.assert_array_equal(held.local_map.points(), before)
    assert held.threshold_m == threshold
    assert "map_update" not in result.timing_ms
    held.insert(result)
    eager_result = eager.register(scans[2], refs[2], data.truth_T(refs[2]) @ offset)
    # The same as registering into the map at once (ICP's threaded sums differ in the last bits).
    np.testing.assert_allclose(result.T_L_B, eager_result.T_L_B, atol=1e-9)
    np.testing.assert_allclose(held.local_map.points(), eager.local_map.points(), atol=1e-9)
    assert held.threshold_m == pytest.approx(eager.threshold_m, rel=1e-9)
    assert held.threshold_m != threshold
    assert len(held.local_map) > len(before) and "map_update" in result.timing_ms


def test_a_guess_slightly_off_orthogonal_is_registered_not_aborted_on() -> None:
    """Sophus (inside kiss-icp) aborts the process on a rotation a few 1e-12 off orthogonal; a guess
    composed over many untrusted scans drifts that far."""
    data = pier_run(0.3)
    params = FrontendParams()
    reg = ScanToMap(params)
    skewed = np.eye(4)
    skewed[:3, :3] += np.array([[0.0, 5e-11, 0.0], [5e-11, 0.0, -3e-11], [0.0, -3e-11, 0.0]])
    for cloud in data.sweeps[:2]:
        c = crop(cloud, params.min_range_m, params.max_range_m)
        ref = reference_time_ns(c)
        result = reg.register(deskew(c, data.T_B_lidar, None, ref), ref, data.truth_T(ref) @ skewed)
        R = result.T_L_B[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    reg.local_map.update(np.zeros((1, 3)), data.truth_T(ref) @ skewed)


def test_the_plane_index_is_rebuilt_as_configured() -> None:
    rng = np.random.default_rng(1)
    wall = rng.uniform(-10, 10, (4000, 3))
    local_map = LocalMap(0.5, 50.0, 20, tree_refresh_updates=3, tree_refresh_change=0.05)
    local_map.update(wall, np.eye(4))
    first = local_map.plane_index()
    local_map.update(wall, np.eye(4))  # the same surfaces again: the voxels are full, the count barely moves
    assert abs(len(local_map) - first[1].shape[0]) <= 0.05 * first[1].shape[0]
    assert local_map.plane_index() is first
    local_map.update(wall + np.array([25.0, 0.0, 0.0]), np.eye(4))  # new surfaces: the count changes, a new tree
    second = local_map.plane_index()
    assert second is not first and second[0].n == len(local_map) == second[1].shape[0]
    for _ in range(2):  # no change, but the age bound: rebuilt at the third update
        local_map.update(wall, np.eye(4))
        assert local_map.plane_index() is second
    local_map.update(wall, np.eye(4))
    assert local_map.plane_index() is not second
    local_map.clear()
    assert local_map.empty() and len(local_map) == 0
    with pytest.raises(ConfigError, match="tree_refresh_updates"):
        LocalMap(0.5, 50.0, 20, tree_refresh_updates=0)
    with pytest.raises(ConfigError, match="tree_refresh_change"):
        LocalMap(0.5, 50.0, 20, tree_refresh_change=1.0)
    with pytest.raises(ConfigError, match="voxel size"):
        LocalMap(0.5, 0.2, 20)


def test_params_refuse_bad_ranges_and_unknown_keys() -> None:
    with pytest.raises(ConfigError, match="max_range_m"):
        validate_mapping(FrontendParams, {"min_range_m": 5.0, "max_range_m": 2.0}, "frontend")
    with pytest.raises(ConfigError, match="unknown key 'voxel'"):
        validate_mapping(FrontendParams, {"voxel": 0.5}, "frontend")
    with pytest.raises(ConfigError, match=r"degeneracy\.planes\.neighbours"):
        validate_mapping(FrontendParams, {"degeneracy": {"planes": {"neighbours": 2}}}, "frontend")
    assert FrontendParams(max_range_m=40.0).map_distance_m == 40.0
