"""The DDS backend over loopback DDS (private network namespace only): the bytes on the wire, every node
type exchanged intact, interoperation with cyclonedds' own typed endpoints, what discovery announces
(rt/ topics, rmw type names, QoS, type hashes, enclave, ros_discovery_info), QoS semantics, timers, faults."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest

from pierlio.core.errors import TransportError
from pierlio.recordings.typestore import ros2_typestore
from pierlio.ros import cdds, wire
from pierlio.ros.interface import (
    DEFAULT_QOS,
    SENSOR_DATA_QOS,
    TF_STATIC_LISTENER_QOS,
    TF_STATIC_QOS,
    Durability,
    QosProfile,
    Reliability,
    natural_qos,
)
from tests.ros.dds_helpers import spin_until, wait_matched
from tests.ros.messages import NODE_TYPES, cdr, message, topic_of

cyclonedds = pytest.importorskip("cyclonedds", reason="the DDS backend needs the cyclonedds package")
from cyclonedds.builtin import (  # noqa: E402
    BuiltinDataReader,
    BuiltinTopicDcpsParticipant,
    BuiltinTopicDcpsPublication,
    BuiltinTopicDcpsSubscription,
)
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402

from pierlio.ros.dds_backend import DdsBackend  # noqa: E402
from pierlio.ros.idl_types import idl_struct  # noqa: E402
from tests.ros.stock_types import NavSatFix_, String_  # noqa: E402

pytestmark = pytest.mark.netns
RELIABLE_QOS = Qos(Policy.Reliability.Reliable(max_blocking_time=10**9), Policy.History.KeepLast(10))


@pytest.fixture(scope="module")
def talker() -> Iterator[DdsBackend]:
    with DdsBackend("talker") as node:
        yield node


@pytest.fixture(scope="module")
def listener() -> Iterator[DdsBackend]:
    with DdsBackend("listener", namespace="/boat") as node:
        yield node


@pytest.fixture(scope="module")
def plain() -> DomainParticipant:
    """A bare cyclonedds participant: a peer that owes nothing to the backend's code."""
    return DomainParticipant(0)


def _take_raw_until(reader: Any, count: int, timeout_s: float = 5.0) -> list[bytes]:
    got: list[bytes] = []
    deadline = time.monotonic() + timeout_s
    while len(got) < count and time.monotonic() < deadline:
        got += [bytes(data) for data, info in cdds.take_raw(reader, 64) if info.valid_data]
        time.sleep(0.002)
    return got


# -- (a) the payload on the wire ------------------------------------------------------------------------


@pytest.mark.parametrize("msgtype", NODE_TYPES)
def test_wire_payload_is_rosbags_cdr(talker: DdsBackend, plain: DomainParticipant, msgtype: str) -> None:
    topic = topic_of(msgtype) + "/wire"
    reader = DataReader(plain, Topic(plain, "rt" + topic, idl_struct(msgtype, ros2_typestore())), RELIABLE_QOS)
    publisher = talker.publisher(topic, msgtype, DEFAULT_QOS)
    wait_matched([publisher])
    msg = message(msgtype)
    publisher.publish(msg)
    (payload,) = _take_raw_until(reader, 1)
    reference = cdr(msg, msgtype)  # rosbags: 00 01 00 00 + XCDR1 little endian body
    assert payload[:4] == b"\x00\x01\x00\x00"
    assert payload[: len(reference)] == reference
    assert payload[len(reference) :] == b"\0" * (-len(reference) % 4)  # rmw_cyclonedds' 4-byte padding


# -- (b) exchange, interoperation, discovery ------------------------------------------------------------


def test_every_type_is_exchanged_intact(talker: DdsBackend, listener: DdsBackend) -> None:
    received: dict[str, list[Any]] = {t: [] for t in NODE_TYPES}
    publishers = []
    for msgtype in NODE_TYPES:
        topic = topic_of(msgtype)
        listener.subscription(topic, msgtype, natural_qos(topic, msgtype, "subscriber"), received[msgtype].append)
        publishers.append(talker.publisher(topic, msgtype, natural_qos(topic, msgtype, "publisher")))
    wait_matched(publishers)
    for seed in (1, 2):
        for publisher in publishers:
            publisher.publish(message(publisher.msgtype, seed))
    assert spin_until([listener], lambda: all(len(v) == 2 for v in received.values()))
    for msgtype, got in received.items():
        assert [cdr(m, msgtype) for m in got] == [cdr(message(msgtype, s), msgtype) for s in (1, 2)], msgtype


