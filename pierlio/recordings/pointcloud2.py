"""``sensor_msgs/PointCloud2`` <-> PointCloud, all in numpy (one structured view, no per-point Python).

Writing: fields x y z intensity (float32, offsets 0 4 8 12), ring (uint16, 16), time (float32 seconds from
the header stamp = PointCloud.stamp_ns, 18), as ros-drivers/velodyne lays them out, plus return_type
(uint8, 22) and one pad byte: point_step 24, so that a dual-return cloud survives a round trip; readers that
go by field offsets (PCL, every ROS tool) see the usual XYZIRT cloud. Little endian, height 1, is_dense.

Reading any user's cloud: the fields are mapped to a structured dtype of itemsize point_step (endianness,
row_step padding and height honoured). x y z are required; intensity (clipped to 0..255) and ring are 0 when
absent. The per-point time comes from the first of ``time``, ``t``, ``timestamp``, ``time_stamp``; float
fields are seconds, integer fields nanoseconds (a float that makes no sense as seconds is tried as
nanoseconds, as some drivers write); values within ``RELATIVE_MAX_NS`` of zero are offsets from the header
stamp (negative when the stamp is the sweep's end), values within ``ABSOLUTE_WINDOW_NS`` of the header stamp
are absolute. A header stamp itself within 1 s of zero makes the two look alike; such times are read as
relative. Without a time field every point gets the header stamp: ``has_point_times`` is then False and the
estimator must not deskew. Points with a non-finite coordinate or time are dropped and counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.typesys.store import Typestore

from pierlio.core.errors import RecordingError
from pierlio.drivers.types import PointCloud
from pierlio.recordings.convert import NS_PER_S, make_header, stamp_to_ns
from pierlio.recordings.typestore import POINTCLOUD2, ros2_typestore

POINT_STEP = 24
TIME_FIELDS = ("time", "t", "timestamp", "time_stamp")
RELATIVE_MAX_NS = NS_PER_S  # a sweep lasts 0.1 s; 1 s leaves room for slow sensors and late stamps
ABSOLUTE_WINDOW_NS = 10 * NS_PER_S

# sensor_msgs/PointField datatype codes -> numpy type codes (byte order added per message). 9 and 10 are not
# in the ROS message but PCL's PCLPointField INT64/UINT64, which drivers use for nanosecond stamps.
_DATATYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8", 9: "i8", 10: "u8"}
_INT8, _UINT8, _UINT16, _FLOAT32 = 1, 2, 4, 7
# (name, offset, datatype) of what we write.
_WRITE_FIELDS = (
    ("x", 0, _FLOAT32),
    ("y", 4, _FLOAT32),
    ("z", 8, _FLOAT32),
    ("intensity", 12, _FLOAT32),
    ("ring", 16, _UINT16),
    ("time", 18, _FLOAT32),
    ("return_type", 22, _UINT8),
)
_WRITE_DTYPE = np.dtype(
    {
        "names": [f[0] for f in _WRITE_FIELDS],
        "formats": ["<" + _DATATYPES[f[2]] for f in _WRITE_FIELDS],
        "offsets": [f[1] for f in _WRITE_FIELDS],
        "itemsize": POINT_STEP,
    }
)


@dataclass(frozen=True, slots=True)
class CloudRead:
    """A decoded cloud and how it was read: ``time_field`` is the field the point times came from (None:
    there was none, every point carries the header stamp), ``time_encoding`` says how it was interpreted."""

    cloud: PointCloud
    dropped_non_finite: int
    time_field: str | None
    time_encoding: str


def has_point_times(cloud: PointCloud) -> bool:
    """False when every point carries the sweep's stamp: the source had no per-point time (no real
    spinning sweep is instantaneous), so the points cannot be deskewed."""
    return bool(len(cloud)) and bool(np.any(cloud.time_ns != cloud.stamp_ns))


def cloud_to_msg(cloud: PointCloud, frame_id: str, store: Typestore | None = None) -> Any:
    """A PointCloud2 of the sweep, stamped ``cloud.stamp_ns``; point times are written relative to it."""
    s = store if store is not None else ros2_typestore()
    n = len(cloud)
    if cloud.xyz_m.ndim != 2 or cloud.xyz_m.shape[1] != 3:
        raise RecordingError(f"point cloud xyz_m has shape {cloud.xyz_m.shape}, expected (n, 3)")
    for name in ("intensity", "ring", "time_ns", "return_type"):
        if getattr(cloud, name).shape != (n,):
            raise RecordingError(f"point cloud {name} has shape {getattr(cloud, name).shape}, expected ({n},)")
    points = np.zeros(n, dtype=_WRITE_DTYPE)  # zeros: the pad byte must not carry stale memory into the bag
    points["x"], points["y"], points["z"] = cloud.xyz_m[:, 0], cloud.xyz_m[:, 1], cloud.xyz_m[:, 2]
    points["intensity"] = cloud.intensity
    points["ring"] = cloud.ring
    points["time"] = (cloud.time_ns - cloud.stamp_ns) / NS_PER_S
    points["return_type"] = cloud.return_type
    field_type = s.types["sensor_msgs/msg/PointField"]
    fields = [field_type(name=name, offset=offset, datatype=dt, count=1) for name, offset, dt in _WRITE_FIELDS]
    return s.types[POINTCLOUD2](
        header=make_header(cloud.stamp_ns, frame_id, s),
        height=1,
        width=n,
        fields=fields,
        is_bigendian=False,
        point_step=POINT_STEP,
        row_step=POINT_STEP * n,
        data=points.view(np.uint8).reshape(-1),
        is_dense=True,
    )


def _field_dtype(msg: Any, names: list[str]) -> np.dtype[np.void]:
    """A structured dtype over one point holding the wanted fields (first element of multi-count ones)."""
    order = ">" if msg.is_bigendian else "<"
    by_name: dict[str, Any] = {}
    for field in msg.fields:
        by_name.setdefault(str(field.name), field)
    formats, offsets = [], []
    for name in names:
        field = by_name[name]
        code = _DATATYPES.get(int(field.datatype))
        if code is None:
            raise RecordingError(f"PointCloud2 field '{name}' has unknown datatype {int(field.datatype)}")
        if int(field.offset) + np.dtype(code).itemsize > int(msg.point_step):
            raise RecordingError(f"PointCloud2 field '{name}' at offset {field.offset} overruns point_step")
        formats.append(order + code)
        offsets.append(int(field.offset))
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": int(msg.point_step)})


def _point_rows(msg: Any) -> npt.NDArray[np.uint8]:
    """The point bytes, row padding removed: a flat uint8 array of height * width * point_step."""
    height, width, step, row_step = int(msg.height), int(msg.width), int(msg.point_step), int(msg.row_step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if height * width == 0:
        return data[:0]
    if step <= 0 or row_step < width * step:
        raise RecordingError(f"PointCloud2 point_step {step} / row_step {row_step} cannot hold {width} points")
    if data.size < (height - 1) * row_step + width * step:
        raise RecordingError(f"PointCloud2 data has {data.size} bytes, too few for {height} x {width} points")
    if row_step == width * step:
        return data[: height * row_step]
    if data.size < height * row_step:  # the last row's padding may be left out
        data = np.concatenate([data, np.zeros(height * row_step - data.size, dtype=np.uint8)])
    return np.ascontiguousarray(data[: height * row_step].reshape(height, row_step)[:, : width * step]).reshape(-1)


def cloud_from_msg(msg: Any) -> CloudRead:
    """Decode any PointCloud2 with x y z fields into a PointCloud with absolute int64 point times."""
    present = {str(f.name) for f in msg.fields}
    missing = [axis for axis in ("x", "y", "z") if axis not in present]
    if missing:
        raise RecordingError(f"PointCloud2 has no field {', '.join(missing)} (fields: {', '.join(sorted(present))})")
    time_field = next((name for name in TIME_FIELDS if name in present), None)
    wanted = ["x", "y", "z", *(n for n in ("intensity", "ring", "return_type") if n in present)]
    if time_field is not None:
        wanted.append(time_field)
    points = _point_rows(msg).view(_field_dtype(msg, wanted))
    header_ns = stamp_to_ns(msg.header.stamp)
    xyz = np.stack([points["x"], points["y"], points["z"]], axis=1).astype(np.float64)
    keep = np.all(np.isfinite(xyz), axis=1)
    if time_field is not None and points[time_field].dtype.kind == "f":
        keep &= np.isfinite(points[time_field])
    points, xyz = points[keep], xyz[keep]
    if time_field is None:
        time_ns, encoding = np.full(len(points), header_ns, dtype=np.int64), "none: header stamp"
    else:
        time_ns, encoding = _times_ns(points[time_field], header_ns, time_field)
    stamp_ns = min(header_ns, int(time_ns.min())) if time_ns.size else header_ns
    cloud = PointCloud(
        stamp_ns=stamp_ns,
        xyz_m=xyz,
        intensity=_as_uint(points, "intensity", np.uint8),
        ring=_as_uint(points, "ring", np.uint16),
        time_ns=time_ns,
        return_type=_as_uint(points, "return_type", np.uint8),
    )
    return CloudRead(cloud, int(np.count_nonzero(~keep)), time_field, encoding)


def _as_uint(points: npt.NDArray[np.void], name: str, dtype: type[np.unsignedinteger[Any]]) -> Any:
    """An optional field as unsigned integers, rounded and clipped to the type's range; 0 when absent."""
    if name not in (points.dtype.names or ()):
        return np.zeros(len(points), dtype=dtype)
    values = np.nan_to_num(points[name].astype(np.float64), nan=0.0)
    return np.clip(np.rint(values), 0, np.iinfo(dtype).max).astype(dtype)


