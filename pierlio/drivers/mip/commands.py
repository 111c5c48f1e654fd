"""MIP commands for configuring a 3DM-GX5 (base set 0x01, 3DM set 0x0C) and reading their replies.

A command is one packet in its command set holding one field whose descriptor names the command. The device
answers in the same set with an ACK/NACK field (0xF1: echoed command descriptor, error code), followed by any
response fields (device info 0x81, base rates 0x83 / 0x8A). Builders here are pure: they return bytes.
"""

from __future__ import annotations

import enum
import struct
from collections.abc import Mapping
from dataclasses import dataclass

from pierlio.core.errors import ProtocolError
from pierlio.drivers.mip.fields import FILTER_SET, SENSOR_SET, Ack, decode_field
from pierlio.drivers.mip.packet import MipPacket, RawField, build_packet

BASE_SET = 0x01
THREE_DM_SET = 0x0C

# Base set commands.
CMD_PING = 0x01
CMD_SET_IDLE = 0x02
CMD_GET_DEVICE_INFO = 0x03
CMD_RESUME = 0x06
# 3DM set commands.
CMD_GET_IMU_BASE_RATE = 0x06
CMD_GET_FILTER_BASE_RATE = 0x0B
CMD_IMU_MESSAGE_FORMAT = 0x08
CMD_FILTER_MESSAGE_FORMAT = 0x0A
CMD_CONTROL_DATA_STREAM = 0x11
# Response field descriptors.
REPLY_DEVICE_INFO = 0x81
REPLY_IMU_BASE_RATE = 0x83
REPLY_FILTER_BASE_RATE = 0x8A

FUNCTION_APPLY = 0x01  # the "use new settings" function selector of settings commands

MESSAGE_FORMAT_COMMAND = {SENSOR_SET: CMD_IMU_MESSAGE_FORMAT, FILTER_SET: CMD_FILTER_MESSAGE_FORMAT}
BASE_RATE_COMMAND = {SENSOR_SET: CMD_GET_IMU_BASE_RATE, FILTER_SET: CMD_GET_FILTER_BASE_RATE}
BASE_RATE_REPLY = {SENSOR_SET: REPLY_IMU_BASE_RATE, FILTER_SET: REPLY_FILTER_BASE_RATE}


class NackCode(enum.IntEnum):
    """The device's reply codes in an 0xF1 field (0 is the ACK)."""

    OK = 0x00
    UNKNOWN_COMMAND = 0x01
    INVALID_CHECKSUM = 0x02
    INVALID_PARAMETER = 0x03
    COMMAND_FAILED = 0x04
    COMMAND_TIMEOUT = 0x05


def describe_code(code: int) -> str:
    try:
        return NackCode(code).name.lower().replace("_", " ")
    except ValueError:
        return f"unknown code 0x{code:02X}"


@dataclass(frozen=True, slots=True)
class Command:
    """A command ready to send, and how to recognise its reply."""

    descriptor_set: int
    descriptor: int
    data: bytes = b""

    def to_bytes(self) -> bytes:
        return build_packet(self.descriptor_set, [(self.descriptor, self.data)])

    @property
    def name(self) -> str:
        return f"0x{self.descriptor_set:02X}/0x{self.descriptor:02X}"


@dataclass(frozen=True, slots=True)
class Reply:
    """A device's answer to one command: the ACK/NACK code and the response fields after it."""

    command: int
    code: int
    fields: tuple[RawField, ...]

    @property
    def ok(self) -> bool:
        return self.code == NackCode.OK


@dataclass(frozen=True, slots=True)
class DeviceInfo:
    """Response 0x81 to Get Device Information: firmware version and 16-character identity strings."""

    firmware_version: int
    model_name: str
    model_number: str
    serial_number: str
    lot_number: str
    options: str


_DEVICE_INFO = struct.Struct(">H16s16s16s16s16s")


def ping() -> Command:
    return Command(BASE_SET, CMD_PING)


def set_idle() -> Command:
    return Command(BASE_SET, CMD_SET_IDLE)


def get_device_info() -> Command:
    return Command(BASE_SET, CMD_GET_DEVICE_INFO)


def resume() -> Command:
    return Command(BASE_SET, CMD_RESUME)


def get_base_rate(descriptor_set: int) -> Command:
    return Command(THREE_DM_SET, _lookup(BASE_RATE_COMMAND, descriptor_set))


# Generation-5 units (3DM-GX5) select a stream by its legacy number, not by its data descriptor set.
STREAM_OF_DATA_SET = {0x80: 0x01, 0x81: 0x02, 0x82: 0x03}
DATA_SET_OF_STREAM = {stream: data_set for data_set, stream in STREAM_OF_DATA_SET.items()}