def test_hand_written_cyclonedds_types_interoperate(talker: DdsBackend, plain: DomainParticipant) -> None:
    # Types written from the ROS 2 .msg files by hand, with cyclonedds' own (de)serializer on the far side.
    fix_topic = Topic(plain, "rt/interop/fix", NavSatFix_)
    fix_reader = DataReader(plain, fix_topic, RELIABLE_QOS)
    fix_pub = talker.publisher("/interop/fix", "sensor_msgs/msg/NavSatFix")
    wait_matched([fix_pub])
    sent = message("sensor_msgs/msg/NavSatFix")
    fix_pub.publish(sent)
    deadline = time.monotonic() + 5
    got: list[Any] = []
    while not got and time.monotonic() < deadline:
        got = fix_reader.take(1)
        time.sleep(0.002)
    assert got, "the typed cyclonedds reader got nothing"
    fix = got[0]
    assert (fix.latitude, fix.longitude, fix.altitude) == (sent.latitude, sent.longitude, sent.altitude)
    assert fix.header.frame_id == sent.header.frame_id
    assert (fix.header.stamp.sec, fix.header.stamp.nanosec) == (sent.header.stamp.sec, sent.header.stamp.nanosec)
    assert fix.status.status == sent.status.status
    assert list(fix.position_covariance) == list(sent.position_covariance)

    texts: list[Any] = []
    sub = talker.subscription("/interop/text", "std_msgs/msg/String", DEFAULT_QOS, texts.append)
    writer: Any = DataWriter(plain, Topic(plain, "rt/interop/text", String_), RELIABLE_QOS)
    deadline = time.monotonic() + 5
    while writer.get_publication_matched_status().current_count < 1 and time.monotonic() < deadline:
        time.sleep(0.005)
    writer.write(String_(data="written by cyclonedds itself"))
    assert spin_until([talker], lambda: len(texts) == 1)
    assert texts[0].data == "written by cyclonedds itself"
    assert sub.received == 1


@dataclass
class Seen:
    topic: str
    type_name: str
    user_data: dict[str, str]
    reliability: Any
    durability: Any
    history: Any


def _endpoints(plain: DomainParticipant, builtin: Any, gids: list[bytes]) -> dict[bytes, Seen]:
    reader = BuiltinDataReader(plain, builtin)
    out: dict[bytes, Seen] = {}
    deadline = time.monotonic() + 5
    while len(out) < len(gids) and time.monotonic() < deadline:
        for s in reader.take(64):
            if s.key.bytes in gids:
                user = wire.parse_user_data(s.qos[Policy.Userdata].data) if Policy.Userdata in s.qos else {}
                qos = s.qos
                out[s.key.bytes] = Seen(
                    s.topic_name,
                    s.type_name,
                    user,
                    qos[Policy.Reliability],
                    qos[Policy.Durability],
                    qos[Policy.History],
                )
        time.sleep(0.01)
    return out


