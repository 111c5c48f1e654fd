"""PointCloud2 <-> PointCloud: our layout round-trips; any user's cloud is read by its fields, whatever its
time field, byte order, padding or NaNs."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pierlio.core.errors import RecordingError
from pierlio.drivers.types import PointCloud
from pierlio.recordings.convert import make_header
from pierlio.recordings.pointcloud2 import POINT_STEP, cloud_from_msg, cloud_to_msg, has_point_times
from pierlio.recordings.typestore import POINTCLOUD2, ros2_typestore
from tests.recordings.samples import T0_NS, cloud

STORE = ros2_typestore()
_CODES = {"i1": 1, "u1": 2, "i2": 3, "u2": 4, "i4": 5, "u4": 6, "f4": 7, "f8": 8, "i8": 9, "u8": 10}  # 9, 10: PCL
FLOAT32_TIME_NS = 5  # float32 seconds below 0.125 s: half an ulp is 3.7 ns, plus rounding


def through_cdr(msg: Any) -> Any:
    return STORE.deserialize_cdr(STORE.serialize_cdr(msg, POINTCLOUD2), POINTCLOUD2)


def user_cloud(
    columns: dict[str, np.ndarray],
    stamp_ns: int,
    big_endian: bool = False,
    height: int = 1,
    row_pad: int = 0,
    point_pad: int = 0,
) -> Any:
    """A PointCloud2 as another driver would build it: fields in the given order, packed plus padding."""
    order = ">" if big_endian else "<"
    names = list(columns)
    codes = [columns[k].dtype.str[1:] for k in names]
    offsets = np.concatenate([[0], np.cumsum([np.dtype(c).itemsize for c in codes])]).tolist()
    step = offsets[-1] + point_pad
    n = len(columns[names[0]])
    width = n // height
    formats = [order + c for c in codes]
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets[:-1], "itemsize": step})
    points: Any = np.zeros(n, dtype=dtype)
    for name in names:
        points[name] = columns[name]
    rows = points.view(np.uint8).reshape(height, width * step)
    data = np.concatenate([rows, np.full((height, row_pad), 0xAB, np.uint8)], axis=1).reshape(-1)
    field = STORE.types["sensor_msgs/msg/PointField"]
    fields = [
        field(name=k, offset=o, datatype=_CODES[c], count=1) for k, o, c in zip(names, offsets, codes, strict=False)
    ]
    return STORE.types[POINTCLOUD2](
        header=make_header(stamp_ns, "lidar"),
        height=height,
        width=width,
        fields=fields,
        is_bigendian=big_endian,
        point_step=step,
        row_step=width * step + row_pad,
        data=data,
        is_dense=False,
    )


@settings(max_examples=25, deadline=None)
@given(n=st.integers(0, 2000), seed=st.integers(0, 2**32 - 1))
def test_our_layout_round_trips(n: int, seed: int) -> None:
    original = cloud(np.random.default_rng(seed), T0_NS, n)
    msg = through_cdr(cloud_to_msg(original, "velodyne"))
    assert (msg.point_step, msg.row_step, msg.height, msg.width) == (POINT_STEP, POINT_STEP * n, 1, n)
    assert [f.name for f in msg.fields][:6] == ["x", "y", "z", "intensity", "ring", "time"]
    assert msg.is_dense and not msg.is_bigendian
    read = cloud_from_msg(msg)
    got = read.cloud
    assert got.stamp_ns == original.stamp_ns and read.time_field == "time" and read.dropped_non_finite == 0
    np.testing.assert_array_equal(got.xyz_m, original.xyz_m)
    for name in ("intensity", "ring", "return_type"):
        np.testing.assert_array_equal(getattr(got, name), getattr(original, name))
    assert np.all(np.abs(got.time_ns - original.time_ns) <= FLOAT32_TIME_NS)


def test_velodyne_offsets_are_kept() -> None:
    msg = cloud_to_msg(cloud(np.random.default_rng(0), T0_NS, 3), "velodyne")
    layout = {f.name: (f.offset, f.datatype) for f in msg.fields}
    assert layout == {
        "x": (0, 7),
        "y": (4, 7),
        "z": (8, 7),
        "intensity": (12, 7),
        "ring": (16, 4),
        "time": (18, 7),
        "return_type": (22, 2),
    }


REL_NS = np.array([0, 1_234_567, 50_000_000, 99_999_000], dtype=np.int64)


@pytest.mark.parametrize(
    ("name", "values", "stamp_ns", "expected_ns", "encoding"),
    [
        ("time", (REL_NS / 1e9).astype(np.float32), T0_NS, T0_NS + REL_NS, "float32 'time' s relative"),
        ("timestamp", (T0_NS + REL_NS) / 1e9, T0_NS, T0_NS + REL_NS, "float64 'timestamp' s absolute"),
        ("t", REL_NS.astype(np.uint32), T0_NS, T0_NS + REL_NS, "uint32 't' ns relative"),  # Ouster
        ("time_stamp", (T0_NS + REL_NS).astype(np.uint64), T0_NS, T0_NS + REL_NS, "uint64 'time_stamp' ns absolute"),
        # Stamped at the sweep's end: offsets are negative, the sweep starts 0.1 s before the header.
        (
            "time",
            ((REL_NS - 100_000_000) / 1e9).astype(np.float32),
            T0_NS,
            T0_NS + REL_NS - 100_000_000,
            "float32 'time' s relative",
        ),
        ("timestamp", (T0_NS + REL_NS).astype(np.float64), T0_NS, T0_NS + REL_NS, "float64 'timestamp' ns absolute"),
        ("time", (REL_NS / 1e9).astype(np.float64), 3_000_000_000, 3_000_000_000 + REL_NS, "float64 'time' s relative"),
        ("time", (3_000_000_000 + REL_NS) / 1e9, 3_000_000_000, 3_000_000_000 + REL_NS, "float64 'time' s absolute"),
    ],
)
def test_time_field_variants(
    name: str, values: np.ndarray, stamp_ns: int, expected_ns: np.ndarray, encoding: str
) -> None:
    xyz = np.arange(12, dtype=np.float32).reshape(4, 3)
    msg = user_cloud({"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], name: values}, stamp_ns)
    read = cloud_from_msg(msg)
    assert read.time_field == name and read.time_encoding == encoding
    # float64 absolute: half an ulp is 119 ns at 1.7e9 s and 128 ns at 1.7e18 ns; nothing can do better.
    tolerance = 130 if values.dtype == np.float64 and "absolute" in encoding else FLOAT32_TIME_NS
    assert np.all(np.abs(read.cloud.time_ns - expected_ns) <= tolerance)
    assert read.cloud.stamp_ns == min(stamp_ns, int(read.cloud.time_ns.min()))  # the sweep's start
    assert has_point_times(read.cloud)


def test_big_endian_padded_rows_and_height() -> None:
    rng = np.random.default_rng(7)
    n = 64
    xyz = rng.normal(0, 10, (n, 3)).astype(np.float64)
    cols: dict[str, Any] = {
        "intensity": rng.uniform(0, 300, n).astype(np.float32),
        "x": xyz[:, 0],
        "y": xyz[:, 1],
        "z": xyz[:, 2],
        "ring": rng.integers(0, 32, n).astype(np.uint8),
        "t": rng.integers(0, 10**8, n).astype(np.uint32),
    }
    msg = through_cdr(user_cloud(cols, T0_NS, big_endian=True, height=4, row_pad=5, point_pad=3))
    got = cloud_from_msg(msg).cloud
    np.testing.assert_array_equal(got.xyz_m, xyz)
    np.testing.assert_array_equal(got.ring, cols["ring"])
    np.testing.assert_array_equal(got.time_ns, T0_NS + cols["t"].astype(np.int64))
    np.testing.assert_array_equal(got.intensity, np.clip(np.rint(cols["intensity"]), 0, 255).astype(np.uint8))
    np.testing.assert_array_equal(got.return_type, 0)


def test_nan_points_are_dropped_and_counted() -> None:
    x = np.array([1.0, np.nan, 3.0, 4.0, np.inf], dtype=np.float32)
    t = np.array([0.0, 0.01, np.nan, 0.03, 0.04], dtype=np.float32)
    read = cloud_from_msg(
        user_cloud({"x": x, "y": np.zeros(5, np.float32), "z": np.zeros(5, np.float32), "time": t}, T0_NS)
    )
    assert read.dropped_non_finite == 3
    np.testing.assert_array_equal(read.cloud.xyz_m[:, 0], [1.0, 4.0])
    assert len(read.cloud.time_ns) == len(read.cloud.intensity) == 2


def test_no_time_field_gives_header_stamp_and_says_so() -> None:
    z = np.zeros(3, np.float32)
    read = cloud_from_msg(user_cloud({"x": np.ones(3, np.float32), "y": z, "z": z, "intensity": z}, T0_NS))
    assert read.time_field is None and not has_point_times(read.cloud)
    np.testing.assert_array_equal(read.cloud.time_ns, T0_NS)
    np.testing.assert_array_equal(read.cloud.ring, 0)


def test_missing_xyz_and_nonsense_times_are_clear_errors() -> None:
    z = np.zeros(3, np.float32)
    with pytest.raises(RecordingError, match="no field z"):
        cloud_from_msg(user_cloud({"x": z, "y": z, "intensity": z}, T0_NS))
    with pytest.raises(RecordingError, match="time field uint32 't'"):
        cloud_from_msg(user_cloud({"x": z, "y": z, "z": z, "t": np.array([0, 5, 4_000_000_000], np.uint32)}, T0_NS))


def test_short_data_is_refused() -> None:
    z = np.zeros(4, np.float32)
    msg = user_cloud({"x": z, "y": z, "z": z}, T0_NS)
    msg.data = msg.data[:-1]
    with pytest.raises(RecordingError, match="too few"):
        cloud_from_msg(msg)


def test_writer_refuses_inconsistent_arrays() -> None:
    good = cloud(np.random.default_rng(1), T0_NS, 5)
    bad = PointCloud(good.stamp_ns, good.xyz_m, good.intensity[:4], good.ring, good.time_ns, good.return_type)
    with pytest.raises(RecordingError, match="intensity"):
        cloud_to_msg(bad, "velodyne")
