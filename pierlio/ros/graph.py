"""The ``ros_discovery_info`` announcement that makes a DDS participant show up as a ROS 2 node.

rmw_dds_common (every DDS-based rmw) learns which node owns which reader and writer from
``rmw_dds_common/msg/ParticipantEntitiesInfo`` samples on the DDS topic ``ros_discovery_info`` (no ``rt/``
prefix): the participant's GID and, per node, its namespace, name and the GIDs of its readers and writers.
A GID is the 16-byte DDS GUID (Iron and later; rmw_cyclonedds copies ``dds_get_guid``). The writer is
reliable, transient local, keep last 1, so a tool started later still gets the current state; every change
republishes the whole state, as rmw does.
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np
from rosbags.typesys.store import Typestore

from pierlio.ros.cdds import write_raw
from pierlio.ros.dds_qos import endpoint_qos
from pierlio.ros.idl_types import idl_struct
from pierlio.ros.interface import DEFAULT_QOS, Durability, QosProfile
from pierlio.ros.wire import endpoint_user_data, serialize

DISCOVERY_TOPIC = "ros_discovery_info"
PARTICIPANT_ENTITIES_INFO = "rmw_dds_common/msg/ParticipantEntitiesInfo"
GID_SIZE = 16
DISCOVERY_QOS = QosProfile(DEFAULT_QOS.reliability, Durability.TRANSIENT_LOCAL, 1)


def guid_bytes(entity: Any) -> bytes:
    """The 16-byte GUID (prefix + entity id) of a cyclonedds entity: its ROS 2 GID."""
    return bytes(entity.guid.bytes)


def entities_info(
    store: Typestore,
    participant_gid: bytes,
    namespace: str,
    node_name: str,
    reader_gids: list[bytes],
    writer_gids: list[bytes],
) -> Any:
    """The ParticipantEntitiesInfo message of a participant holding one node."""
    t = store.types

    def gid(raw: bytes) -> Any:
        if len(raw) != GID_SIZE:
            raise ValueError(f"a GID has {GID_SIZE} bytes, not {len(raw)}")
        return t["rmw_dds_common/msg/Gid"](data=np.frombuffer(raw, dtype=np.uint8).copy())

    node = t["rmw_dds_common/msg/NodeEntitiesInfo"](
        node_namespace=namespace,
        node_name=node_name,
        reader_gid_seq=[gid(g) for g in reader_gids],
        writer_gid_seq=[gid(g) for g in writer_gids],
    )
    return t[PARTICIPANT_ENTITIES_INFO](gid=gid(participant_gid), node_entities_info_seq=[node])


class GraphAnnouncer:
    """Owns the ros_discovery_info writer of one participant and publishes the node's current entities."""

    def __init__(self, participant: Any, store: Typestore, namespace: str, node_name: str) -> None:
        topic_mod = importlib.import_module("cyclonedds.topic")
        pub_mod = importlib.import_module("cyclonedds.pub")
        self._store = store
        self._participant = participant
        self._namespace = namespace
        self._node_name = node_name
        cls = idl_struct(PARTICIPANT_ENTITIES_INFO, store)
        self.topic = topic_mod.Topic(participant, DISCOVERY_TOPIC, cls)
        qos = endpoint_qos(DISCOVERY_QOS, endpoint_user_data(PARTICIPANT_ENTITIES_INFO, store))
        self.writer = pub_mod.DataWriter(participant, self.topic, qos)

    def announce(self, reader_gids: list[bytes], writer_gids: list[bytes]) -> None:
        msg = entities_info(
            self._store, guid_bytes(self._participant), self._namespace, self._node_name, reader_gids, writer_gids
        )
        write_raw(self.writer, serialize(msg, PARTICIPANT_ENTITIES_INFO, self._store))

    def withdraw(self) -> None:
        """Announce the participant with no node left, as rmw_destroy_node does before the participant goes."""
        msg = entities_info(self._store, guid_bytes(self._participant), self._namespace, self._node_name, [], [])
        msg.node_entities_info_seq = []
        write_raw(self.writer, serialize(msg, PARTICIPANT_ENTITIES_INFO, self._store))