def test_discovery_announces_what_ros2_expects(plain: DomainParticipant) -> None:
    store = ros2_typestore()
    with DdsBackend("announced", namespace="/boat") as node:
        pubs = [
            node.publisher("odometry", "nav_msgs/msg/Odometry", DEFAULT_QOS),
            node.publisher("/tf_static", "tf2_msgs/msg/TFMessage", TF_STATIC_QOS),
        ]
        sub = node.subscription("/imu/data", "sensor_msgs/msg/Imu", SENSOR_DATA_QOS, lambda m: None)
        writer_gids = [p.writer.guid.bytes for p in pubs]  # type: ignore[attr-defined]
        reader_gid = sub.reader.guid.bytes  # type: ignore[attr-defined]
        writers = _endpoints(plain, BuiltinTopicDcpsPublication, writer_gids)
        readers = _endpoints(plain, BuiltinTopicDcpsSubscription, [reader_gid])

        odom, tf = writers[writer_gids[0]], writers[writer_gids[1]]
        assert (odom.topic, odom.type_name) == ("rt/boat/odometry", "nav_msgs::msg::dds_::Odometry_")
        assert odom.user_data == {"typehash": wire.type_hash("nav_msgs/msg/Odometry", store)}
        assert isinstance(odom.reliability, Policy.Reliability.Reliable)
        assert odom.durability == Policy.Durability.Volatile
        assert odom.history == Policy.History.KeepLast(10)
        assert tf.topic == "rt/tf_static"
        assert (tf.durability, tf.history) == (Policy.Durability.TransientLocal, Policy.History.KeepLast(1))
        imu = readers[reader_gid]
        assert (imu.topic, imu.type_name) == ("rt/imu/data", "sensor_msgs::msg::dds_::Imu_")
        assert imu.reliability == Policy.Reliability.BestEffort
        assert imu.history == Policy.History.KeepLast(5)

        participants = BuiltinDataReader(plain, BuiltinTopicDcpsParticipant)
        found = None
        deadline = time.monotonic() + 5
        while found is None and time.monotonic() < deadline:
            found = next((p for p in participants.take(64) if p.key.bytes == node.gid), None)
            time.sleep(0.01)
        assert found is not None
        assert wire.parse_user_data(found.qos[Policy.Userdata].data) == {"enclave": "/"}

        info = _discovery_info_of(plain, node.gid)
        (entry,) = info.node_entities_info_seq
        assert (entry.node_namespace, entry.node_name) == ("/boat", "announced")
        assert [bytes(g.data) for g in entry.writer_gid_seq] == writer_gids
        assert [bytes(g.data) for g in entry.reader_gid_seq] == [reader_gid]


def _discovery_info_of(plain: DomainParticipant, gid: bytes) -> Any:
    """The latest ros_discovery_info sample of participant ``gid``, read as rmw_dds_common reads it."""
    store = ros2_typestore()
    msgtype = "rmw_dds_common/msg/ParticipantEntitiesInfo"
    qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=10**9),
        Policy.Durability.TransientLocal,
        Policy.History.KeepAll,  # as rmw reads it: every participant writes this one keyless topic
    )
    reader = DataReader(plain, Topic(plain, "ros_discovery_info", idl_struct(msgtype, store)), qos)
    deadline = time.monotonic() + 5
    latest = None
    while time.monotonic() < deadline:
        for data in _take_raw_until(reader, 1, 0.05):
            msg: Any = store.deserialize_cdr(data, msgtype)
            if bytes(msg.gid.data) == gid:
                latest = msg
        if latest is not None and latest.node_entities_info_seq and latest.node_entities_info_seq[0].writer_gid_seq:
            return latest
    raise AssertionError("no ros_discovery_info sample naming the node's writers")


# -- QoS semantics ----------------------------------------------------------------------------------


def test_transient_local_late_joiner_gets_tf_static(talker: DdsBackend) -> None:
    msgtype = "tf2_msgs/msg/TFMessage"
    publisher = talker.publisher("/late/tf_static", msgtype, TF_STATIC_QOS)
    publisher.publish(message(msgtype, 3))
    time.sleep(0.1)
    with DdsBackend("late_joiner") as late:
        durable: list[Any] = []
        volatile: list[Any] = []
        late.subscription("/late/tf_static", msgtype, TF_STATIC_LISTENER_QOS, durable.append)
        late.subscription("/late/tf_static", msgtype, DEFAULT_QOS, volatile.append)
        assert spin_until([late], lambda: len(durable) == 1)
        late.spin_once(0.2)
        assert cdr(durable[0], msgtype) == cdr(message(msgtype, 3), msgtype)
        assert volatile == []  # a volatile subscriber does not get what was sent before it joined


