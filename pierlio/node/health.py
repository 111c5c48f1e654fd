"""What the node knows about its inputs: per input counts, the last arrival, and whether it went silent.

Every input (a ROS subscription or a driver) reports here; the diagnostics read it once a second and the
thruster guard asks whether the sensors the pose depends on are alive. Counters are plain ints written by
one thread and read by others (a stale read by one message is harmless; the GIL keeps each int whole).
Ages are on the monotonic clock: a ROS clock jump must not make a sensor look alive or dead.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass, field

# Diagnostic levels (diagnostic_msgs/DiagnosticStatus).
OK, WARN, ERROR, STALE = 0, 1, 2, 3


@dataclass
class InputStatus:
    """One input: ``received`` good measurements, ``malformed`` dropped, driver-level errors by reason."""

    name: str
    timeout_s: float
    required: bool  # the pose cannot be estimated without it (IMU, LiDAR); GNSS is optional
    received: int = 0
    malformed: int = 0
    errors: Counter[str] = field(default_factory=Counter)
    extra: dict[str, int] = field(default_factory=dict)  # driver counts: packets, checksum errors, ...
    last_mono_ns: int | None = None
    last_error: str = ""

    def seen(self, now_ns: int | None = None) -> None:
        self.received += 1
        self.last_mono_ns = time.monotonic_ns() if now_ns is None else now_ns

    def bad(self, reason: str) -> None:
        self.malformed += 1
        self.last_error = reason[:200]

    def error(self, reason: str) -> None:
        self.errors[reason[:80]] += 1
        self.last_error = reason[:200]

    def age_s(self, now_ns: int | None = None) -> float | None:
        if self.last_mono_ns is None:
            return None
        return ((time.monotonic_ns() if now_ns is None else now_ns) - self.last_mono_ns) / 1e9

    def stale(self, now_ns: int | None = None) -> bool:
        """Silent for longer than its timeout (never having arrived counts as silent)."""
        age = self.age_s(now_ns)
        return age is None or age > self.timeout_s

    def level(self, now_ns: int | None = None) -> int:
        if self.last_mono_ns is None:
            return STALE
        if self.stale(now_ns):
            return ERROR if self.required else WARN
        return WARN if self.malformed or self.errors else OK

    def summary(self, now_ns: int | None = None) -> str:
        age = self.age_s(now_ns)
        if age is None:
            return "nothing received yet"
        if self.stale(now_ns):
            return f"silent for {age:.1f} s (timeout {self.timeout_s:g} s)"
        return "ok" if not (self.malformed or self.errors) else f"ok; last problem: {self.last_error}"


class Health:
    """The registry of inputs, plus the node-level faults (an estimator failure, a driver that died)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.inputs: dict[str, InputStatus] = {}
        self.faults: list[str] = []

    def add(self, name: str, timeout_s: float, required: bool) -> InputStatus:
        with self._lock:
            status = InputStatus(name, timeout_s, required)
            self.inputs[name] = status
            return status

    def fault(self, reason: str) -> None:
        with self._lock:
            self.faults.append(reason[:300])

    def lost_required(self, now_ns: int | None = None) -> list[str]:
        """Required inputs that went silent after having started (before the first message nothing is lost)."""
        return [s.name for s in self.inputs.values() if s.required and s.received and s.stale(now_ns)]

    def can_estimate(self, now_ns: int | None = None) -> tuple[bool, str]:
        """Whether odometry can go on: it needs the IMU (propagation) and the LiDAR (drift correction)."""
        lost = self.lost_required(now_ns)
        if lost:
            return False, f"cannot estimate: {', '.join(lost)} lost"
        return True, "ok"
