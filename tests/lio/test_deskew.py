"""Deskew: IMU-propagated sweeps lie on the world's surfaces like truth-deskewed ones; rigid ones do not."""

from __future__ import annotations

import numpy as np
import pytest

from pierlio.core.errors import NavError
from pierlio.drivers.types import PointCloud
from pierlio.fusion.preintegration import ImuBias
from pierlio.lio import so3
from pierlio.lio.deskew import ConstantVelocity, crop, deskew, reference_time_ns, to_base
from pierlio.lio.propagation import Strapdown
from pierlio.sim.sensors.deskew_check import share_on_surface
from tests.lio.simdata import SECOND_NS, SimData, pier_run

TOL_M = 0.05


def _share(data: SimData, points_B: np.ndarray, ref_ns: int) -> float:
    T = data.truth_T(ref_ns)
    return float(np.mean(data.world.distance_to_surface(points_B @ T[:3, :3].T + T[:3, 3]) <= TOL_M))


def _shares(data: SimData) -> dict[str, list[float]]:
    """Per sweep under the deck: the share of points within 5 cm of the mesh for each way of deskewing."""
    strapdown = Strapdown(data.T_B_imu)
    out: dict[str, list[float]] = {"truth": [], "imu": [], "cv": [], "none": []}
    sweeps = [s for s in data.sweeps if s.stamp_ns > data.run.track.start_ns + 2 * SECOND_NS]
    refs = [reference_time_ns(s) for s in sweeps]
    for i in range(2, min(len(sweeps), 12)):
        cloud, ref, prev = sweeps[i], refs[i], refs[i - 1]
        # Propagation from the state at the previous sweep's end, as the estimator does.
        traj = strapdown.propagate(data.truth_state(prev), ImuBias.zero(), data.imu.between(prev, ref), ref)
        cv = ConstantVelocity(data.truth_T(refs[i - 2]), refs[i - 2], data.truth_T(prev), prev)
        mount = data.scenario.lidar.mount
        out["truth"].append(share_on_surface(cloud, data.run.track, mount, data.world, deskew=True, tol_m=TOL_M))
        out["imu"].append(_share(data, deskew(cloud, data.T_B_lidar, traj, ref), ref))
        out["cv"].append(_share(data, deskew(cloud, data.T_B_lidar, cv, ref), ref))
        out["none"].append(_share(data, deskew(cloud, data.T_B_lidar, None, ref), ref))
    return out


def test_imu_deskewed_sweeps_lie_on_the_mesh_in_waves() -> None:
    shares = _shares(pier_run(0.3))
    imu, truth, none = np.array(shares["imu"]), np.array(shares["truth"]), np.array(shares["none"])
    assert imu.size >= 8
    assert imu.min() >= 0.95, shares
    assert np.all(imu >= truth - 0.005), shares  # as good as deskewing with the true pose of every point
    # Rigid sweeps in 30 cm / 2 s waves: the roll during the sweep throws far points off their surfaces.
    assert none.mean() < imu.mean() - 0.03, shares
    # Constant velocity from the two previous (true) poses misses the wave's angular acceleration.
    assert np.mean(shares["cv"]) < imu.mean(), shares


def test_in_calm_water_every_mode_is_close() -> None:
    shares = _shares(pier_run(0.0))
    assert min(shares["imu"]) >= 0.95, shares
    assert np.mean(shares["none"]) > np.mean(shares["imu"]) - 0.03, shares


def _cloud(xyz: np.ndarray, time_ns: np.ndarray) -> PointCloud:
    n = xyz.shape[0]
    return PointCloud(
        int(time_ns.min()) if n else 0, xyz, np.zeros(n, np.uint8), np.zeros(n, np.uint16), time_ns,
        np.zeros(n, np.uint8),
    )  # fmt: skip


def test_crop_drops_non_finite_and_out_of_range_points() -> None:
    xyz = np.array([[0.3, 0.0, 0.0], [5.0, 0.0, 0.0], [np.nan, 1.0, 1.0], [0.0, np.inf, 0.0], [0.0, 80.0, 0.0]])
    time_ns = np.arange(5, dtype=np.int64) * 1000 + 7
    cropped = crop(_cloud(xyz, time_ns), 1.0, 60.0)
    np.testing.assert_array_equal(cropped.xyz_m, [[5.0, 0.0, 0.0]])
    np.testing.assert_array_equal(cropped.time_ns, [1007])
    assert reference_time_ns(cropped) == 1007 and reference_time_ns(_cloud(xyz, time_ns)) == 4007
    untouched = _cloud(xyz[1:2], time_ns[1:2])
    assert crop(untouched, 1.0, 60.0) is untouched