def test_best_effort_publisher_does_not_match_a_reliable_subscriber(talker: DdsBackend, listener: DdsBackend) -> None:
    best_effort = QosProfile(Reliability.BEST_EFFORT, Durability.VOLATILE, 5)
    publisher = talker.publisher("/qos/mismatch", "std_msgs/msg/String", best_effort)
    listener.subscription("/qos/mismatch", "std_msgs/msg/String", DEFAULT_QOS, lambda m: None)
    control = listener.subscription("/qos/mismatch", "std_msgs/msg/String", SENSOR_DATA_QOS, lambda m: None)
    wait_matched([publisher])
    time.sleep(0.2)
    assert publisher.subscription_count() == 1  # only the best-effort one, as ROS 2 does it
    publisher.publish(message("std_msgs/msg/String"))
    assert spin_until([listener], lambda: control.received == 1)


# -- timers, shutdown, faults -------------------------------------------------------------------------


def test_timer_rate_and_cancel() -> None:
    with DdsBackend("ticker") as node:
        ticks: list[float] = []
        timer = node.timer(0.02, lambda: ticks.append(time.monotonic()))
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            node.spin_once(0.05)
        assert 15 <= len(ticks) <= 26  # 25 periods; a loaded machine may skip some, never add
        timer.cancel()
        count = len(ticks)
        node.spin_once(0.1)
        assert len(ticks) == count


def test_shutdown_from_another_thread_stops_spin() -> None:
    node = DdsBackend("stopper")
    thread = threading.Thread(target=node.spin)
    thread.start()
    time.sleep(0.2)
    node.shutdown()
    thread.join(2.0)
    assert not thread.is_alive()
    assert not node.ok()
    with pytest.raises(TransportError, match="shut down"):
        node.publisher("/x", "std_msgs/msg/String")


def test_malformed_messages_are_counted_and_dropped(talker: DdsBackend, listener: DdsBackend) -> None:
    got: list[Any] = []
    sub = listener.subscription("/faults/text", "std_msgs/msg/String", DEFAULT_QOS, got.append)
    publisher = talker.publisher("/faults/text", "std_msgs/msg/String", DEFAULT_QOS)
    wait_matched([publisher])
    # DDS itself refuses structurally broken CDR (cyclonedds checks payloads against the type on write and
    # on receipt), so the bad message is well-formed CDR that is not valid UTF-8, then a good message.
    with pytest.raises(TransportError, match="DDS write failed"):
        cdds.write_raw(publisher.writer, b"\x00\x01\x00\x00\xff\xff\x00\x00abc\x00")  # type: ignore[attr-defined]
    cdds.write_raw(publisher.writer, b"\x00\x01\x00\x00\x03\x00\x00\x00\xff\xfe\x00\x00")  # type: ignore[attr-defined]
    publisher.publish(message("std_msgs/msg/String"))
    assert spin_until([listener], lambda: sub.received == 1 and sub.malformed == 1)
    assert got[0].data == message("std_msgs/msg/String").data


def test_one_topic_one_type(talker: DdsBackend) -> None:
    talker.publisher("/typed/once", "std_msgs/msg/String")
    with pytest.raises(TransportError, match="already used as std_msgs/msg/String"):
        talker.publisher("/typed/once", "sensor_msgs/msg/Imu")
    with pytest.raises(TransportError, match="cannot send a std_msgs/msg/String as sensor_msgs/msg/Imu"):
        talker.publisher("/typed/imu", "sensor_msgs/msg/Imu").publish(message("std_msgs/msg/String"))


def test_entities_can_be_added_while_another_thread_spins(talker: DdsBackend) -> None:
    node = DdsBackend("spinning")
    thread = threading.Thread(target=node.spin)
    thread.start()
    try:
        got: list[Any] = []
        started = time.monotonic()
        node.subscription("/spinning/text", "std_msgs/msg/String", DEFAULT_QOS, got.append)
        assert time.monotonic() - started < 0.5  # the spinner does not hold the node while it waits
        publisher = talker.publisher("/spinning/text", "std_msgs/msg/String", DEFAULT_QOS)
        wait_matched([publisher])
        publisher.publish(message("std_msgs/msg/String"))
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            time.sleep(0.005)
        assert [m.data for m in got] == [message("std_msgs/msg/String").data]
        assert publisher.wait_for_all_acked(2.0)
    finally:
        node.shutdown()
        thread.join(2.0)
    assert not thread.is_alive()
