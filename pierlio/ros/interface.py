"""The small interface the node logic programs against, whichever backend (rclpy or the DDS one) runs it.

Messages are rosbags message objects of ``ros2_typestore()`` (the objects ``recordings/convert.py`` builds and
reads), so node logic never imports rclpy or cyclonedds. A backend is one ROS 2 node: publishers,
subscriptions, timers, a clock and its parameters. Callbacks run in the thread that calls ``spin_once`` /
``spin`` (one at a time, as rclpy's single-threaded executor runs them); ``publish`` may be called from any
thread.
"""

from __future__ import annotations

import enum
import re
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Literal, TypeVar

from rosbags.typesys.store import Typestore

from pierlio.core.errors import ConfigError
from pierlio.recordings.typestore import IMU, NAVSATFIX, POINTCLOUD2, VELODYNE_SCAN

ParameterValue = bool | int | float | str | list[bool] | list[int] | list[float] | list[str]
MessageCallback = Callable[[Any], None]
TimerCallback = Callable[[], None]
_B = TypeVar("_B", bound="Backend")


class Reliability(enum.Enum):
    RELIABLE = "reliable"
    BEST_EFFORT = "best_effort"


class Durability(enum.Enum):
    VOLATILE = "volatile"
    TRANSIENT_LOCAL = "transient_local"


@dataclass(frozen=True, slots=True)
class QosProfile:
    """A ROS 2 QoS profile with KEEP_LAST history (every profile this project uses keeps the last ``depth``);
    deadline, lifespan and liveliness are left at ROS's defaults (unspecified: infinite, automatic)."""

    reliability: Reliability
    durability: Durability
    depth: int

    def __post_init__(self) -> None:
        if not isinstance(self.depth, int) or not 1 <= self.depth < 2**31:
            raise ConfigError(f"QoS history depth must be an integer in 1..2^31-1, not {self.depth!r}")


# rmw_qos_profile_sensor_data and rmw_qos_profile_default (rmw/qos_profiles.h).
SENSOR_DATA_QOS = QosProfile(Reliability.BEST_EFFORT, Durability.VOLATILE, 5)
DEFAULT_QOS = QosProfile(Reliability.RELIABLE, Durability.VOLATILE, 10)
# tf2_ros/qos.hpp: StaticBroadcasterQoS (depth 1), StaticListenerQoS (depth 100), Dynamic*QoS (depth 100).
TF_STATIC_QOS = QosProfile(Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, 1)
TF_STATIC_LISTENER_QOS = QosProfile(Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, 100)
TF_QOS = QosProfile(Reliability.RELIABLE, Durability.VOLATILE, 100)

TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
SENSOR_TYPES = frozenset({IMU, NAVSATFIX, POINTCLOUD2, VELODYNE_SCAN})


def natural_qos(topic: str, msgtype: str, role: Literal["publisher", "subscriber"]) -> QosProfile:
    """The QoS a topic is used with in ROS 2: tf2's profiles for /tf and /tf_static; for sensor messages the
    drivers publish reliable depth 10 (velodyne, microstrain, ublox do) and subscribers ask sensor-data
    (best effort), which matches reliable and best-effort publishers alike; everything else the default."""
    if topic == TF_STATIC_TOPIC:
        return TF_STATIC_QOS if role == "publisher" else TF_STATIC_LISTENER_QOS
    if topic == TF_TOPIC:
        return TF_QOS
    if msgtype in SENSOR_TYPES and role == "subscriber":
        return SENSOR_DATA_QOS
    return DEFAULT_QOS


# -- names -------------------------------------------------------------------------------------------

_NODE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def validate_node_name(name: str) -> str:
    if not isinstance(name, str) or not _NODE_NAME.match(name) or len(name) > 255:
        raise ConfigError(f"'{name}' is not a valid ROS 2 node name (letters, digits, '_'; not starting with a digit)")
    return name


def validate_namespace(namespace: str) -> str:
    """An absolute namespace: '/' or '/a/b' (no trailing slash)."""
    if namespace == "/":
        return namespace
    tokens = namespace.split("/")
    if not namespace.startswith("/") or not all(_TOKEN.match(t) for t in tokens[1:]):
        raise ConfigError(f"'{namespace}' is not a valid ROS 2 namespace (e.g. / or /boat)")
    return namespace