def control_data_stream(descriptor_set: int, enable: bool) -> Command:
    """Enable or disable the stream carrying ``descriptor_set`` (0x80 IMU, 0x81 GNSS, 0x82 filter)."""
    if descriptor_set not in STREAM_OF_DATA_SET:
        raise ProtocolError(f"no data stream carries descriptor set 0x{descriptor_set:02X}")
    stream = STREAM_OF_DATA_SET[descriptor_set]
    return Command(THREE_DM_SET, CMD_CONTROL_DATA_STREAM, bytes((FUNCTION_APPLY, stream, int(enable))))


def decimations(base_rate_hz: int, rates_hz: Mapping[int, float]) -> dict[int, int]:
    """Per-descriptor decimation = base rate / requested rate; a rate that does not divide is an error."""
    out: dict[int, int] = {}
    for descriptor, rate in rates_hz.items():
        if rate <= 0 or rate > base_rate_hz:
            raise ProtocolError(f"rate {rate} Hz for field 0x{descriptor:02X} is outside (0, {base_rate_hz}] Hz")
        decimation = round(base_rate_hz / rate)
        if abs(decimation * rate - base_rate_hz) > 1e-9 * base_rate_hz:
            raise ProtocolError(
                f"rate {rate} Hz for field 0x{descriptor:02X} does not divide the base rate {base_rate_hz} Hz"
            )
        out[descriptor] = decimation
    return out


def message_format(descriptor_set: int, decimation_by_field: Mapping[int, int]) -> Command:
    """Set which fields a data set streams and at what decimation (function 'apply')."""
    command = _lookup(MESSAGE_FORMAT_COMMAND, descriptor_set)
    entries = b"".join(struct.pack(">BH", d, n) for d, n in decimation_by_field.items())
    return Command(THREE_DM_SET, command, bytes((FUNCTION_APPLY, len(decimation_by_field))) + entries)


def parse_message_format(data: bytes) -> tuple[int, dict[int, int]]:
    """(function selector, {descriptor: decimation}) from a message-format command's data."""
    if len(data) < 2 or len(data) != 2 + 3 * data[1]:
        raise ProtocolError(f"message format data of {len(data)} bytes is malformed")
    entries = (struct.unpack_from(">BH", data, 2 + 3 * i) for i in range(data[1]))
    return data[0], dict(entries)


def reply_to(command: Command, packet: MipPacket) -> Reply | None:
    """The reply ``packet`` carries for ``command``, or None if it answers something else."""
    if packet.descriptor_set != command.descriptor_set:
        return None
    fields = packet.fields
    for index, raw in enumerate(fields):
        ack = decode_field(raw)
        if isinstance(ack, Ack) and ack.command == command.descriptor:
            return Reply(ack.command, ack.error_code, fields[index + 1 :])
    return None


def ack_reply(descriptor_set: int, command: int, code: int, extra: tuple[tuple[int, bytes], ...] = ()) -> bytes:
    """A reply packet as a device sends it (used by the emulator and tests)."""
    return build_packet(descriptor_set, [(0xF1, bytes((command, code))), *extra])


def decode_device_info(reply: Reply) -> DeviceInfo:
    data = _response(reply, REPLY_DEVICE_INFO, _DEVICE_INFO.size)
    version, *texts = _DEVICE_INFO.unpack(data)
    name, number, serial, lot, options = (t.decode("ascii", "replace").strip(" \x00") for t in texts)
    return DeviceInfo(version, name, number, serial, lot, options)


def encode_device_info(info: DeviceInfo) -> bytes:
    texts = (info.model_name, info.model_number, info.serial_number, info.lot_number, info.options)
    return _DEVICE_INFO.pack(info.firmware_version, *(t.encode("ascii")[:16].rjust(16) for t in texts))


def decode_base_rate(reply: Reply, descriptor_set: int) -> int:
    data = _response(reply, _lookup(BASE_RATE_REPLY, descriptor_set), 2)
    rate = int.from_bytes(data, "big")
    if rate == 0:
        raise ProtocolError(f"device reported a base rate of 0 Hz for set 0x{descriptor_set:02X}")
    return rate


def _response(reply: Reply, descriptor: int, size: int) -> bytes:
    for raw in reply.fields:
        if raw.descriptor == descriptor and len(raw.data) == size:
            return raw.data
    raise ProtocolError(f"reply to command 0x{reply.command:02X} lacks response field 0x{descriptor:02X}")


def _lookup(table: Mapping[int, int], descriptor_set: int) -> int:
    try:
        return table[descriptor_set]
    except KeyError:
        raise ProtocolError(f"descriptor set 0x{descriptor_set:02X} has no such 3DM command") from None
