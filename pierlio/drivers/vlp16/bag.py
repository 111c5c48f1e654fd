"""`velodyne_msgs/msg/VelodyneScan` messages from rosbag2 (sqlite3, MCAP) and ROS1 bags, via AnyReader.

The message type is not in rosbags' default store, so it is registered from its definition; bags that
embed their own definitions (ROS1, MCAP) work as well.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from pierlio.core.errors import RecordingError
from pierlio.drivers.vlp16.packet import Datagram

DEFAULT_TOPIC = "/velodyne_packets"
SCAN_TYPE = "velodyne_msgs/msg/VelodyneScan"
_PACKET_DEF = "builtin_interfaces/Time stamp\nuint8[1206] data\n"
_SCAN_DEF = "std_msgs/Header header\nvelodyne_msgs/VelodynePacket[] packets\n"


def register_velodyne_types(store: Any) -> Any:
    """Add ``velodyne_msgs/msg/VelodynePacket`` and ``VelodyneScan`` (as ros-drivers/velodyne defines them)."""
    types = get_types_from_msg(_PACKET_DEF, "velodyne_msgs/msg/VelodynePacket")
    types.update(get_types_from_msg(_SCAN_DEF, SCAN_TYPE))
    store.register(types)
    return store


def velodyne_typestore() -> Any:
    """The ROS 2 Humble type store plus the two velodyne_msgs types."""
    return register_velodyne_types(get_typestore(Stores.ROS2_HUMBLE))


def _bag_location(path: Path) -> Path:
    """A rosbag2 is a folder; accept one of its storage files too."""
    if path.is_file() and path.suffix in {".db3", ".mcap"} and (path.parent / "metadata.yaml").is_file():
        return path.parent
    return path


def read_bag_packets(path: Path, topic: str = DEFAULT_TOPIC) -> Iterator[Datagram]:
    """Every packet of every scan message on ``topic``, stamped with the packet's own stamp."""
    if not path.exists():
        raise RecordingError(f"{path}: no such bag")
    try:
        with AnyReader([_bag_location(path)], default_typestore=velodyne_typestore()) as reader:
            connections = [c for c in reader.connections if c.topic == topic]
            if not connections:
                found = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
                raise RecordingError(f"{path}: no topic {topic} (topics: {found})")
            wrong = [c.msgtype for c in connections if c.msgtype != SCAN_TYPE]
            if wrong:
                raise RecordingError(f"{path}: topic {topic} is {wrong[0]}, not {SCAN_TYPE}")
            for connection, _, raw in reader.messages(connections=connections):
                message: Any = reader.deserialize(raw, connection.msgtype)
                for packet in message.packets:
                    stamp_ns = int(packet.stamp.sec) * 1_000_000_000 + int(packet.stamp.nanosec)
                    yield Datagram(stamp_ns, packet.data.tobytes())
    except RecordingError:
        raise
    except Exception as err:  # rosbags raises many unrelated types (sqlite, yaml, struct, its own)
        raise RecordingError(f"{path}: cannot read bag: {err}") from err