def resolve_topic(name: str, namespace: str = "/", node_name: str | None = None) -> str:
    """The fully qualified topic name, as rcl expands it: '/x' stays, 'x' joins the namespace, '~/x' joins
    the node's own name. Refuses what ROS 2 would refuse (empty tokens, a token starting with a digit)."""
    if not isinstance(name, str) or not name:
        raise ConfigError("a topic name must be a non-empty string")
    if name.startswith("~"):
        if node_name is None or not (name == "~" or name.startswith("~/")):
            raise ConfigError(f"'{name}': '~' names need a node and must be '~' or start with '~/'")
        base = namespace.rstrip("/") + "/" + node_name
        full = base + name[1:]
    elif name.startswith("/"):
        full = name
    else:
        full = namespace.rstrip("/") + "/" + name
    tokens = full.split("/")[1:]
    if full.endswith("/") or not all(_TOKEN.match(t) for t in tokens):
        raise ConfigError(f"'{name}' is not a valid ROS 2 topic name (tokens of letters, digits, '_'; e.g. /imu/data)")
    return full


# -- the interface -----------------------------------------------------------------------------------


class Publisher(ABC):
    """Publishes messages of one type on one topic."""

    topic: str
    msgtype: str
    qos: QosProfile

    @abstractmethod
    def publish(self, msg: Any) -> None:
        """Publish a message object of ``msgtype`` (a rosbags dataclass of the backend's type store)."""

    @abstractmethod
    def publish_serialized(self, data: bytes | memoryview) -> None:
        """Publish an already serialized message: CDR with its 4-byte encapsulation header, as bags store it."""

    @abstractmethod
    def subscription_count(self) -> int:
        """How many subscriptions (of any node, this one included) are matched right now."""

    @abstractmethod
    def wait_for_all_acked(self, timeout_s: float) -> bool:
        """Block until every reliable subscriber acknowledged what was published; False on timeout."""


class Subscription(ABC):
    """Receives one topic; the counters say what arrived and what was dropped as malformed."""

    topic: str
    msgtype: str
    qos: QosProfile
    received: int
    malformed: int


class Timer(ABC):
    @abstractmethod
    def cancel(self) -> None:
        """Stop calling the callback (idempotent)."""


class Backend(ABC):
    """One ROS 2 node. Use as a context manager, or call ``shutdown`` when done."""

    name: str
    namespace: str
    store: Typestore

    @property
    @abstractmethod
    def parameters(self) -> Mapping[str, ParameterValue]:
        """The node's parameters, flattened with '.' as ROS 2 names them (``group.key``)."""

    @abstractmethod
    def publisher(self, topic: str, msgtype: str, qos: QosProfile = DEFAULT_QOS) -> Publisher: ...

    @abstractmethod
    def subscription(
        self, topic: str, msgtype: str, qos: QosProfile, callback: MessageCallback, *, raw: bool = False
    ) -> Subscription:
        """Call ``callback`` with each message (a message object; with ``raw`` the serialized CDR bytes)."""

    @abstractmethod
    def timer(self, period_s: float, callback: TimerCallback) -> Timer:
        """Call ``callback`` every ``period_s`` seconds (missed periods are skipped, not queued)."""

    @abstractmethod
    def now_ns(self) -> int:
        """The node's clock (ROS time) in integer nanoseconds."""

    @abstractmethod
    def spin_once(self, timeout_s: float | None = None) -> None:
        """Wait up to ``timeout_s`` (None: until there is work) and run what is ready."""

    @abstractmethod
    def ok(self) -> bool:
        """False once ``shutdown`` was called."""

    @abstractmethod
    def shutdown(self) -> None:
        """Leave the ROS graph and release everything (idempotent; callable from any thread)."""

    def spin(self) -> None:
        """Run callbacks until ``shutdown`` (from a callback, another thread or a signal handler)."""
        while self.ok():
            self.spin_once(0.1)  # short waits keep Ctrl-C and shutdown from other threads responsive

    def __enter__(self: _B) -> _B:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.shutdown()


def check_period(period_s: float) -> int:
    """A timer period in integer nanoseconds; refuses what is not a positive finite number."""
    if isinstance(period_s, bool) or not isinstance(period_s, int | float) or not 0 < period_s < 1e9:
        raise ConfigError(f"timer period must be a positive number of seconds, not {period_s!r}")
    return max(1, round(period_s * 1e9))
