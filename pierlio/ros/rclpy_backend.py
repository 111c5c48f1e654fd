"""The node on rclpy, where ROS 2 Jazzy is sourced: a thin adapter, no per-field message code.

Messages cross as serialized CDR: a rosbags object is serialized with the project's type store and handed
to rclpy's ``Publisher.publish`` as bytes (rclpy publishes bytes as a serialized message), and subscriptions
are created with ``raw=True`` so that rclpy delivers the CDR bytes, which rosbags deserializes. rclpy's own
message classes are needed only as type handles (``rosidl_runtime_py.utilities.get_message``).

rclpy is imported lazily through importlib: ``import rclpy`` fails on machines without ROS 2, and this
module must still import (for ``pierlio.ros.choose`` and the type checker) there.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from rosbags.typesys.store import Typestore

from pierlio.core.errors import TransportError
from pierlio.recordings.typestore import ros2_typestore
from pierlio.ros import wire
from pierlio.ros.interface import (
    DEFAULT_QOS,
    Backend,
    Durability,
    MessageCallback,
    ParameterValue,
    Publisher,
    QosProfile,
    Reliability,
    Subscription,
    Timer,
    TimerCallback,
    check_period,
    validate_namespace,
    validate_node_name,
)


def _import(name: str) -> Any:
    try:
        return importlib.import_module(name)
    except ImportError as err:
        raise TransportError(f"the rclpy backend needs a sourced ROS 2 Jazzy ({name} does not import: {err})") from err


def rclpy_qos(profile: QosProfile) -> Any:
    qos = _import("rclpy.qos")
    return qos.QoSProfile(
        history=qos.HistoryPolicy.KEEP_LAST,
        depth=profile.depth,
        reliability=(
            qos.ReliabilityPolicy.RELIABLE
            if profile.reliability is Reliability.RELIABLE
            else qos.ReliabilityPolicy.BEST_EFFORT
        ),
        durability=(
            qos.DurabilityPolicy.TRANSIENT_LOCAL
            if profile.durability is Durability.TRANSIENT_LOCAL
            else qos.DurabilityPolicy.VOLATILE
        ),
    )


def message_class(msgtype: str) -> Any:
    """rclpy's generated class of ``pkg/msg/Name`` (its package must be installed in the ROS 2 overlay)."""
    utilities = _import("rosidl_runtime_py.utilities")
    try:
        return utilities.get_message(msgtype)
    except (AttributeError, ModuleNotFoundError, ValueError) as err:
        raise TransportError(f"{msgtype} is not installed in this ROS 2 environment: {err}") from err


class RclpyPublisher(Publisher):
    def __init__(self, backend: RclpyBackend, topic: str, msgtype: str, qos: QosProfile, handle: Any) -> None:
        self.topic, self.msgtype, self.qos = topic, msgtype, qos
        self._backend = backend
        self.handle = handle

    def publish(self, msg: Any) -> None:
        self.handle.publish(wire.serialize(msg, self.msgtype, self._backend.store))

    def publish_serialized(self, data: bytes | memoryview) -> None:
        self.handle.publish(wire.normalize_serialized(data, self.msgtype, self._backend.store))

    def subscription_count(self) -> int:
        return int(self.handle.get_subscription_count())

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        duration = _import("rclpy.duration")
        return bool(self.handle.wait_for_all_acked(duration.Duration(nanoseconds=int(timeout_s * 1e9))))


class RclpySubscription(Subscription):
    def __init__(
        self, topic: str, msgtype: str, qos: QosProfile, store: Typestore, callback: MessageCallback, raw: bool
    ) -> None:
        self.topic, self.msgtype, self.qos = topic, msgtype, qos
        self.received = 0
        self.malformed = 0
        self.handle: Any = None
        self._store = store
        self._callback = callback
        self._raw = raw

    def on_bytes(self, data: bytes) -> None:
        try:
            item = data if self._raw else wire.deserialize(data, self.msgtype, self._store)
        except TransportError:
            self.malformed += 1
            return
        self.received += 1
        self._callback(item)


class RclpyTimer(Timer):
    def __init__(self, handle: Any) -> None:
        self.handle = handle

    def cancel(self) -> None:
        self.handle.cancel()


class RclpyBackend(Backend):
    """A node in its own rclpy context with a single-threaded executor."""

    def __init__(
        self,
        node_name: str,
        namespace: str = "/",
        parameters: Mapping[str, ParameterValue] | None = None,
        *,
        store: Typestore | None = None,
    ) -> None:
        rclpy = _import("rclpy")
        self.name = validate_node_name(node_name)
        self.namespace = validate_namespace(namespace)
        self.store = store if store is not None else ros2_typestore()
        param_mod = _import("rclpy.parameter")
        executors = _import("rclpy.executors")
        self._context = _import("rclpy.context").Context()
        rclpy.init(context=self._context)
        overrides = [param_mod.Parameter(k, value=v) for k, v in (parameters or {}).items()]
        self.node = _import("rclpy.node").Node(
            node_name,
            namespace=namespace,
            context=self._context,
            parameter_overrides=overrides,
            automatically_declare_parameters_from_overrides=True,
        )
        self._executor = executors.SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._closed = False

    @property
    def parameters(self) -> Mapping[str, ParameterValue]:
        found = self.node.get_parameters_by_prefix("")
        return MappingProxyType({name: p.value for name, p in found.items()})

    def publisher(self, topic: str, msgtype: str, qos: QosProfile = DEFAULT_QOS) -> Publisher:
        handle = self.node.create_publisher(message_class(msgtype), topic, rclpy_qos(qos))
        return RclpyPublisher(self, handle.topic_name, msgtype, qos, handle)

    def subscription(
        self, topic: str, msgtype: str, qos: QosProfile, callback: MessageCallback, *, raw: bool = False
    ) -> Subscription:
        sub = RclpySubscription(topic, msgtype, qos, self.store, callback, raw)
        sub.handle = self.node.create_subscription(
            message_class(msgtype), topic, sub.on_bytes, rclpy_qos(qos), raw=True
        )
        sub.topic = sub.handle.topic_name
        return sub

    def timer(self, period_s: float, callback: TimerCallback) -> Timer:
        return RclpyTimer(self.node.create_timer(check_period(period_s) / 1e9, callback))

    def now_ns(self) -> int:
        return int(self.node.get_clock().now().nanoseconds)

    def spin_once(self, timeout_s: float | None = None) -> None:
        if self.ok():
            self._executor.spin_once(timeout_sec=timeout_s)

    def ok(self) -> bool:
        return not self._closed and bool(self._context.ok())

    def shutdown(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._executor.shutdown()
        self.node.destroy_node()
        if self._context.ok():
            self._context.shutdown()
