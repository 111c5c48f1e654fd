"""`pierlio replay BAG [--rate X]`: a bag's sensor topics published on ROS 2 with their recorded timing.

Messages go out as the bag holds them (CDR bytes, header stamps untouched), each at its recorded log time
scaled by ``rate``, through the backend ``open_backend`` picks (rclpy where ROS 2 is sourced, else the DDS
backend), each topic with its natural publisher QoS (tf2's for /tf and /tf_static, reliable depth 10 for
the rest). Before the first message it waits briefly for subscribers to match, so that a node started
first hears the bag from its first message. Registered on the app by cli.py (``app.command()(replay)``).
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from pierlio.core.errors import ConfigError, RecordingError
from pierlio.recordings.source import open_storage
from pierlio.recordings.storage import Storage
from pierlio.recordings.typestore import ros2_typestore
from pierlio.ros.choose import open_backend
from pierlio.ros.interface import SENSOR_TYPES, TF_STATIC_TOPIC, TF_TOPIC, Backend, Publisher, natural_qos

NODE_NAME = "pierlio_replay"
_POLL_S = 0.01
console = Console()


@dataclass
class ReplayStats:
    """What a replay sent: messages per topic, passes over the bag, and how late messages went out
    (seconds after their scheduled wall time; the publishing overhead and the sleep's wake-up delay)."""

    counts: Counter[str] = field(default_factory=Counter)
    msgtypes: dict[str, str] = field(default_factory=dict)
    passes: int = 0
    lateness_s: list[float] = field(default_factory=list)
    interrupted: bool = False

    def lateness_percentile_s(self, q: float) -> float:
        return float(np.percentile(self.lateness_s, q)) if self.lateness_s else 0.0


def replay(
    bag: Annotated[Path, typer.Argument(help="a rosbag2 folder or its .mcap/.db3")],
    rate: Annotated[float, typer.Option("--rate", help="playback speed (2 = twice as fast)")] = 1.0,
    topics: Annotated[
        list[str] | None, typer.Option("--topic", help="a topic to publish (repeatable; default: the sensor topics)")
    ] = None,
    loop: Annotated[bool, typer.Option("--loop", help="start over at the end, until Ctrl-C")] = False,
) -> None:
    """Publish a bag's sensor topics on ROS 2 with their original timing, so that it can drive a live node."""
    stats = replay_bag(bag, rate, topics, loop)
    print_stats(stats, console)


def replay_bag(
    bag: Path,
    rate: float = 1.0,
    topics: list[str] | None = None,
    loop: bool = False,
    *,
    backend: Backend | None = None,
    wait_for_subscribers_s: float = 2.0,
    stop: threading.Event | None = None,
) -> ReplayStats:
    """The replay itself. ``backend`` (default: a node of its own, shut down at the end) lets a caller
    share one; ``stop`` ends the replay early (as Ctrl-C does). A bag that breaks off is published up to
    the break and then its TruncatedRecordingError is raised."""
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not math.isfinite(rate) or rate <= 0:
        raise ConfigError(f"--rate must be a positive number, not {rate!r}")
    if bag.suffix in (".bag", ".pcap", ".cap"):
        raise RecordingError(f"{bag}: replay publishes rosbag2 (CDR) bags; {bag.suffix} files are not supported")
    storage = open_storage(bag)
    try:
        selected = _select_topics(storage, topics)
        own = backend is None
        node = open_backend(NODE_NAME) if backend is None else backend
        try:
            return _run(storage, selected, node, rate, loop, wait_for_subscribers_s, stop or threading.Event())
        finally:
            if own:
                node.shutdown()
    finally:
        storage.close()


def _select_topics(storage: Storage, wanted: list[str] | None) -> dict[str, str]:
    """topic -> message type of what will be published; every type must be one the type store knows."""
    info = storage.topics()
    available = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(info.items())) or "no topics"
    if wanted:
        missing = [t for t in wanted if t not in info]
        if missing:
            raise RecordingError(f"{storage.path}: no topic {', '.join(missing)} (the bag has: {available})")
        chosen = {t: info[t].msgtype for t in wanted}
    else:
        chosen = {
            t: i.msgtype for t, i in info.items() if i.msgtype in SENSOR_TYPES or t in (TF_TOPIC, TF_STATIC_TOPIC)
        }
        if not chosen:
            raise RecordingError(f"{storage.path}: no sensor topics to replay (the bag has: {available})")
    store = ros2_typestore()
    unknown = sorted(f"{t} ({m})" for t, m in chosen.items() if m not in store.types)
    if unknown:
        raise RecordingError(f"{storage.path}: message types unknown to the ROS 2 type store: {', '.join(unknown)}")
    return chosen


