"""results.mcap: a run's poses, paths, map and GNSS fixes in Foxglove's well-known JSON schemas.

A user drags the file into Foxglove and sees the run in the 3D panel: per estimator (and the truth) the pose at
every stamp on ``/<name>/pose`` and its path on ``/<name>/path`` (a 1 Hz growing path during playback, the whole
path once at the end), the final map on ``/map`` stamped at the start so it stays visible throughout, and the
GNSS fixes as spheres (green used, red rejected, the reason in the entity's metadata) on ``/gnss/used`` and
``/gnss/rejected``. The fixes are drawn as scene spheres rather than ``foxglove.LocationFix`` because they are
given in L, not in latitude/longitude, and only the 3D panel can place them beside the paths.

Messages are JSON text assembled from per-pose fragments formatted once: a 3000-pose path and a 200k-point map
write in a fraction of a second.
"""

from __future__ import annotations

import base64
import json
import os
import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.writer import Writer
from scipy.spatial.transform import Rotation

from pierlio.benchmarks.ate import MetricsError
from pierlio.core.errors import RecordingError

_ROTATION_TOL = 1e-6  # |R^T R - I| beyond this is not a rotation (float64 poses are far tighter)
_POSE_FMT = '{{"position":{{"x":{!r},"y":{!r},"z":{!r}}},"orientation":{{"x":{!r},"y":{!r},"z":{!r},"w":{!r}}}}}'
_IDENTITY_POSE = _POSE_FMT.format(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)

_USED_RGBA = (0.1, 0.8, 0.1, 0.9)
_REJECTED_RGBA = (0.9, 0.1, 0.1, 0.9)
_Message = tuple[int, str, bytes]  # log time, topic, JSON payload
_Json = dict[str, object]
_NUMERIC = ("UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32", "INT32", "FLOAT32", "FLOAT64")
_PRIMITIVE_KEYS = {
    "Arrow": "arrows",
    "Cube": "cubes",
    "Cylinder": "cylinders",
    "Line": "lines",
    "TriangleList": "triangles",
    "Text": "texts",
    "Model": "models",
}


@dataclass(frozen=True)
class NamedTrajectory:
    """One estimator's (or the truth's) base_link poses in the map frame L, stamps non-decreasing."""

    name: str
    stamps_ns: npt.NDArray[np.int64]  # (n,)
    T_L_B: npt.NDArray[np.float64]  # (n, 4, 4)

    def __post_init__(self) -> None:
        stamps = np.asarray(self.stamps_ns)
        poses = np.asarray(self.T_L_B, dtype=np.float64)
        if stamps.ndim != 1 or stamps.dtype.kind not in "iu":
            raise MetricsError(f"trajectory {self.name!r}: stamps_ns must be a 1-D integer array, got {stamps.dtype}")
        if stamps.size == 0:
            raise MetricsError(f"trajectory {self.name!r} is empty")
        if poses.shape != (stamps.size, 4, 4):
            raise MetricsError(
                f"trajectory {self.name!r}: T_L_B has shape {poses.shape}, expected ({stamps.size}, 4, 4)"
            )
        if not np.isfinite(poses).all():
            raise MetricsError(f"trajectory {self.name!r}: T_L_B holds NaN or infinite values")
        if np.any(np.diff(stamps) < 0):
            raise MetricsError(f"trajectory {self.name!r}: stamps_ns are not in time order")
        R = poses[:, :3, :3]
        off = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
        bad = np.flatnonzero((off > _ROTATION_TOL) | (np.linalg.det(R) <= 0))
        if bad.size:
            raise MetricsError(f"trajectory {self.name!r}: T_L_B[{bad[0]}] is not a rigid transform")
        object.__setattr__(self, "stamps_ns", stamps.astype(np.int64))
        object.__setattr__(self, "T_L_B", poses)


@dataclass(frozen=True)
class GnssMark:
    """One GNSS fix as the estimator judged it, its antenna position expressed in L (NaN when unknown)."""

    stamp_ns: int
    p_L_m: tuple[float, float, float]
    used: bool
    reason: str  # why rejected ("" when used)
    error_m: float | None = None  # horizontal error against truth, when known

    def __post_init__(self) -> None:
        if len(self.p_L_m) != 3:
            raise MetricsError(f"GNSS mark at {self.stamp_ns} ns: p_L_m needs 3 coordinates, got {len(self.p_L_m)}")
        # numpy scalars from the caller's arrays would not serialize to JSON
        object.__setattr__(self, "stamp_ns", int(self.stamp_ns))
        object.__setattr__(self, "p_L_m", tuple(float(v) for v in self.p_L_m))
        object.__setattr__(self, "used", bool(self.used))
        object.__setattr__(self, "error_m", None if self.error_m is None else float(self.error_m))

    @property
    def position_known(self) -> bool:
        return bool(np.isfinite(self.p_L_m).all())