def _times_ns(raw: npt.NDArray[Any], header_ns: int, name: str) -> tuple[npt.NDArray[np.int64], str]:
    """Per-point times to absolute ns, trying the field's unit interpretations in turn (see the module doc)."""
    kind = f"{raw.dtype.name} '{name}'"
    if raw.size == 0:
        return np.empty(0, dtype=np.int64), f"{kind}: empty"
    if raw.dtype.kind in "iu":
        ns = raw.astype(np.int64)
        if np.max(np.abs(ns)) <= RELATIVE_MAX_NS:
            return header_ns + ns, f"{kind} ns relative"
        if np.max(np.abs(ns - header_ns)) <= ABSOLUTE_WINDOW_NS:
            return ns, f"{kind} ns absolute"
    else:
        values = raw.astype(np.float64)
        for unit, per_unit in (("s", NS_PER_S), ("ns", 1)):
            if np.max(np.abs(values)) * per_unit <= RELATIVE_MAX_NS:
                return header_ns + np.rint(values * per_unit).astype(np.int64), f"{kind} {unit} relative"
            # Subtract whole units of the stamp first: float64 seconds keep sub-microsecond detail that way.
            base = header_ns // per_unit
            offset_ns = (values - base) * per_unit - (header_ns - base * per_unit)
            if np.max(np.abs(offset_ns)) <= ABSOLUTE_WINDOW_NS:
                return header_ns + np.rint(offset_ns).astype(np.int64), f"{kind} {unit} absolute"
    low, high = float(np.min(raw)), float(np.max(raw))
    raise RecordingError(
        f"PointCloud2 time field {kind} spans {low:g}..{high:g}: neither offsets from nor absolute times near "
        f"the header stamp {header_ns} ns (in s or ns)"
    )
