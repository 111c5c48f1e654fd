"""/diagnostics: one DiagnosticArray a second saying what the node is doing and what is wrong.

Statuses (names start with ``pierlio:`` so rqt_robot_monitor groups them): the estimator (initialized,
health, degeneracy, failures, the measurement queue), GNSS (fixes used, rejected and why), one per input
(counts, malformed, age, driver counters), and the thrusters with the mission. Levels follow
diagnostic_msgs: OK, WARN, ERROR, STALE (an input that never sent anything).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from rosbags.typesys.store import Typestore

from pierlio.node.health import ERROR, OK, WARN, Health, InputStatus
from pierlio.recordings.convert import make_header

DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
PREFIX = "pierlio: "


@dataclass
class EstimatorSnapshot:
    """The estimator's state as its thread last saw it (read by the spinner without touching the estimator)."""

    initialized: bool = False
    failed: str = ""
    waiting_for: str = ""
    scans: int = 0
    states: int = 0
    keyframes: int = 0
    lidar_rejected: int = 0
    recoveries: int = 0
    smoother_errors: int = 0
    loop_closures: int = 0
    scans_dropped: dict[str, int] = field(default_factory=dict)
    gnss_used: int = 0
    gnss_rejected: dict[str, int] = field(default_factory=dict)
    last_gnss: str = ""
    gnss_aligned: bool = False  # L aligned to ENU: until then the fixes taken are held, not yet in the graph
    degenerate: bool = False
    min_eigenvalue: float = 0.0
    condition_number: float = 0.0
    last_reason: str = ""
    processing_ms: float = 0.0
    queue_depth: int = 0
    extrinsics: str = ""
    dropped_before_start: int = 0


def _kv(store: Typestore, values: Mapping[str, object]) -> list[Any]:
    kv = store.types["diagnostic_msgs/msg/KeyValue"]
    return [kv(key=str(k), value=str(v)) for k, v in values.items()]


def _status(store: Typestore, level: int, name: str, message: str, values: Mapping[str, object]) -> Any:
    status = store.types["diagnostic_msgs/msg/DiagnosticStatus"]
    return status(level=level, name=PREFIX + name, message=message, hardware_id="pierlio", values=_kv(store, values))


def estimator_status(store: Typestore, s: EstimatorSnapshot, health: Health) -> Any:
    can, why = health.can_estimate()
    if s.failed:
        level, message = ERROR, f"estimator failed: {s.failed}"
    elif not can:
        level, message = ERROR, why
    elif s.waiting_for:
        level, message = WARN, f"waiting for {s.waiting_for}"
    elif not s.initialized:
        level, message = WARN, "initializing (needs a few seconds of LiDAR and IMU)"
    elif s.degenerate:
        level, message = WARN, "tracking; the last scan was degenerate"
    else:
        level, message = OK, "tracking"
    values = {
        "initialized": s.initialized, "scans": s.scans, "states": s.states, "keyframes": s.keyframes,
        "lidar_factors_rejected": s.lidar_rejected, "recoveries": s.recoveries,
        "smoother_errors": s.smoother_errors, "loop_closures": s.loop_closures,
        "scans_dropped": s.scans_dropped or "none", "last_scan": s.last_reason, "degenerate": s.degenerate,
        "min_eigenvalue": f"{s.min_eigenvalue:.4g}", "condition_number": f"{s.condition_number:.4g}",
        "processing_ms_per_scan": f"{s.processing_ms:.1f}", "queue_depth": s.queue_depth,
        "extrinsics": s.extrinsics or "unknown", "measurements_dropped_before_start": s.dropped_before_start,
        "faults": "; ".join(health.faults[-3:]) or "none",
    }  # fmt: skip
    return _status(store, level, "estimator", message, values)


def gnss_status(store: Typestore, s: EstimatorSnapshot, use_gnss: bool) -> Any:
    rejected = sum(s.gnss_rejected.values())
    if not use_gnss:
        level, message = OK, "GNSS not used (use_gnss false)"
    elif s.gnss_used and not s.gnss_aligned:
        held = f"{s.gnss_used} fixes held until L is aligned to ENU (after a few metres of travel)"
        level, message = WARN, f"{held}, {rejected} rejected"
    elif s.gnss_used:
        level, message = OK, f"{s.gnss_used} fixes used, {rejected} rejected"
    else:
        level, message = WARN, f"no fix used yet ({rejected} rejected)"
    values = {"used": s.gnss_used, "rejected": rejected, "rejections": s.gnss_rejected or "none",
              "last_decision": s.last_gnss or "none", "enu_aligned": s.gnss_aligned}  # fmt: skip
    return _status(store, level, "gnss", message, values)


def input_status(store: Typestore, status: InputStatus, transport_malformed: int) -> Any:
    age = status.age_s()
    values: dict[str, object] = {
        "received": status.received,
        "malformed": status.malformed + transport_malformed,
        "malformed_content": status.malformed,
        "malformed_transport": transport_malformed,
        "last_seen_age_s": "never" if age is None else f"{age:.3f}",
        "timeout_s": status.timeout_s,
        "errors": dict(status.errors) or "none",
    }
    values.update(status.extra)
    level = status.level()
    if transport_malformed and level == OK:
        level = WARN
    return _status(store, level, f"input {status.name}", status.summary(), values)


def thrust_status(store: Typestore, state: str, reason: str, link: str, commands: int, errors: int,
                  mission: str) -> Any:  # fmt: skip
    level = ERROR if state == "estopped" else WARN if errors else OK
    message = f"{state}" + (f" ({reason})" if reason else "") + f"; mission {mission}"
    values = {"state": state, "reason": reason or "none", "link": link, "commands_sent": commands,
              "link_errors": errors, "mission": mission}  # fmt: skip
    return _status(store, level, "thrusters", message, values)


def diagnostic_array(store: Typestore, stamp_ns: int, statuses: list[Any]) -> Any:
    return store.types[DIAGNOSTIC_ARRAY](header=make_header(stamp_ns, "", store), status=statuses)