def write_results_mcap(
    path: Path,
    trajectories: Sequence[NamedTrajectory],
    truth: NamedTrajectory | None,
    map_points_L: npt.NDArray[np.float64] | None,
    gnss: Sequence[GnssMark] = (),
    frame_id: str = "map",
    *,
    path_rate_hz: float = 1.0,
    gnss_sphere_m: float = 0.5,
) -> None:
    """Write (or overwrite) ``path``; bad input raises MetricsError, a write failure RecordingError."""
    named = [*trajectories, *([] if truth is None else [NamedTrajectory("truth", truth.stamps_ns, truth.T_L_B)])]
    if not named:
        raise MetricsError("write_results_mcap: no trajectory and no truth to write")
    if path_rate_hz <= 0:
        raise MetricsError(f"path_rate_hz must be positive, got {path_rate_hz}")
    topics = _topic_names([t.name for t in named])
    start_ns = min(int(t.stamps_ns[0]) for t in named)
    if start_ns < 0 or any(m.stamp_ns < 0 for m in gnss):
        raise MetricsError("stamps must be non-negative nanoseconds (Foxglove's time has no sign)")
    frame = json.dumps(frame_id)
    messages: list[_Message] = []
    for traj, base in zip(named, topics, strict=True):
        messages += _trajectory_messages(traj, base, frame, int(1e9 / path_rate_hz))
    if map_points_L is not None:
        messages.append((start_ns, "/map", _point_cloud(map_points_L, start_ns, frame)))
    messages += [_gnss_message(mark, frame_id, gnss_sphere_m) for mark in gnss]
    messages.sort(key=lambda m: m[0])  # stable: a topic's own order survives equal stamps
    channels = [(f"{base}/pose", "foxglove.PoseInFrame", t.name) for base, t in zip(topics, named, strict=True)]
    channels += [(f"{base}/path", "foxglove.PosesInFrame", t.name) for base, t in zip(topics, named, strict=True)]
    if map_points_L is not None:
        channels.append(("/map", "foxglove.PointCloud", ""))
    channels += [("/gnss/used", "foxglove.SceneUpdate", ""), ("/gnss/rejected", "foxglove.SceneUpdate", "")]
    _write(path, channels, messages)


def read_results_summary(path: Path) -> dict[str, int]:
    """Topic -> message count, counted by reading every message back with mcap's reader."""
    try:
        with path.open("rb") as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None:
                raise RecordingError(f"{path}: no MCAP summary section (truncated or still being written)")
            counts = dict.fromkeys((channel.topic for channel in summary.channels.values()), 0)
            counts.update(Counter(channel.topic for _schema, channel, _msg in reader.iter_messages()))
    except OSError as err:
        raise RecordingError(f"{path}: cannot read: {err.strerror or err}") from err
    except McapError as err:
        raise RecordingError(f"{path}: not a readable MCAP file: {err}") from err
    return counts


def _topic_names(names: list[str]) -> list[str]:
    """``/<name>`` per trajectory, characters a topic segment should not hold replaced by '_'."""
    topics = [f"/{re.sub(r'[^A-Za-z0-9_.-]+', '_', name).strip('_')}" for name in names]
    for topic, name in zip(topics, names, strict=True):
        if topic == "/" or topic in ("/map", "/gnss"):
            raise MetricsError(f"trajectory name {name!r} cannot be a topic (empty or reserved)")
    duplicates = sorted({t for t in topics if topics.count(t) > 1})
    if duplicates:
        raise MetricsError(f"trajectory names collide on topics {', '.join(duplicates)}: names must be unique")
    return topics


# Foxglove's schemas, written as the subset of fields these messages carry (every property optional in JSON schema).
def _obj(title: str, description: str, properties: _Json) -> _Json:
    return {"title": title, "description": description, "type": "object", "properties": properties}


def _numbers(*names: str) -> _Json:
    return {name: {"type": "number"} for name in names}


def _time(description: str, title: str = "time", sec_minimum: int | None = 0) -> _Json:
    sec: _Json = {"type": "integer"} if sec_minimum is None else {"type": "integer", "minimum": sec_minimum}
    nsec = {"type": "integer", "minimum": 0, "maximum": 999_999_999}
    return {"type": "object", "title": title, "description": description, "properties": {"sec": sec, "nsec": nsec}}


def _pose(description: str) -> _Json:
    position = _obj("foxglove.Vector3", "Point denoting position in 3D space", _numbers("x", "y", "z"))
    orientation = _obj("foxglove.Quaternion", "Quaternion denoting orientation", _numbers("x", "y", "z", "w"))
    return _obj("foxglove.Pose", description, {"position": position, "orientation": orientation})


