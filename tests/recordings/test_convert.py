"""Records <-> ROS messages, through real CDR bytes: every conversion round-trips, the lossy ones as documented."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from pierlio.core.errors import RecordingError
from pierlio.drivers.types import FixQuality, GnssFix, ImuSample, OdometrySample
from pierlio.recordings import convert
from pierlio.recordings.tf import quat_wxyz_from_rotation, rotation_from_quat_wxyz, tf_from_msg, tf_static_to_msg
from pierlio.recordings.typestore import VELODYNE_SCAN, ros2_typestore
from tests.recordings.samples import fix, packet_stream

STORE = ros2_typestore()
finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
stamps = st.integers(0, 2**31 * 10**9 - 1)


def through_cdr(msg: Any) -> Any:
    """Serialize and deserialize: what a bag does to a message."""
    return STORE.deserialize_cdr(STORE.serialize_cdr(msg, msg.__msgtype__), msg.__msgtype__)


def unit_quats() -> st.SearchStrategy[tuple[float, float, float, float]]:
    return st.tuples(finite, finite, finite, finite).filter(lambda q: math.hypot(*q) > 1e-3)


def test_the_store_has_velodyne_types_and_is_built_once() -> None:
    assert ros2_typestore() is STORE
    fields = dict(STORE.fielddefs[VELODYNE_SCAN][1])
    assert set(fields) == {"header", "packets"}
    assert "STATUS_UNKNOWN" in {c[0] for c in STORE.fielddefs["sensor_msgs/msg/NavSatStatus"][0]}  # Jazzy


@settings(max_examples=60, deadline=None)
@given(
    stamp=stamps,
    gyro=st.tuples(finite, finite, finite),
    acc=st.tuples(finite, finite, finite),
    q=st.none() | unit_quats(),
)
def test_imu_round_trip(stamp: int, gyro: tuple[float, float, float], acc: tuple[float, float, float], q: Any) -> None:
    sample = ImuSample(stamp, gyro, acc, q)
    msg = through_cdr(convert.imu_to_msg(sample, "imu_link"))
    assert msg.header.frame_id == "imu_link"
    assert (msg.orientation_covariance[0] == -1.0) == (q is None)  # REP-145: no orientation
    assert convert.imu_from_msg(msg) == sample


def test_imu_with_all_zero_quaternion_has_no_orientation() -> None:
    msg = convert.imu_to_msg(ImuSample(5, (0.0, 0.0, 0.0), (0.0, 0.0, 9.8), (1.0, 0.0, 0.0, 0.0)), "imu")
    msg.orientation.w = 0.0
    msg.orientation_covariance[0] = 0.0
    assert convert.imu_from_msg(msg).quat_wxyz is None


@pytest.mark.parametrize(
    ("quality", "sigma", "status", "back"),
    [
        (FixQuality.NO_FIX, 0.0, -1, FixQuality.NO_FIX),
        (FixQuality.SINGLE, 1.5, 0, FixQuality.SINGLE),
        (FixQuality.DGNSS, 0.7, 1, FixQuality.DGNSS),
        (FixQuality.RTK_FLOAT, 0.2, 2, FixQuality.RTK_FLOAT),
        (FixQuality.RTK_FIXED, 0.02, 2, FixQuality.RTK_FIXED),
        (FixQuality.RTK_FIXED, 0.08, 2, FixQuality.RTK_FLOAT),  # NavSatFix cannot tell: sigma decides
    ],
)
def test_navsatfix_status_and_quality(quality: FixQuality, sigma: float, status: int, back: FixQuality) -> None:
    original = fix(1_700_000_000_000_000_000, quality, sigma)
    msg = through_cdr(convert.gnss_to_msg(original, "gnss"))
    assert msg.status.status == status
    assert msg.position_covariance_type == (0 if quality == FixQuality.NO_FIX else 3)
    got = convert.gnss_from_msg(msg)
    assert got.quality == back
    np.testing.assert_equal(  # NaN == NaN here: a no-fix keeps its NaN position
        (got.stamp_ns, got.lat_deg, got.lon_deg, got.height_m, got.cov_enu_m2),
        (original.stamp_ns, original.lat_deg, original.lon_deg, original.height_m, original.cov_enu_m2),
    )
    assert (got.num_sv, got.h_acc_m, got.v_acc_m, got.time_utc_ns) == (0, None, None, None)


@settings(max_examples=40, deadline=None)
@given(stamp=stamps, lat=st.floats(-90, 90), lon=st.floats(-180, 180), sigma=st.floats(0.001, 50))
def test_navsatfix_position_and_covariance_round_trip(stamp: int, lat: float, lon: float, sigma: float) -> None:
    original = fix(stamp, FixQuality.SINGLE, sigma, lat, lon)
    got = convert.gnss_from_msg(through_cdr(convert.gnss_to_msg(original, "gnss")))
    assert (got.lat_deg, got.lon_deg, got.cov_enu_m2) == (lat, lon, original.cov_enu_m2)
    assert convert.horizontal_sigma_m(got) == pytest.approx(sigma)


def test_navsatfix_unknown_status_is_refused_and_hacc_wins_for_sigma() -> None:
    msg = convert.gnss_to_msg(fix(1, FixQuality.SINGLE, 1.0), "gnss")
    msg.status.status = 7
    with pytest.raises(RecordingError, match="status 7"):
        convert.gnss_from_msg(msg)
    receiver = GnssFix(1, 0.0, 0.0, 0.0, FixQuality.RTK_FIXED, 12, ((4.0, 0, 0), (0, 4.0, 0), (0, 0, 4.0)), 0.01)
    assert convert.horizontal_sigma_m(receiver) == 0.01


@settings(max_examples=40, deadline=None)
@given(
    stamp=stamps,
    p=st.tuples(finite, finite, finite),
    q=unit_quats(),
    v=st.tuples(finite, finite, finite),
    w=st.tuples(finite, finite, finite),
    cov=st.none() | st.lists(st.floats(0.001, 10), min_size=36, max_size=36).map(tuple),
)
def test_odometry_round_trip(stamp: int, p: Any, q: Any, v: Any, w: Any, cov: Any) -> None:
    sample = OdometrySample(stamp, p, q, v, w, "map", "base_link", cov, None)
    msg = through_cdr(convert.odometry_to_msg(sample))
    assert (msg.header.frame_id, msg.child_frame_id) == ("map", "base_link")
    assert not np.any(msg.twist.covariance)  # None is written as zeros
    assert convert.odometry_from_msg(msg) == sample


def test_odometry_covariance_must_be_6x6() -> None:
    sample = OdometrySample(0, (0, 0, 0), (1, 0, 0, 0), (0, 0, 0), (0, 0, 0), pose_covariance=(1.0,) * 35)
    with pytest.raises(RecordingError, match="35 values"):
        convert.odometry_to_msg(sample)


def test_velodyne_scan_round_trip() -> None:
    datagrams = packet_stream(76)
    raw = np.stack([np.frombuffer(dg.payload, np.uint8) for dg in datagrams])
    stamps_ns = np.array([dg.stamp_ns for dg in datagrams])
    msg = through_cdr(convert.packets_to_msg(int(stamps_ns[0]), raw, stamps_ns, "velodyne"))
    assert convert.stamp_to_ns(msg.header.stamp) == stamps_ns[0] and msg.header.frame_id == "velodyne"
    back, back_stamps = convert.packets_from_msg(msg)
    np.testing.assert_array_equal(back, raw)
    np.testing.assert_array_equal(back_stamps, stamps_ns)
    assert convert.datagrams_from_msg(msg) == datagrams
    with pytest.raises(RecordingError, match="1206"):
        convert.packets_to_msg(0, raw[:, :1000], stamps_ns, "velodyne")
    with pytest.raises(RecordingError, match="76 packets but 3"):
        convert.packets_to_msg(0, raw, stamps_ns[:3], "velodyne")


@settings(max_examples=30, deadline=None)
@given(data=st.binary(max_size=3000), text=st.text(max_size=200))
def test_bytes_and_string_round_trip(data: bytes, text: str) -> None:
    assert convert.bytes_from_msg(through_cdr(convert.bytes_to_msg(data))) == data
    assert convert.string_from_msg(through_cdr(convert.string_to_msg(text))) == text


@pytest.mark.parametrize("stamp", [0, 1, 999_999_999, 1_700_000_000_123_456_789, -1])
def test_stamps_round_trip_to_the_nanosecond(stamp: int) -> None:
    t = convert.ns_to_stamp(stamp)
    assert 0 <= t.nanosec < 1_000_000_000 and convert.stamp_to_ns(t) == stamp


def test_stamp_beyond_int32_seconds_is_refused() -> None:
    with pytest.raises(RecordingError, match="int32"):
        convert.ns_to_stamp(2**31 * 10**9)


def test_ros1_store_gets_headers_with_seq() -> None:
    noetic = get_typestore(Stores.ROS1_NOETIC)
    sample = ImuSample(1_700_000_000_000_000_001, (0.1, 0.2, 0.3), (0.0, 0.0, 9.81), None)
    msg = convert.imu_to_msg(sample, "imu", noetic)
    raw = noetic.serialize_ros1(msg, "sensor_msgs/msg/Imu")
    back: Any = noetic.deserialize_ros1(raw, "sensor_msgs/msg/Imu")
    assert back.header.seq == 0 and convert.imu_from_msg(back) == sample


@settings(max_examples=60, deadline=None)
@given(q=unit_quats(), t=st.tuples(finite, finite, finite))
def test_tf_static_round_trip(q: Any, t: Any) -> None:
    T = np.eye(4)
    T[:3, :3] = rotation_from_quat_wxyz(q)
    T[:3, 3] = t
    msg = through_cdr(tf_static_to_msg(42, [("base_link", "velodyne", T), ("base_link", "imu_link", np.eye(4))]))
    back = tf_from_msg(msg)
    assert [(b.stamp_ns, b.parent, b.child) for b in back] == [
        (42, "base_link", "velodyne"),
        (42, "base_link", "imu_link"),
    ]
    np.testing.assert_allclose(back[0].T_parent_child, T, atol=1e-9 * max(1.0, np.abs(t).max()))
    np.testing.assert_array_equal(back[1].T_parent_child, np.eye(4))


def test_quaternion_branches_agree_with_the_matrix() -> None:
    rng = np.random.default_rng(3)
    for q in [*rng.normal(size=(200, 4)), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1), (0.01, 0.7, 0.7, 0)]:
        R = rotation_from_quat_wxyz(q)
        np.testing.assert_allclose(rotation_from_quat_wxyz(quat_wxyz_from_rotation(R)), R, atol=1e-12)


def test_tf_refuses_a_matrix_that_is_not_rigid() -> None:
    with pytest.raises(RecordingError, match="not a rigid"):
        tf_static_to_msg(0, [("a", "b", np.diag([2.0, 1.0, 1.0, 1.0]))])
