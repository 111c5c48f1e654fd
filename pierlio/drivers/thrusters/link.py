"""The PC side of the thruster link: arm/disarm/e-stop, shaped thrust commands, heartbeat and telemetry.

A background thread reads telemetry and sends a HEARTBEAT every ``heartbeat_period_ns``. It never repeats a
thrust command: the firmware's watchdog must see the controller stop if the controller stops. The PC keeps
its own view of "armed" and only clears it from telemetry that acknowledges a frame sent after the ARM, so an
old report still in flight cannot cancel a fresh arm.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from pydantic import Field

from pierlio.core.errors import DriverError, TransportError
from pierlio.core.model import StrictModel
from pierlio.drivers.serial_port import ByteLink
from pierlio.drivers.t200 import T200Model
from pierlio.drivers.thrusters.protocol import (
    Command,
    Control,
    FrameType,
    LinkState,
    Message,
    MessageDecoder,
    Telemetry,
    TelemetryFlag,
    encode,
    seq_newer,
)
from pierlio.drivers.thrusters.shaping import PwmShaper, Shaped, ShapingConfig, ThrustCurve
from pierlio.drivers.types import ThrustCommand

# How long the receive thread waits for telemetry before it checks for a due heartbeat or a stop.
POLL_S = 0.01

# The states that mean a request worked (a DISARM while e-stopped has nothing left to do).
_EXPECT = {
    FrameType.ARM: {LinkState.ARMED},
    FrameType.DISARM: {LinkState.DISARMED, LinkState.ESTOPPED},
    FrameType.ESTOP: {LinkState.ESTOPPED},
    FrameType.CLEAR_ESTOP: {LinkState.DISARMED},
}


class LinkConfig(StrictModel):
    heartbeat_period_ns: int = Field(default=100_000_000, gt=0)
    # No telemetry for this long and the PC refuses to command: it would be driving blind.
    telemetry_timeout_ns: int = Field(default=500_000_000, gt=0)
    reply_timeout_ns: int = Field(default=300_000_000, gt=0)
    control_retries: int = Field(default=3, ge=1)
    shaping: ShapingConfig = Field(default_factory=ShapingConfig)


@dataclass
class LinkStats:
    telemetry_frames: int = 0
    telemetry_lost: int = 0  # gaps in the microcontroller's sequence numbers
    forces_clamped: int = 0
    pwm_clamped: int = 0
    commands_sent: int = 0
    heartbeats_sent: int = 0


def _not_older(ack: int, sent: int) -> bool:
    return ack == sent or seq_newer(ack, sent)


class ThrusterLink:
    """Talk to the thruster microcontroller over ``transport``; use as a context manager."""

    def __init__(
        self,
        transport: ByteLink,
        curve: ThrustCurve | None = None,
        config: LinkConfig | None = None,
        clock_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if curve is None:
            curve = T200Model.default()
        self.config = config or LinkConfig()
        self.shaper = PwmShaper(curve, self.config.shaping)
        self.stats = LinkStats()
        self.decoder = MessageDecoder()
        self._transport = transport
        self._clock_ns = clock_ns
        self._cond = threading.Condition()
        self._write_lock = threading.Lock()
        self._tx_seq = 0
        self._telemetry: Telemetry | None = None
        self._telemetry_ns = 0
        self._armed_seq: int | None = None
        self._next_heartbeat_ns = 0
        self._stop = threading.Event()
        self._synced = threading.Event()  # no frame may go out before the sequence is synchronised
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="thruster-link", daemon=True)

    def __enter__(self) -> ThrusterLink:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- lifecycle -------------------------------------------------------------------------------------

    def open(self) -> Telemetry:
        """Start the reader, wait for the first telemetry and continue the firmware's sequence after it."""
        self._transport.write(b"\x00")  # ends any half frame the firmware holds from before
        self._thread.start()
        first = self.wait_telemetry(lambda t: True, "first telemetry")
        with self._write_lock:
            self._tx_seq = (first.ack_seq + 1) & 0xFFFF if TelemetryFlag.SEQ_VALID in first.flags else 0
        self._synced.set()
        return first

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._transport.close()

    # -- state changes ---------------------------------------------------------------------------------

    def arm(self) -> Telemetry:
        t = self._request(FrameType.ARM)
        self.shaper.reset(self._clock_ns())
        return t

    def disarm(self) -> Telemetry:
        return self._request(FrameType.DISARM)

    def estop(self) -> Telemetry:
        return self._request(FrameType.ESTOP)

    def clear_estop(self) -> Telemetry:
        return self._request(FrameType.CLEAR_ESTOP)

    def _request(self, kind: FrameType) -> Telemetry:
        """Send ``kind`` until a telemetry frame acknowledges it; check the state it reports."""
        want = _EXPECT[kind]
        if kind is not FrameType.ARM:
            self._armed_seq = None  # stop commanding at once, before the firmware has even heard
        for _ in range(self.config.control_retries):
            seq = self._send(lambda s: Control(s, kind))
            if kind is FrameType.ARM:
                self._armed_seq = seq
            try:
                t = self.wait_telemetry(_acks_fn(seq), f"acknowledgement of {kind.name}")
            except DriverError:
                continue
            if t.state not in want:
                self._armed_seq = None
                raise DriverError(f"{kind.name} refused: microcontroller is {t.state.name}")
            return t
        self._armed_seq = None
        raise DriverError(f"{kind.name} not acknowledged after {self.config.control_retries} tries")

    # -- thrust ----------------------------------------------------------------------------------------

    def command(self, cmd: ThrustCommand) -> Shaped:
        """Shape ``cmd`` (newtons, T1..T4) into pulse widths and send them; refuses unless armed."""
        self._raise_if_failed()
        now = self._clock_ns()
        with self._cond:
            t, age = self._telemetry, now - self._telemetry_ns
        if t is None or age > self.config.telemetry_timeout_ns:
            raise TransportError(f"no telemetry from the thruster microcontroller for {age / 1e6:.0f} ms")
        if self._armed_seq is None:
            raise DriverError(f"thrusters are not armed (microcontroller reports {t.state.name})")
        shaped = self.shaper.shape(cmd.forces_n, t.supply_v, now)
        self.stats.forces_clamped += shaped.forces_clamped
        self.stats.pwm_clamped += shaped.pwm_clamped
        self._send(lambda s: Command(s, shaped.pwm_us))
        self.stats.commands_sent += 1
        return shaped

    # -- telemetry -------------------------------------------------------------------------------------

    @property
    def telemetry(self) -> Telemetry | None:
        with self._cond:
            return self._telemetry

    @property
    def armed(self) -> bool:
        return self._armed_seq is not None

    def wait_telemetry(self, pred: Callable[[Telemetry], bool], what: str = "telemetry") -> Telemetry:
        """Block until a telemetry frame satisfying ``pred`` arrives (one already held counts)."""
        deadline = time.monotonic() + self.config.reply_timeout_ns / 1e9
        with self._cond:
            while self._telemetry is None or not pred(self._telemetry):
                self._raise_if_failed()
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DriverError(f"thruster link: timed out waiting for {what}")
                self._cond.wait(left)
            return self._telemetry

    # -- internals -------------------------------------------------------------------------------------

    def _send(self, build: Callable[[int], Message]) -> int:
        self._raise_if_failed()
        with self._write_lock:
            seq = self._tx_seq
            self._tx_seq = (seq + 1) & 0xFFFF
            self._transport.write(encode(build(seq)))
        return seq

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise TransportError(f"thruster link stopped: {self._error}") from self._error

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                for msg in self.decoder.feed(self._transport.read(POLL_S)):
                    if isinstance(msg, Telemetry):
                        self._on_telemetry(msg)
                self._heartbeat()
        except Exception as err:  # recorded here, re-raised in the caller's thread
            self._error = err
            with self._cond:
                self._cond.notify_all()

    def _heartbeat(self) -> None:
        now = self._clock_ns()
        if not self._synced.is_set() or now < self._next_heartbeat_ns:
            return
        self._next_heartbeat_ns = now + self.config.heartbeat_period_ns
        self._send(lambda s: Control(s, FrameType.HEARTBEAT))
        self.stats.heartbeats_sent += 1

    def _on_telemetry(self, t: Telemetry) -> None:
        with self._cond:
            prev = self._telemetry
            if prev is not None:
                self.stats.telemetry_lost += (t.seq - prev.seq - 1) % 0x10000
            self.stats.telemetry_frames += 1
            armed_seq = self._armed_seq
            if armed_seq is not None and _acks(t, armed_seq) and t.state is not LinkState.ARMED:
                self._armed_seq = None  # the firmware went neutral (watchdog, e-stop) after our ARM
            self._telemetry, self._telemetry_ns = t, self._clock_ns()
            self._cond.notify_all()


def _acks(t: Telemetry, seq: int) -> bool:
    return TelemetryFlag.SEQ_VALID in t.flags and _not_older(t.ack_seq, seq)


def _acks_fn(seq: int) -> Callable[[Telemetry], bool]:
    return lambda t: _acks(t, seq)