def _array(items: _Json, description: str) -> _Json:
    return {"type": "array", "items": items, "description": description}


def _scene_entity() -> _Json:
    sphere = _obj(
        "foxglove.SpherePrimitive",
        "A sphere or ellipsoid",
        {
            "pose": _pose("Centre and orientation of the sphere"),
            "size": _obj("foxglove.Vector3", "Diameter along each axis", _numbers("x", "y", "z")),
            "color": _obj("foxglove.Color", "Colour, components between 0 and 1", _numbers("r", "g", "b", "a")),
        },
    )
    pair = _obj(
        "foxglove.KeyValuePair", "A key with its value", {"key": {"type": "string"}, "value": {"type": "string"}}
    )
    properties: _Json = {
        "timestamp": _time("Timestamp of the entity"),
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _time("Zero keeps the entity until replaced", title="duration", sec_minimum=None),
        "frame_locked": {"type": "boolean"},
        "metadata": _array(pair, "User metadata"),
        "spheres": _array(sphere, "Sphere primitives"),
    }
    for kind in ("Arrow", "Cube", "Cylinder", "Line", "TriangleList", "Text", "Model"):
        # Always written empty (Foxglove expects the arrays), so their items' schema stays a stub.
        stub: _Json = {"title": f"foxglove.{kind}Primitive", "type": "object"}
        properties[_PRIMITIVE_KEYS[kind]] = _array(stub, f"{kind} primitives")
    return _obj("foxglove.SceneEntity", "A visual element in a 3D scene", properties)


