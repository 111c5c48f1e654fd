"""The thrusters: commands to the M5Stack through the thruster link, and on /thrust_command for the log.

Safety first: any doubt ends in neutral. ``neutral`` disarms the link (the firmware then outputs 1500 us on
every ESC at once; a zero-force command would be rate-limited by the PWM shaper and take a while), ``estop``
latches the firmware's e-stop. A link error while commanding is itself a reason for neutral. Without a
device the commands are only published, so a mission can be dry-run and logged. All methods are safe to
call from any thread (the estimator's commands, the spinner's e-stop, the watchdog, a signal handler).
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable

import numpy as np

from pierlio.core.errors import DriverError, PierlioError
from pierlio.drivers.serial_port import SerialPort
from pierlio.drivers.thrusters.link import ThrusterLink
from pierlio.drivers.types import ThrustCommand
from pierlio.node.params import NodeParams
from pierlio.ros.interface import DEFAULT_QOS, Backend

FLOAT64_ARRAY = "std_msgs/msg/Float64MultiArray"
IDLE, ARMED, NEUTRAL, ESTOPPED = "idle", "armed", "neutral", "estopped"


class ThrustOutput:
    """``state`` is idle (never armed), armed, neutral (with ``reason``) or estopped."""

    def __init__(self, backend: Backend, params: NodeParams, clock_ns: Callable[[], int]) -> None:
        self._store = backend.store
        self._pub = backend.publisher(params.topics.thrust_command, FLOAT64_ARRAY, DEFAULT_QOS)
        self._clock_ns = clock_ns
        self._lock = threading.RLock()
        self.state = IDLE
        self.reason = ""
        self.commands = 0
        self.link_errors = 0
        self.link: ThrusterLink | None = None
        if params.thrusters.device:
            port = SerialPort(params.thrusters.device, params.thrusters.baud)
            link = ThrusterLink(port)
            try:
                link.open()
            except PierlioError as err:
                link.close()
                raise DriverError(f"thrusters on {params.thrusters.device}: {err}") from err
            self.link = link

    @property
    def armed(self) -> bool:
        return self.state == ARMED

    def arm(self) -> None:
        """Arm for a mission; refused (DriverError) while e-stopped or when the firmware says no."""
        with self._lock:
            if self.state == ESTOPPED:
                raise DriverError("thrusters are e-stopped; clear the e-stop on the boat before a mission")
            if self.link is not None:
                self.link.arm()
            self.state, self.reason = ARMED, ""

    def command(self, cmd: ThrustCommand) -> bool:
        """Send one command when armed (False otherwise); a link failure puts the thrusters to neutral."""
        with self._lock:
            if self.state != ARMED:
                return False
            self._publish(cmd.forces_n)
            self.commands += 1
            if self.link is None:
                return True
            try:
                self.link.command(cmd)
            except PierlioError as err:
                self.link_errors += 1
                self.neutral(f"thruster link: {err}")
                return False
            return True

    def neutral(self, reason: str) -> None:
        """Thrusters to neutral at once (disarmed); idempotent, never raises."""
        with self._lock:
            if self.state == ESTOPPED:
                return
            was = self.state
            self.state, self.reason = NEUTRAL, reason
            if was == ARMED or self.link is not None:
                self._publish((0.0, 0.0, 0.0, 0.0))
            if self.link is not None:
                try:
                    self.link.disarm()
                except PierlioError as err:  # the firmware's watchdog goes neutral without commands anyway
                    self.link_errors += 1
                    self.reason = f"{reason}; disarm failed: {err}"

    def estop(self, reason: str = "e-stop topic") -> None:
        with self._lock:
            self.state, self.reason = ESTOPPED, reason
            self._publish((0.0, 0.0, 0.0, 0.0))
            if self.link is not None:
                try:
                    self.link.estop()
                except PierlioError as err:
                    self.link_errors += 1
                    self.reason = f"{reason}; e-stop not acknowledged: {err}"

    def close(self) -> None:
        with self._lock:
            self.neutral("node shutting down")
            if self.link is not None:
                self.link.close()
                self.link = None

    def link_state(self) -> str:
        """What the microcontroller last reported ('none' without a device)."""
        if self.link is None:
            return "none"
        telemetry = self.link.telemetry
        return "no telemetry" if telemetry is None else telemetry.state.name

    def _publish(self, forces_n: tuple[float, ...] | np.ndarray) -> None:
        t = self._store.types
        layout = t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        with contextlib.suppress(PierlioError):  # the log topic failing (shutting down) must not block a neutral
            self._pub.publish(t[FLOAT64_ARRAY](layout=layout, data=np.asarray(forces_n, dtype=np.float64)))
