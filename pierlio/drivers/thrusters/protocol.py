"""Thruster-link messages: the frame body layout, and encoding/decoding between messages and wire bytes.

Body (before CRC and COBS, see framing.py), all integers little-endian::

    version:u8  type:u8  seq:u16  payload...

PC -> microcontroller: COMMAND (four PWM pulse widths, u16 microseconds, in T1..T4 order), and the
payload-less ARM, DISARM, ESTOP, CLEAR_ESTOP, HEARTBEAT. Microcontroller -> PC: TELEMETRY. Each sender keeps
its own 16-bit sequence counter that wraps. The spec a firmware author implements is docs/thruster-link.md.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, field

from pierlio.core.errors import ProtocolError
from pierlio.drivers.thrusters.framing import FrameSplitter, unwrap, wrap

PROTOCOL_VERSION = 1
SEQ_MODULUS = 1 << 16

_HEADER = struct.Struct("<BBH")
_COMMAND = struct.Struct("<4H")
_TELEMETRY = struct.Struct("<BBH4HIIIHI")

Pwm4 = tuple[int, int, int, int]


class FrameType(enum.IntEnum):
    """The ``type`` byte. Bit 7 set marks frames sent by the microcontroller."""

    COMMAND = 0x01
    ARM = 0x02
    DISARM = 0x03
    ESTOP = 0x04
    CLEAR_ESTOP = 0x05
    HEARTBEAT = 0x06
    TELEMETRY = 0x81


CONTROL_TYPES = frozenset(
    {FrameType.ARM, FrameType.DISARM, FrameType.ESTOP, FrameType.CLEAR_ESTOP, FrameType.HEARTBEAT}
)


class LinkState(enum.IntEnum):
    """The microcontroller's output state, as reported in TELEMETRY."""

    DISARMED = 0
    ARMED = 1
    ESTOPPED = 2
    WATCHDOG_TRIPPED = 3


class TelemetryFlag(enum.IntFlag):
    """Bits of TELEMETRY's ``flags`` byte."""

    NONE = 0
    SEQ_VALID = 0x01  # a PC frame has been accepted since boot, so ``ack_seq`` means something
    SUPPLY_MEASURED = 0x02  # ``supply_mv`` is a measurement (otherwise it is 0)


@dataclass(frozen=True, slots=True)
class Command:
    """Four ESC pulse widths in microseconds, T1..T4 (left-front, left-rear, right-rear, right-front)."""

    seq: int
    pwm_us: Pwm4


@dataclass(frozen=True, slots=True)
class Control:
    """A payload-less frame: ARM, DISARM, ESTOP, CLEAR_ESTOP or HEARTBEAT."""

    seq: int
    kind: FrameType


@dataclass(frozen=True, slots=True)
class Telemetry:
    """The microcontroller's report: its state, the last PC sequence it accepted, what it actually outputs."""

    seq: int
    state: LinkState
    flags: TelemetryFlag
    ack_seq: int
    pwm_out_us: Pwm4
    clamped_count: int
    bad_frame_count: int
    stale_count: int
    supply_mv: int
    uptime_ms: int

    @property
    def supply_v(self) -> float | None:
        """Measured supply in volts, or None when the board does not measure it."""
        return self.supply_mv / 1000.0 if TelemetryFlag.SUPPLY_MEASURED in self.flags else None


Message = Command | Control | Telemetry


def seq_newer(seq: int, last: int) -> bool:
    """Serial-number order (RFC 1982 style): is ``seq`` 1..32767 steps after ``last``, modulo 2^16?"""
    return 0 < (seq - last) % SEQ_MODULUS < SEQ_MODULUS // 2


def _u16(name: str, value: int) -> int:
    if not 0 <= value < SEQ_MODULUS:
        raise ProtocolError(f"{name} {value} does not fit in an unsigned 16-bit field")
    return value