def _schemas() -> dict[str, bytes]:
    header: _Json = {"timestamp": _time("Timestamp"), "frame_id": {"type": "string"}}
    numeric = {"title": "foxglove.NumericType", "oneOf": [{"title": t, "const": i} for i, t in enumerate(_NUMERIC)]}
    field_props: _Json = {"name": {"type": "string"}, "offset": {"type": "integer", "minimum": 0}, "type": numeric}
    field = _obj("foxglove.PackedElementField", "A field of each packed element", field_props)
    kinds = [{"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]
    deletion_props: _Json = {
        "timestamp": _time("Deletes matching entities older than this"),
        "type": {"title": "foxglove.SceneEntityDeletionType", "oneOf": kinds},
        "id": {"type": "string"},
    }
    deletion = _obj("foxglove.SceneEntityDeletion", "Remove published entities", deletion_props)
    cloud: _Json = {
        **header,
        "pose": _pose("Origin of the cloud in the frame"),
        "point_stride": {"type": "integer", "minimum": 0},
        "fields": _array(field, "Fields in data"),
        "data": {"type": "string", "contentEncoding": "base64"},
    }
    schemas: dict[str, tuple[str, _Json]] = {
        "foxglove.PoseInFrame": ("A timestamped pose in a frame", {**header, "pose": _pose("Pose")}),
        "foxglove.PosesInFrame": ("Timestamped poses in a frame", {**header, "poses": _array(_pose("Pose"), "Poses")}),
        "foxglove.PointCloud": ("Points packed in a byte array", cloud),
        "foxglove.SceneUpdate": (
            "An update to the entities of a 3D scene",
            {"deletions": _array(deletion, "To delete"), "entities": _array(_scene_entity(), "To add or replace")},
        ),
    }
    return {name: json.dumps(_obj(name, text, props)).encode() for name, (text, props) in schemas.items()}


SCHEMAS = _schemas()


def _stamp(ns: int) -> str:
    return f'{{"sec":{ns // 1_000_000_000},"nsec":{ns % 1_000_000_000}}}'


def _pose_fragments(T_L_B: npt.NDArray[np.float64]) -> list[str]:
    quat_xyzw = Rotation.from_matrix(T_L_B[:, :3, :3]).as_quat()
    rows = np.hstack([T_L_B[:, :3, 3], quat_xyzw]).tolist()
    return [_POSE_FMT.format(*row) for row in rows]  # repr round-trips float64 exactly


def _trajectory_messages(traj: NamedTrajectory, base: str, frame: str, period_ns: int) -> list[_Message]:
    stamps = [int(s) for s in traj.stamps_ns]
    poses = _pose_fragments(traj.T_L_B)
    out: list[_Message] = [
        (s, f"{base}/pose", f'{{"timestamp":{_stamp(s)},"frame_id":{frame},"pose":{p}}}'.encode())
        for s, p in zip(stamps, poses, strict=True)
    ]

    def path_message(stamp: int, fragments: list[str]) -> _Message:
        body = f'{{"timestamp":{_stamp(stamp)},"frame_id":{frame},"poses":[{",".join(fragments)}]}}'
        return stamp, f"{base}/path", body.encode()

    # At each tick the path so far, one pose per tick, ending at the latest pose.
    ticks = np.arange(stamps[0], stamps[-1] + 1, period_ns, dtype=np.int64)
    latest = np.unique(np.searchsorted(traj.stamps_ns, ticks, side="right") - 1)
    for k in range(1, latest.size + 1):
        out.append(path_message(stamps[latest[k - 1]], [poses[i] for i in latest[:k]]))
    out.append(path_message(stamps[-1], poses))
    return out


def _point_cloud(points_L: npt.NDArray[np.float64], stamp_ns: int, frame: str) -> bytes:
    points = np.asarray(points_L, dtype=np.float64)
    points = points.reshape(0, 3) if points.size == 0 else points  # an empty map is an empty cloud
    if points.ndim != 2 or points.shape[1] != 3:
        raise MetricsError(f"map_points_L has shape {points.shape}, expected (m, 3)")
    if not np.isfinite(points).all():
        raise MetricsError("map_points_L holds NaN or infinite values")
    data = base64.b64encode(np.ascontiguousarray(points, dtype="<f4").tobytes()).decode("ascii")
    fields = ",".join(
        f'{{"name":"{axis}","offset":{4 * i},"type":{_NUMERIC.index("FLOAT32")}}}' for i, axis in enumerate("xyz")
    )
    body = (
        f'{{"timestamp":{_stamp(stamp_ns)},"frame_id":{frame},"pose":{_IDENTITY_POSE},'
        f'"point_stride":12,"fields":[{fields}],"data":"{data}"}}'
    )
    return body.encode()


def _gnss_message(mark: GnssMark, frame_id: str, diameter_m: float) -> _Message:
    """A persistent sphere per fix; a fix of unknown position keeps its entity (and reason) but draws nothing."""
    r, g, b, a = _USED_RGBA if mark.used else _REJECTED_RGBA
    spheres = []
    if mark.position_known:
        x, y, z = (float(v) for v in mark.p_L_m)
        position = {"x": x, "y": y, "z": z}
        orientation = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
        size = {"x": diameter_m, "y": diameter_m, "z": diameter_m}
        spheres.append(
            {
                "pose": {"position": position, "orientation": orientation},
                "size": size,
                "color": {"r": r, "g": g, "b": b, "a": a},
            }
        )
    error = "unknown" if mark.error_m is None or not np.isfinite(mark.error_m) else f"{mark.error_m:.3f}"
    metadata = [
        {"key": "used", "value": str(mark.used).lower()},
        {"key": "reason", "value": mark.reason},
        {"key": "error_m", "value": error},
        {"key": "position", "value": "known" if spheres else "unknown"},
    ]
    stamp = {"sec": mark.stamp_ns // 1_000_000_000, "nsec": mark.stamp_ns % 1_000_000_000}
    entity: dict[str, object] = {
        "timestamp": stamp,
        "frame_id": frame_id,
        "id": f"fix-{mark.stamp_ns}",
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": metadata,
        "spheres": spheres,
        **{key: [] for key in _PRIMITIVE_KEYS.values()},
    }
    body = json.dumps({"deletions": [], "entities": [entity]}, allow_nan=False, separators=(",", ":"))
    return mark.stamp_ns, "/gnss/used" if mark.used else "/gnss/rejected", body.encode()


def _write(path: Path, channels: list[tuple[str, str, str]], messages: list[_Message]) -> None:
    """Through a sibling temporary file, so a failed write never leaves a half file under the final name."""
    partial = path.with_name(path.name + ".part")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with partial.open("wb") as stream:
            writer = Writer(stream)
            writer.start(profile="", library="pierlio")
            schema_ids: dict[str, int] = {}
            channel_ids: dict[str, int] = {}
            for topic, schema, estimator in channels:
                if schema not in schema_ids:
                    schema_ids[schema] = writer.register_schema(schema, "jsonschema", SCHEMAS[schema])
                metadata = {"estimator": estimator} if estimator else {}
                channel_ids[topic] = writer.register_channel(topic, "json", schema_ids[schema], metadata)
            sequence: Counter[str] = Counter()
            for log_time, topic, data in messages:
                sequence[topic] += 1
                writer.add_message(channel_ids[topic], log_time, data, log_time, sequence[topic])
            writer.finish()  # type: ignore[no-untyped-call]
        os.replace(partial, path)
    except OSError as err:
        partial.unlink(missing_ok=True)
        raise RecordingError(f"{path}: cannot write: {err.strerror or err}") from err
