"""Initialization in motion, on a short simulated under-pier run in 30 cm waves with a datasheet-noisy IMU."""

from __future__ import annotations

import numpy as np
import pytest

from pierlio.lio.config import EstimatorConfig, InitParams
from pierlio.lio.deskew import crop
from pierlio.lio.initialization import Initializer, InitResult
from pierlio.lio.registration import ScanToMap
from tests.lio.simdata import SimData, pier_run


def _initialize(data: SimData, refine_passes: int) -> InitResult:
    config = EstimatorConfig(init=InitParams(refine_passes=refine_passes))
    frontend = ScanToMap(config.frontend)
    init = Initializer(config.init, config.fusion.imu, frontend, data.T_B_lidar, data.T_B_imu)
    for cloud in data.sweeps:
        init.add_scan(crop(cloud, config.frontend.min_range_m, config.frontend.max_range_m), data.imu)
        if init.result is not None:
            return init.result
    pytest.fail(f"no initialization: {init.last_failure}")


def _errors(data: SimData, result: InitResult) -> tuple[np.ndarray, np.ndarray]:
    """(height errors m, vertical velocity errors m/s) of the window's scans, heights relative to the first."""
    z = np.array([T[2, 3] for T in result.T_L_B])
    z_true = np.array([data.truth_T(s.stamp_ns)[2, 3] for s in result.scans])
    vz = np.array([v[2] for v in result.v_L])
    vz_true = np.array([data.truth_state(s.stamp_ns).v_L[2] for s in result.scans])
    return (z - z[0]) - (z_true - z_true[0]), vz - vz_true


@pytest.mark.parametrize(("wave_height_m", "noisy_imu"), [(0.3, True), (0.15, True), (0.3, False)])
def test_the_imu_predicted_pass_tracks_the_heave_the_first_pass_lags(wave_height_m: float, noisy_imu: bool) -> None:
    """The first pass predicts translation at constant velocity; under the deck, where the map pins height
    weakly, its heights lagged the heave (measured: 0.11, 0.36 and 0.12 m worst over the window in these three
    cases). The second, IMU-predicted pass: 0.03, 0.08 and 0.07 m (the
    vertical velocities, 0.003, 0.042 and 0.001 m/s RMS, came out 0.003, 0.021 and 0.018)."""
    data = pier_run(wave_height_m, 6.0, noisy_imu=noisy_imu)
    dz_first, dv_first = _errors(data, _initialize(data, refine_passes=0))
    dz, dv = _errors(data, _initialize(data, refine_passes=1))
    rms_first, rms = np.sqrt(np.mean(dv_first**2)), np.sqrt(np.mean(dv**2))
    print(f"window height error max {np.abs(dz_first).max():.3f} -> {np.abs(dz).max():.3f} m, "
          f"vertical velocity RMS {rms_first:.3f} -> {rms:.3f} m/s")  # fmt: skip
    assert np.abs(dz).max() <= 0.1
    assert np.abs(dz).max() < 0.75 * np.abs(dz_first).max()
