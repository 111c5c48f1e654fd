"""Writing measurement records into a rosbag2 (MCAP or sqlite3), as the simulator and tools need.

A thin layer over rosbags' ``rosbag2.Writer`` (format version 9, the newest rosbags 0.11 writes): one
connection per topic, made when the topic is first written; messages serialized with the project's type
store. ``log_ns`` is when the message would have been received; the records carry their own header stamps.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Connection, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

from pierlio.core.errors import RecordingError
from pierlio.drivers.types import GnssFix, ImuSample, OdometrySample, PointCloud
from pierlio.recordings import convert
from pierlio.recordings.pointcloud2 import cloud_to_msg
from pierlio.recordings.tf import tf_static_to_msg
from pierlio.recordings.typestore import ros2_typestore

StorageFormat = Literal["mcap", "sqlite3"]
ROSBAG2_VERSION: Literal[9] = 9
TF_STATIC_TOPIC = "/tf_static"
_PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
_DEFAULT_TIME = QosTime(0, 0)  # rmw's "unspecified": the middleware default (infinite)

# What tf2's StaticTransformBroadcaster offers: a late subscriber still gets the transforms on replay.
TF_STATIC_QOS = Qos(
    history=QosHistory.KEEP_LAST,
    depth=1,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.TRANSIENT_LOCAL,
    deadline=_DEFAULT_TIME,
    lifespan=_DEFAULT_TIME,
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=_DEFAULT_TIME,
    avoid_ros_namespace_conventions=False,
)


class BagWriter:
    """A new rosbag2 at ``path`` (a folder; refuses to overwrite anything). Use as a context manager: on a
    clean exit the index and metadata.yaml are written, after an exception the bag is left unfinished."""

    def __init__(self, path: Path, storage: StorageFormat = "mcap") -> None:
        if storage not in _PLUGINS:
            raise RecordingError(f"{path}: unknown storage '{storage}' (choose mcap or sqlite3)")
        if path.exists():
            raise RecordingError(f"{path}: already exists; a bag is never overwritten")
        self.path = path
        self._writer = Writer(path, version=ROSBAG2_VERSION, storage_plugin=_PLUGINS[storage])
        self._store = ros2_typestore()
        self._connections: dict[str, Connection] = {}
        self._is_open = False

    def __enter__(self) -> BagWriter:
        try:
            self._writer.open()
        except (WriterError, OSError) as err:
            raise RecordingError(f"{self.path}: cannot create bag: {err}") from err
        self._is_open = True
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._is_open = False
        if exc_type is not None:
            self._writer.abort()
            return
        try:
            self._writer.close()
        except (WriterError, OSError) as err:
            raise RecordingError(f"{self.path}: cannot finish bag: {err}") from err

    def set_metadata(self, key: str, value: str) -> None:
        """Store ``key: value`` in the bag's metadata.yaml ``custom_data`` (rosbag2 v6+), e.g. a scenario id."""
        if not isinstance(value, str):
            raise RecordingError(f"metadata value for '{key}' must be a string, not {type(value).__name__}")
        self._writer.set_custom_data(key, value)

    # -- one method per record kind -------------------------------------------------------------------

    def write_imu(self, topic: str, log_ns: int, sample: ImuSample, frame_id: str) -> None:
        self._write(topic, log_ns, convert.imu_to_msg(sample, frame_id, self._store))

    def write_gnss(self, topic: str, log_ns: int, fix: GnssFix, frame_id: str) -> None:
        self._write(topic, log_ns, convert.gnss_to_msg(fix, frame_id, self._store))

    def write_odometry(self, topic: str, log_ns: int, sample: OdometrySample) -> None:
        self._write(topic, log_ns, convert.odometry_to_msg(sample, self._store))

    def write_points(self, topic: str, log_ns: int, cloud: PointCloud, frame_id: str) -> None:
        self._write(topic, log_ns, cloud_to_msg(cloud, frame_id, self._store))

    def write_packets(
        self,
        topic: str,
        log_ns: int,
        header_stamp_ns: int,
        packets: npt.NDArray[np.uint8],
        packet_stamps_ns: npt.ArrayLike,
        frame_id: str,
    ) -> None:
        """One ``velodyne_msgs/VelodyneScan`` of (n, 1206) packets, each with its own stamp."""
        msg = convert.packets_to_msg(header_stamp_ns, packets, packet_stamps_ns, frame_id, self._store)
        self._write(topic, log_ns, msg)

    def write_bytes(self, topic: str, log_ns: int, data: bytes) -> None:
        """Raw device bytes (one receiver burst) as ``std_msgs/UInt8MultiArray``."""
        self._write(topic, log_ns, convert.bytes_to_msg(data, self._store))

    def write_string(self, topic: str, log_ns: int, text: str) -> None:
        self._write(topic, log_ns, convert.string_to_msg(text, self._store))

    def write_tf_static(
        self, log_ns: int, transforms: Sequence[tuple[str, str, npt.ArrayLike]], stamp_ns: int | None = None
    ) -> None:
        """(parent, child, T_parent_child) transforms on /tf_static, stamped ``stamp_ns`` (default: log time),
        offered transient-local as tf2 does."""
        msg = tf_static_to_msg(log_ns if stamp_ns is None else stamp_ns, transforms, self._store)
        self._write(TF_STATIC_TOPIC, log_ns, msg)

    # -- plumbing --------------------------------------------------------------------------------------

    def _write(self, topic: str, log_ns: int, msg: Any) -> None:
        if not self._is_open:
            raise RecordingError(f"{self.path}: bag is not open (use BagWriter as a context manager)")
        if not 0 <= int(log_ns) < 2**63:
            raise RecordingError(f"{self.path}: log time {log_ns} ns on {topic} is negative or too large")
        connection = self._connection(topic, msg.__msgtype__)
        try:
            self._writer.write(connection, int(log_ns), self._store.serialize_cdr(msg, connection.msgtype))
        except (WriterError, OSError) as err:
            raise RecordingError(f"{self.path}: cannot write to {topic}: {err}") from err

    def _connection(self, topic: str, msgtype: str) -> Connection:
        connection = self._connections.get(topic)
        if connection is None:
            qos = [TF_STATIC_QOS] if topic == TF_STATIC_TOPIC else []
            try:
                connection = self._writer.add_connection(
                    topic, msgtype, typestore=self._store, offered_qos_profiles=qos
                )
            except WriterError as err:
                raise RecordingError(f"{self.path}: cannot add topic {topic}: {err}") from err
            self._connections[topic] = connection
        elif connection.msgtype != msgtype:
            raise RecordingError(f"{self.path}: topic {topic} is {connection.msgtype}; cannot write a {msgtype}")
        return connection
