"""The back end's parameters: defaults are the simulated IMU's datasheet numbers inflated, and bad config is
refused with a one-line message."""

from __future__ import annotations

import math

import pytest

from pierlio.core.errors import ConfigError
from pierlio.core.model import validate_mapping
from pierlio.drivers.types import FixQuality
from pierlio.fusion.params import FusionParams, GnssParams, ImuNoiseParams, InitialPriorSigmas
from pierlio.sim.sensors.imu import ImuSpec


def test_imu_defaults_are_the_simulated_device_inflated() -> None:
    sim, est = ImuSpec(), ImuNoiseParams()
    assert est.gyro_noise_density_rad_s_rthz == pytest.approx(2.0 * sim.gyro_noise_density_rad_s_rthz)
    assert est.accel_noise_density_m_s2_rthz == pytest.approx(2.0 * sim.accel_noise_density_m_s2_rthz)
    assert est.gyro_bias_random_walk_rad_s2_rthz == pytest.approx(3.0 * sim.gyro_bias_random_walk_rad_s2_rthz, rel=0.01)
    assert est.accel_bias_random_walk_m_s3_rthz == pytest.approx(3.0 * sim.accel_bias_random_walk_m_s3_rthz, rel=0.01)
    assert est.gyro_bias_initial_sigma_rad_s == pytest.approx(2.0 * math.radians(sim.gyro_turn_on_bias_sigma_deg_s))
    assert est.accel_bias_initial_sigma_m_s2 == pytest.approx(2.0 * sim.accel_turn_on_bias_sigma_mg * 9.80665e-3)


def test_unknown_keys_and_out_of_range_values_are_config_errors() -> None:
    with pytest.raises(ConfigError, match=r"unknown key 'gnss\.gate_prob'"):
        validate_mapping(FusionParams, {"gnss": {"gate_prob": 0.99}}, "fusion.yaml")
    # LIO-SAM's 1e8-style "uninformative" prior is what makes GTSAM's system indeterminate: refused.
    with pytest.raises(ConfigError, match=r"initial\.position_m"):
        validate_mapping(FusionParams, {"initial": {"position_m": 1e8}}, "fusion.yaml")
    with pytest.raises(ConfigError, match="alignment must be at least as strict"):
        validate_mapping(FusionParams, {"gnss": {"min_quality": "rtk_fixed"}}, "fusion.yaml")


def test_quality_names_map_to_the_driver_enum() -> None:
    p = validate_mapping(GnssParams, {"min_quality": "dgnss", "align_min_quality": "rtk_fixed"}, "x")
    assert p.min_fix_quality is FixQuality.DGNSS and p.align_min_fix_quality is FixQuality.RTK_FIXED
    assert InitialPriorSigmas().yaw_rad < InitialPriorSigmas().roll_pitch_rad  # the gauge is tight, tilt is not


def test_the_wildfire_threshold_is_a_setting_and_a_negative_one_is_refused() -> None:
    from pierlio.fusion.smoother import Smoother

    with pytest.raises(ConfigError, match="wildfire_threshold"):
        validate_mapping(FusionParams, {"smoother": {"wildfire_threshold": -0.1}}, "fusion.yaml")
    params = validate_mapping(FusionParams, {"smoother": {"wildfire_threshold": 0.01}}, "fusion.yaml")
    assert params.smoother.wildfire_threshold == 0.01
    assert Smoother(params).latest is None  # iSAM2 accepts it