def test_constant_velocity_is_exact_for_a_constant_twist() -> None:
    """Points measured from a body moving at a constant twist are moved exactly to the reference pose."""
    rng = np.random.default_rng(4)
    xi = np.array([0.05, -0.3, 0.4, 1.0, 0.2, -0.1])  # per second: rad/s then m/s
    T0 = so3.exp_se3(rng.normal(size=6))

    def pose(t_ns: int) -> np.ndarray:
        return np.asarray(T0 @ so3.exp_se3(xi * t_ns / 1e9))

    ref = 100_000_000
    times = rng.integers(0, ref + 1, 300)
    p_W = rng.normal(size=(300, 3)) * 10  # fixed world points
    seen_B = np.array([so3.inverse(pose(int(t))) @ np.append(p, 1.0) for t, p in zip(times, p_W, strict=True)])[:, :3]
    cv = ConstantVelocity(pose(-200_000_000), -200_000_000, pose(-100_000_000), -100_000_000)
    expected = (p_W - pose(ref)[:3, 3]) @ pose(ref)[:3, :3]
    np.testing.assert_allclose(cv.move_points(times, seen_B, ref), expected, atol=1e-9)
    np.testing.assert_allclose(cv.predict(pose(0), 0, ref), pose(ref), atol=1e-12)
    cloud = _cloud(seen_B, times)
    np.testing.assert_allclose(deskew(cloud, np.eye(4), None, ref), to_base(seen_B, np.eye(4)))
    with pytest.raises(NavError, match="time order"):
        ConstantVelocity(pose(0), 5, pose(0), 5)


def test_the_knots_move_points_as_their_own_instants_do() -> None:
    """Deskewing between 5 ms knots against each point's exact instant, in a hard case: a 1 rad/s roll and
    1 m/s over the sweep, points out to 60 m."""
    rng = np.random.default_rng(3)
    n = 30_000
    time_ns = np.sort(rng.integers(0, 100_000_000, n)).astype(np.int64) + 5 * SECOND_NS
    xyz = rng.uniform(-60.0, 60.0, (n, 3))
    cloud = _cloud(xyz, time_ns)
    T_b = so3.transform(so3.exp_so3(np.array([0.1, 0.0, 0.0])), np.array([0.1, 0.0, 0.0]))
    motion = ConstantVelocity(np.eye(4), 4_900_000_000, T_b, 5_000_000_000)  # 1 rad/s roll, 1 m/s
    ref = reference_time_ns(cloud)
    # A mounting turned and offset (folded into the knots' maps; the exact path transforms first).
    mount = so3.transform(so3.exp_so3(np.array([0.0, 0.05, 3.0])), np.array([0.2, 0.0, 0.3]))
    exact = deskew(cloud, mount, motion, ref, step_ns=0)
    grid = deskew(cloud, mount, motion, ref)
    worst = float(np.linalg.norm(grid - exact, axis=1).max())
    # Bound: the chord's sagitta at the farthest point, 104 m x (5 ms x 1 rad/s)^2 / 8 = 0.33 mm (0.3 m more
    # reach from the mounting is within it).
    assert worst < 3.4e-4, worst
    assert worst > 0.0  # the knots are really used


def test_a_sweep_out_of_time_order_is_deskewed_point_for_point_alike() -> None:
    """Drivers may hand a sweep in firing order or not (dual returns, merged packets): the knot slices are
    built on the time-sorted points and every point comes back in its own place."""
    rng = np.random.default_rng(5)
    n = 5_000
    time_ns = np.sort(rng.integers(0, 100_000_000, n)).astype(np.int64) + 5 * SECOND_NS
    xyz = rng.uniform(-30.0, 30.0, (n, 3))
    T_b = so3.transform(so3.exp_so3(np.array([0.05, -0.02, 0.1])), np.array([0.1, 0.05, 0.0]))
    motion = ConstantVelocity(np.eye(4), 4_900_000_000, T_b, 5_000_000_000)
    in_order = deskew(_cloud(xyz, time_ns), np.eye(4), motion, int(time_ns.max()))
    shuffle = rng.permutation(n)
    shuffled = deskew(_cloud(xyz[shuffle], time_ns[shuffle]), np.eye(4), motion, int(time_ns.max()))
    np.testing.assert_allclose(shuffled, in_order[shuffle], atol=1e-12)
    assert float(np.linalg.norm(in_order - xyz, axis=1).max()) > 0.01  # the motion really moved them
