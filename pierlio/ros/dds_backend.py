"""A ROS 2 node spoken straight onto DDS through cyclonedds, for machines without a ROS 2 installation.

What a ROS 2 Jazzy peer (rmw_cyclonedds_cpp or rmw_fastrtps_cpp) sees: a participant with USER_DATA
``enclave=/;``; per topic a writer or reader on ``rt/<topic>`` of type ``pkg::msg::dds_::Name_`` with rmw's
QoS and ``typehash=...;``; payloads that are rosbags' CDR bytes (wire.py); and the node itself announced on
``ros_discovery_info`` (graph.py). One participant is one node, as rclpy's default context makes it.

Threading: callbacks (subscriptions, timers) run in the thread calling ``spin_once`` / ``spin``; publishing
is thread-safe; ``shutdown`` may come from any thread (it wakes the spinner and waits for it to return).
Not provided: services and actions, parameter services (``ros2 param``), /rosout, /clock and use_sim_time.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import threading
import time
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from rosbags.typesys.store import Typestore

from pierlio.core.errors import ConfigError, TransportError
from pierlio.recordings.typestore import ros2_typestore
from pierlio.ros import cdds, wire
from pierlio.ros.dds_qos import endpoint_qos, participant_qos
from pierlio.ros.graph import GraphAnnouncer, guid_bytes
from pierlio.ros.idl_types import idl_struct
from pierlio.ros.interface import (
    DEFAULT_QOS,
    Backend,
    MessageCallback,
    ParameterValue,
    Publisher,
    QosProfile,
    Subscription,
    Timer,
    TimerCallback,
    check_period,
    resolve_topic,
    validate_namespace,
    validate_node_name,
)

_TAKE_BATCH = 256
_WAIT_SLICE_NS = 100_000_000  # an unbounded wait is cut in slices so that signals are handled
_MAX_DOMAIN_ID = 232  # the largest id the default RTPS port mapping allows


def domain_id_from_env() -> int:
    """ROS_DOMAIN_ID as ROS 2 reads it (unset or empty: 0)."""
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    if not text.isdigit() or int(text) > _MAX_DOMAIN_ID:
        raise ConfigError(f"ROS_DOMAIN_ID='{text}' is not a domain id (0..{_MAX_DOMAIN_ID})")
    return int(text)


def _dds_error(what: str, err: Exception) -> TransportError:
    return TransportError(f"DDS: cannot {what}: {err}")


class DdsPublisher(Publisher):
    def __init__(self, backend: DdsBackend, topic: str, msgtype: str, qos: QosProfile, writer: Any) -> None:
        self.topic, self.msgtype, self.qos = topic, msgtype, qos
        self._backend = backend
        self.writer = writer

    def publish(self, msg: Any) -> None:
        self._write(wire.serialize(msg, self.msgtype, self._backend.store))

    def publish_serialized(self, data: bytes | memoryview) -> None:
        self._write(wire.normalize_serialized(data, self.msgtype, self._backend.store))

    def _write(self, payload: bytes) -> None:
        if not self._backend.ok():
            raise TransportError(f"{self.topic}: the node {self._backend.name} is shut down")
        cdds.write_raw(self.writer, payload)

    def subscription_count(self) -> int:
        return int(self.writer.get_publication_matched_status().current_count)

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        try:
            return bool(self.writer.wait_for_acks(max(0, int(timeout_s * 1e9))))
        except Exception:  # cyclonedds reports a timeout through an exception on some versions
            return False


class DdsSubscription(Subscription):
    def __init__(
        self, topic: str, msgtype: str, qos: QosProfile, reader: Any, callback: MessageCallback, raw: bool
    ) -> None:
        self.topic, self.msgtype, self.qos = topic, msgtype, qos
        self.reader = reader
        self.condition: Any = None
        self.received = 0
        self.malformed = 0
        self._callback = callback
        self._raw = raw

    def dispatch(self, backend: DdsBackend) -> int:
        """Take what has arrived and call the callback per valid sample; returns how many were taken."""
        taken = 0
        while backend.ok():
            batch = cdds.take_raw(self.reader, _TAKE_BATCH)
            taken += len(batch)
            for data, info in batch:
                if info.valid_data and backend.ok():
                    self._deliver(data, backend.store)
            if len(batch) < _TAKE_BATCH:
                break
        return taken

    def _deliver(self, data: bytes, store: Typestore) -> None:
        try:
            item: Any = data if self._raw else wire.deserialize(data, self.msgtype, store)
            if self._raw and bytes(data[:2]) not in (b"\x00\x00", b"\x00\x01"):
                raise TransportError("not CDR")
        except TransportError:
            self.malformed += 1  # counted and dropped: one bad peer must not stop the node
            return
        self.received += 1
        self._callback(item)


class DdsTimer(Timer):
    def __init__(self, period_ns: int, callback: TimerCallback) -> None:
        self.period_ns = period_ns
        self.next_ns = time.monotonic_ns() + period_ns
        self.callback = callback
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True

    def fire_if_due(self, now_ns: int) -> bool:
        if self.cancelled or now_ns < self.next_ns:
            return False
        missed = (now_ns - self.next_ns) // self.period_ns
        self.next_ns += (missed + 1) * self.period_ns  # like rcl: late periods are skipped, not queued
        self.callback()
        return True


class DdsBackend(Backend):
    """One ROS 2 node on its own DDS participant (domain from ROS_DOMAIN_ID, config from CYCLONEDDS_URI)."""

    def __init__(
        self,
        node_name: str,
        namespace: str = "/",
        parameters: Mapping[str, ParameterValue] | None = None,
        *,
        domain_id: int | None = None,
        store: Typestore | None = None,
        enclave: str = "/",
    ) -> None:
        cdds.require()
        self.name = validate_node_name(node_name)
        self.namespace = validate_namespace(namespace)
        self.store = store if store is not None else ros2_typestore()
        self._parameters = MappingProxyType(dict(parameters or {}))
        # _spin_lock: one spinner at a time, and shutdown waits on it for the spinner to leave the waitset;
        # _lock: entity lists and callbacks (the spinner holds it only while dispatching, not while waiting,
        # so that other threads can add publishers and subscriptions). Both reentrant: callbacks and signal
        # handlers may call back into the node.
        self._spin_lock = threading.RLock()
        self._lock = threading.RLock()
        self._closing = False
        self._closed = False
        self._topics: dict[str, tuple[Any, str]] = {}
        self._publishers: list[DdsPublisher] = []
        self._subscriptions: list[DdsSubscription] = []
        self._timers: list[DdsTimer] = []
        self._make_entities(domain_id_from_env() if domain_id is None else domain_id, enclave)

    def _make_entities(self, domain_id: int, enclave: str) -> None:
        domain = importlib.import_module("cyclonedds.domain")
        core = importlib.import_module("cyclonedds.core")
        pub_mod = importlib.import_module("cyclonedds.pub")
        sub_mod = importlib.import_module("cyclonedds.sub")
        try:
            qos = participant_qos(wire.participant_user_data(enclave))
            self.participant = domain.DomainParticipant(domain_id, qos=qos)
            self._dds_publisher = pub_mod.Publisher(self.participant)
            self._dds_subscriber = sub_mod.Subscriber(self.participant)
            self._waitset = core.WaitSet(self.participant)
            self._guard = core.GuardCondition(self.participant)
            self._waitset.attach(self._guard)
            self._graph = GraphAnnouncer(self.participant, self.store, self.namespace, self.name)
            self._graph.announce([], [])
        except Exception as err:  # DDSException, or a bad CYCLONEDDS_URI
            raise _dds_error(f"create the participant of node {self.name} in domain {domain_id}", err) from err

    @property
    def parameters(self) -> Mapping[str, ParameterValue]:
        return self._parameters

    @property
    def gid(self) -> bytes:
        """The participant's 16-byte GUID, which ROS 2 tools show as the node's participant GID."""
        return guid_bytes(self.participant)

    # -- entities ------------------------------------------------------------------------------------

    def _topic(self, topic: str, msgtype: str) -> Any:
        name = wire.dds_topic_name(topic)
        known = self._topics.get(name)
        if known is not None:
            if known[1] != msgtype:
                raise TransportError(f"{topic} is already used as {known[1]} by node {self.name}, not {msgtype}")
            return known[0]
        topic_mod = importlib.import_module("cyclonedds.topic")
        try:
            made = topic_mod.Topic(self.participant, name, idl_struct(msgtype, self.store))
        except TransportError:
            raise
        except Exception as err:
            raise _dds_error(f"create topic {name} ({msgtype})", err) from err
        self._topics[name] = (made, msgtype)
        return made

    def publisher(self, topic: str, msgtype: str, qos: QosProfile = DEFAULT_QOS) -> Publisher:
        full = resolve_topic(topic, self.namespace, self.name)
        with self._lock:
            self._check_open()
            dds_topic = self._topic(full, msgtype)
            pub_mod = importlib.import_module("cyclonedds.pub")
            try:
                writer = pub_mod.DataWriter(
                    self._dds_publisher, dds_topic, endpoint_qos(qos, wire.endpoint_user_data(msgtype, self.store))
                )
            except Exception as err:
                raise _dds_error(f"create a writer on {full}", err) from err
            publisher = DdsPublisher(self, full, msgtype, qos, writer)
            self._publishers.append(publisher)
            self._announce()
            return publisher

    def subscription(
        self, topic: str, msgtype: str, qos: QosProfile, callback: MessageCallback, *, raw: bool = False
    ) -> Subscription:
        full = resolve_topic(topic, self.namespace, self.name)
        with self._lock:
            self._check_open()
            dds_topic = self._topic(full, msgtype)
            sub_mod = importlib.import_module("cyclonedds.sub")
            core = importlib.import_module("cyclonedds.core")
            try:
                reader = sub_mod.DataReader(
                    self._dds_subscriber, dds_topic, endpoint_qos(qos, wire.endpoint_user_data(msgtype, self.store))
                )
                # A read condition triggers while the reader holds samples (a reader itself would trigger
                # on every status change too, and keep the waitset awake).
                condition = core.ReadCondition(reader, cdds.take_all_mask())
                self._waitset.attach(condition)
            except Exception as err:
                raise _dds_error(f"create a reader on {full}", err) from err
            subscription = DdsSubscription(full, msgtype, qos, reader, callback, raw)
            subscription.condition = condition
            self._subscriptions.append(subscription)
            self._announce()
            return subscription

    def timer(self, period_s: float, callback: TimerCallback) -> Timer:
        made = DdsTimer(check_period(period_s), callback)
        with self._lock:
            self._check_open()
            self._timers.append(made)
        self._guard.set(True)  # a spinner waiting for something else must recompute its wait
        return made

    def _announce(self) -> None:
        readers = [guid_bytes(s.reader) for s in self._subscriptions]
        writers = [guid_bytes(p.writer) for p in self._publishers]
        self._graph.announce(readers, writers)

    def _check_open(self) -> None:
        if self._closing or self._closed:
            raise TransportError(f"node {self.name} is shut down")

    # -- clock and spinning --------------------------------------------------------------------------

    def now_ns(self) -> int:
        return time.time_ns()  # ROS time is the system clock unless use_sim_time (not supported here)

    def ok(self) -> bool:
        return not (self._closing or self._closed)

    def spin_once(self, timeout_s: float | None = None) -> None:
        limit = None if timeout_s is None else time.monotonic_ns() + max(0, int(timeout_s * 1e9))
        with self._spin_lock:
            while self.ok():
                with self._lock:
                    if self._run_ready():
                        return
                now = time.monotonic_ns()
                if limit is not None and now >= limit:
                    return
                wait = min(self._until_next_timer(now), _WAIT_SLICE_NS)
                if limit is not None:
                    wait = min(wait, limit - now)
                self._wait(wait)

    def _run_ready(self) -> bool:
        did = False
        now = time.monotonic_ns()
        for timer in list(self._timers):
            if self.ok() and timer.fire_if_due(now):
                did = True
        self._timers = [t for t in self._timers if not t.cancelled]
        for subscription in list(self._subscriptions):
            if self.ok() and subscription.dispatch(self):
                did = True
        return did

    def _until_next_timer(self, now_ns: int) -> int:
        due = [t.next_ns for t in self._timers if not t.cancelled]
        return max(0, min(due) - now_ns) if due else cdds.DDS_INFINITY

    def _wait(self, wait_ns: int) -> None:
        try:
            self._waitset.wait(max(0, wait_ns))
            self._guard.take()
        except Exception as err:
            if self.ok():
                raise _dds_error("wait for data", err) from err

    def shutdown(self) -> None:
        if self._closed:
            return
        self._closing = True
        with contextlib.suppress(Exception):  # a guard already gone has no spinner to wake
            self._guard.set(True)  # wake a spinner in another thread so that it leaves the waitset
        with self._spin_lock, self._lock:
            if self._closed:
                return
            self._closed = True
            self._delete_entities()

    def _delete_entities(self) -> None:
        with contextlib.suppress(TransportError):  # leaving anyway: peers drop the node with its participant
            self._graph.withdraw()
        conditions = [s.condition for s in self._subscriptions]
        for condition in conditions:
            self._waitset.detach(condition)
        readers = [s.reader for s in self._subscriptions]
        writers = [p.writer for p in self._publishers]
        topics = [t for t, _ in self._topics.values()]
        graph = [self._graph.writer, self._graph.topic]
        others = [self._waitset, self._guard, self._dds_publisher, self._dds_subscriber]
        for entity in [*conditions, *readers, *writers, *graph, *topics, *others, self.participant]:
            cdds.delete(entity)
