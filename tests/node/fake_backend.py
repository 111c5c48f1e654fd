"""An in-process Backend for the node's logic: publishers record what they send, ``deliver`` calls a
subscription's callback as a spinner would. No sockets, no threads of its own."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from typing import Any

from pierlio.recordings.typestore import ros2_typestore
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
)


class FakePublisher(Publisher):
    def __init__(self, topic: str, msgtype: str, qos: QosProfile, sent: list[Any]) -> None:
        self.topic, self.msgtype, self.qos = topic, msgtype, qos
        self.sent = sent

    def publish(self, msg: Any) -> None:
        assert msg.__msgtype__ == self.msgtype
        self.sent.append(msg)

    def publish_serialized(self, data: bytes | memoryview) -> None:
        self.sent.append(bytes(data))

    def subscription_count(self) -> int:
        return 1

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        return True


class FakeSubscription(Subscription):
    def __init__(self, topic: str, msgtype: str, qos: QosProfile, callback: MessageCallback) -> None:
        self.topic, self.msgtype, self.qos = topic, msgtype, qos
        self.callback = callback
        self.received = self.malformed = 0


class FakeTimer(Timer):
    def __init__(self, period_s: float, callback: TimerCallback) -> None:
        self.period_s, self.callback, self.cancelled = period_s, callback, False

    def cancel(self) -> None:
        self.cancelled = True


class FakeBackend(Backend):
    def __init__(self) -> None:
        self.name, self.namespace, self.store = "fake", "/", ros2_typestore()
        self.sent: defaultdict[str, list[Any]] = defaultdict(list)
        self.subs: dict[str, FakeSubscription] = {}
        self.timers: list[FakeTimer] = []
        self.now = 1_700_000_000_000_000_000
        self._ok = True

    @property
    def parameters(self) -> Mapping[str, ParameterValue]:
        return {}

    def publisher(self, topic: str, msgtype: str, qos: QosProfile = DEFAULT_QOS) -> Publisher:
        return FakePublisher(topic, msgtype, qos, self.sent[topic])

    def subscription(
        self, topic: str, msgtype: str, qos: QosProfile, callback: MessageCallback, *, raw: bool = False
    ) -> Subscription:
        sub = FakeSubscription(topic, msgtype, qos, callback)
        self.subs[topic] = sub
        return sub

    def deliver(self, topic: str, msg: Any) -> None:
        sub = self.subs[topic]
        sub.received += 1
        sub.callback(msg)

    def timer(self, period_s: float, callback: TimerCallback) -> Timer:
        made = FakeTimer(period_s, callback)
        self.timers.append(made)
        return made

    def now_ns(self) -> int:
        return self.now

    def spin_once(self, timeout_s: float | None = None) -> None:
        pass

    def ok(self) -> bool:
        return self._ok

    def shutdown(self) -> None:
        self._ok = False
