"""The microcontroller's side of the thruster link as a pure state machine (bytes and a clock in, bytes out).

This is the reference behaviour of docs/thruster-link.md, written to run in an emulator (emulator.py) and
to be ported to the M5Stack. It is the last line of defence, so it trusts nothing the PC sends:

- outputs are neutral (1500 us) unless ARMED and the last COMMAND is younger than the watchdog timeout;
- a watchdog trip latches WATCHDOG_TRIPPED (neutral) until the PC sends ARM again;
- ESTOP latches from any state; only CLEAR_ESTOP leaves it, and it leaves to DISARMED, never ARMED;
- every PWM value is clamped to 1100-1900 us and each clamped value is counted;
- damaged frames are counted and dropped; a frame whose sequence number is not newer than the last
  accepted one is counted and ignored, except ESTOP and DISARM, which only ever make the boat safer.
"""

from __future__ import annotations

from pydantic import Field

from pierlio.core.model import StrictModel
from pierlio.drivers.thrusters.protocol import (
    Command,
    Control,
    FrameType,
    LinkState,
    Message,
    MessageDecoder,
    Pwm4,
    Telemetry,
    TelemetryFlag,
    encode,
    seq_newer,
)

NEUTRAL_US = 1500
_U32 = 1 << 32
# Frames a stale sequence number cannot veto: repeating them is harmless and refusing them is not.
_ALWAYS_HONOURED = frozenset({FrameType.ESTOP, FrameType.DISARM})


class FirmwareConfig(StrictModel):
    """The microcontroller's fixed limits (compiled into the firmware, not settable over the link)."""

    watchdog_timeout_ns: int = Field(default=200_000_000, gt=0)
    pwm_min_us: int = Field(default=1100, ge=1000, le=NEUTRAL_US)
    pwm_max_us: int = Field(default=1900, ge=NEUTRAL_US, le=2000)
    telemetry_period_ns: int = Field(default=50_000_000, gt=0)
    supply_mv: int | None = Field(default=None, ge=0, lt=1 << 16)


class Firmware:
    """State, counters and outputs of the microcontroller; feed it bytes with :meth:`receive`."""

    def __init__(self, config: FirmwareConfig, boot_ns: int) -> None:
        self.config = config
        self.state = LinkState.DISARMED
        self.pwm_out_us: Pwm4 = (NEUTRAL_US,) * 4
        self.clamped_count = 0
        self.stale_count = 0
        self._boot_ns = boot_ns
        self._decoder = MessageDecoder()
        self._wrong_direction = 0
        self._last_seq: int | None = None
        self._last_command_ns = boot_ns
        self._tx_seq = 0
        self._next_telemetry_ns = boot_ns

    @property
    def bad_frame_count(self) -> int:
        return self._decoder.bad_frames + self._wrong_direction

    def receive(self, data: bytes, now_ns: int) -> bytes:
        """Process bytes from the PC; returns the bytes to send back (telemetry after control frames)."""
        reply = bytearray()
        self._check_watchdog(now_ns)
        for msg in self._decoder.feed(data):
            if not self._accept(msg):
                continue
            if isinstance(msg, Command):
                self._apply_command(msg.pwm_us, now_ns)
            elif isinstance(msg, Control):
                self._apply_control(msg.kind, now_ns)
                reply += self.telemetry_frame(now_ns)
        return bytes(reply)

    def tick(self, now_ns: int) -> bytes:
        """Run the watchdog and the periodic telemetry; call this often (every millisecond or so)."""
        self._check_watchdog(now_ns)
        if now_ns < self._next_telemetry_ns:
            return b""
        self._next_telemetry_ns = now_ns + self.config.telemetry_period_ns
        return self.telemetry_frame(now_ns)

    def telemetry_frame(self, now_ns: int) -> bytes:
        flags = TelemetryFlag.NONE
        if self._last_seq is not None:
            flags |= TelemetryFlag.SEQ_VALID
        if self.config.supply_mv is not None:
            flags |= TelemetryFlag.SUPPLY_MEASURED
        msg = Telemetry(
            seq=self._tx_seq,
            state=self.state,
            flags=flags,
            ack_seq=self._last_seq or 0,
            pwm_out_us=self.pwm_out_us,
            clamped_count=self.clamped_count % _U32,
            bad_frame_count=self.bad_frame_count % _U32,
            stale_count=self.stale_count % _U32,
            supply_mv=self.config.supply_mv or 0,
            uptime_ms=((now_ns - self._boot_ns) // 1_000_000) % _U32,
        )
        self._tx_seq = (self._tx_seq + 1) & 0xFFFF
        return encode(msg)

    def _accept(self, msg: Message) -> bool:
        """Sequence gate: True when ``msg`` should act (and is then the newest accepted frame)."""
        if isinstance(msg, Telemetry):  # the PC never sends telemetry: a loop-back or a confused peer
            self._wrong_direction += 1
            return False
        if self._last_seq is None or seq_newer(msg.seq, self._last_seq):
            self._last_seq = msg.seq
            return True
        self.stale_count += 1
        return isinstance(msg, Control) and msg.kind in _ALWAYS_HONOURED

    def _apply_control(self, kind: FrameType, now_ns: int) -> None:
        new = next_state(self.state, kind)
        if new is LinkState.ARMED and self.state is not LinkState.ARMED:
            # Arming starts the watchdog (outputs are neutral until a COMMAND). A repeated ARM while armed
            # must not restart it, or ARM frames alone could hold the last thrust forever.
            self._last_command_ns = now_ns
        self._go(new)

    def _apply_command(self, pwm_us: Pwm4, now_ns: int) -> None:
        if self.state is not LinkState.ARMED:
            return  # thrust only ever comes out when armed; the sequence number was still consumed
        lo, hi = self.config.pwm_min_us, self.config.pwm_max_us
        clamped = tuple(min(max(p, lo), hi) for p in pwm_us)
        self.clamped_count += sum(1 for p, c in zip(pwm_us, clamped, strict=True) if p != c)
        self.pwm_out_us = (clamped[0], clamped[1], clamped[2], clamped[3])
        self._last_command_ns = now_ns

    def _check_watchdog(self, now_ns: int) -> None:
        age = now_ns - self._last_command_ns
        if self.state is LinkState.ARMED and age > self.config.watchdog_timeout_ns:
            self._go(LinkState.WATCHDOG_TRIPPED)

    def _go(self, state: LinkState) -> None:
        self.state = state
        if state is not LinkState.ARMED:
            self.pwm_out_us = (NEUTRAL_US,) * 4


def next_state(state: LinkState, kind: FrameType) -> LinkState:
    """The firmware's transition table for control frames (COMMAND and HEARTBEAT change no state)."""
    if kind is FrameType.ESTOP:
        return LinkState.ESTOPPED
    if state is LinkState.ESTOPPED:  # latched: only CLEAR_ESTOP leaves, and only to DISARMED
        return LinkState.DISARMED if kind is FrameType.CLEAR_ESTOP else state
    if kind is FrameType.DISARM:
        return LinkState.DISARMED
    if kind is FrameType.ARM:
        return LinkState.ARMED
    return state