def encode_body(msg: Message) -> bytes:
    """The unframed body of ``msg``."""
    seq = _u16("sequence number", msg.seq)
    if isinstance(msg, Command):
        pwm = tuple(_u16("PWM value", int(p)) for p in msg.pwm_us)
        return _HEADER.pack(PROTOCOL_VERSION, FrameType.COMMAND, seq) + _COMMAND.pack(*pwm)
    if isinstance(msg, Control):
        if msg.kind not in CONTROL_TYPES:
            raise ProtocolError(f"{msg.kind.name} is not a payload-less control frame")
        return _HEADER.pack(PROTOCOL_VERSION, msg.kind, seq)
    try:
        payload = _TELEMETRY.pack(
            msg.state,
            msg.flags,
            msg.ack_seq,
            *msg.pwm_out_us,
            msg.clamped_count,
            msg.bad_frame_count,
            msg.stale_count,
            msg.supply_mv,
            msg.uptime_ms,
        )
    except struct.error as err:
        raise ProtocolError(f"telemetry field out of range: {err}") from err
    return _HEADER.pack(PROTOCOL_VERSION, FrameType.TELEMETRY, seq) + payload


def encode(msg: Message) -> bytes:
    """``msg`` as bytes ready for the wire (CRC, COBS and the trailing delimiter included)."""
    return wrap(encode_body(msg))


def decode_body(body: bytes) -> Message:
    """Parse one CRC-checked body; unknown versions, types or payload sizes are a ProtocolError."""
    if len(body) < _HEADER.size:
        raise ProtocolError(f"frame body of {len(body)} bytes is shorter than the 4-byte header")
    version, type_byte, seq = _HEADER.unpack_from(body)
    if version != PROTOCOL_VERSION:
        raise ProtocolError(f"protocol version {version}, expected {PROTOCOL_VERSION}")
    try:
        kind = FrameType(type_byte)
    except ValueError as err:
        raise ProtocolError(f"unknown frame type 0x{type_byte:02X}") from err
    payload = body[_HEADER.size :]
    want = {FrameType.COMMAND: _COMMAND.size, FrameType.TELEMETRY: _TELEMETRY.size}.get(kind, 0)
    if len(payload) != want:
        raise ProtocolError(f"{kind.name} frame carries {len(payload)} payload bytes, expected {want}")
    if kind is FrameType.COMMAND:
        p = _COMMAND.unpack(payload)
        return Command(seq, (p[0], p[1], p[2], p[3]))
    if kind is FrameType.TELEMETRY:
        return _telemetry(seq, _TELEMETRY.unpack(payload))
    return Control(seq, kind)


def _telemetry(seq: int, f: tuple[int, ...]) -> Telemetry:
    try:
        state = LinkState(f[0])
    except ValueError as err:
        raise ProtocolError(f"telemetry reports unknown state {f[0]}") from err
    return Telemetry(
        seq=seq,
        state=state,
        flags=TelemetryFlag(f[1]),
        ack_seq=f[2],
        pwm_out_us=(f[3], f[4], f[5], f[6]),
        clamped_count=f[7],
        bad_frame_count=f[8],
        stale_count=f[9],
        supply_mv=f[10],
        uptime_ms=f[11],
    )


def decode(wire: bytes) -> Message:
    """Exactly one encoded frame (with or without its trailing delimiter) back to a message."""
    return decode_body(unwrap(wire[:-1] if wire.endswith(b"\x00") else wire))


@dataclass
class MessageDecoder:
    """Streaming decoder: bytes in, messages out; damaged or unknown frames are counted and skipped.

    ``bad_frames`` counts every frame thrown away for any reason (CRC, COBS, oversize, layout); the
    splitter's ``stats`` break that down. A good frame after a bad one is never lost.
    """

    splitter: FrameSplitter = field(default_factory=FrameSplitter)
    layout_errors: int = 0

    def feed(self, data: bytes) -> list[Message]:
        out: list[Message] = []
        for body in self.splitter.feed(data):
            try:
                out.append(decode_body(body))
            except ProtocolError:
                self.layout_errors += 1
        return out

    @property
    def bad_frames(self) -> int:
        s = self.splitter.stats
        return s.crc_errors + s.malformed + s.oversize + self.layout_errors