def _run(
    storage: Storage,
    selected: dict[str, str],
    node: Backend,
    rate: float,
    loop: bool,
    wait_s: float,
    stop: threading.Event,
) -> ReplayStats:
    stats = ReplayStats(msgtypes=dict(selected))
    publishers = {t: node.publisher(t, m, natural_qos(t, m, "publisher")) for t, m in selected.items()}
    try:
        _wait_for_subscribers(list(publishers.values()), wait_s, stop)
        while not stop.is_set():
            sent = _one_pass(storage, publishers, rate, stats, stop)
            stats.passes += 1
            if not loop or sent == 0:  # an empty bag would make --loop spin
                break
    except KeyboardInterrupt:  # Ctrl-C ends a replay normally: report what was sent
        stats.interrupted = True
    finally:
        _linger(publishers)
    stats.interrupted = stats.interrupted or stop.is_set()
    return stats


def _one_pass(
    storage: Storage, publishers: dict[str, Publisher], rate: float, stats: ReplayStats, stop: threading.Event
) -> int:
    """One pass over the bag; returns how many messages went out."""
    sent = 0
    first_log_ns: int | None = None
    start = time.monotonic()
    for raw in storage.messages(publishers):
        if first_log_ns is None:
            first_log_ns = raw.log_ns
        due = start + (raw.log_ns - first_log_ns) / 1e9 / rate
        delay = due - time.monotonic()
        if delay > 0 and stop.wait(delay):
            return sent
        publishers[raw.topic].publish_serialized(raw.data)
        sent += 1
        stats.counts[raw.topic] += 1
        stats.lateness_s.append(time.monotonic() - due)
    return sent


def _wait_for_subscribers(publishers: list[Publisher], wait_s: float, stop: threading.Event) -> None:
    """Until every publisher has a match, at most ``wait_s``: discovery takes a moment, and messages
    published before a subscriber matched are lost to it."""
    deadline = time.monotonic() + max(0.0, wait_s)
    while time.monotonic() < deadline and not stop.is_set():
        if all(p.subscription_count() > 0 for p in publishers):
            return
        time.sleep(_POLL_S)


def _linger(publishers: dict[str, Publisher], timeout_s: float = 2.0) -> None:
    """Give reliable subscribers the chance to acknowledge the last messages before the writers go
    (a second Ctrl-C cuts it short)."""
    deadline = time.monotonic() + timeout_s
    try:
        for publisher in publishers.values():
            publisher.wait_for_all_acked(max(0.0, deadline - time.monotonic()))
    except KeyboardInterrupt:
        pass


def print_stats(stats: ReplayStats, out: Console) -> None:
    table = Table(title=f"replayed ({stats.passes} pass{'es' if stats.passes != 1 else ''})")
    table.add_column("topic")
    table.add_column("type")
    table.add_column("messages", justify="right")
    for topic in sorted(stats.msgtypes):
        table.add_row(topic, stats.msgtypes[topic], str(stats.counts[topic]))
    out.print(table)
    p50, p99 = stats.lateness_percentile_s(50), stats.lateness_percentile_s(99)
    out.print(f"sent late by {1e3 * p50:.2f} ms (p50), {1e3 * p99:.2f} ms (p99)", highlight=False)
    if stats.interrupted:
        out.print("[yellow]stopped before the end of the bag[/]", highlight=False)
