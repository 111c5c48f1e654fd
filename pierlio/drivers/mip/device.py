"""Configuring a 3DM-GX5 over any transport, then reading its stream.

Each command waits for its ACK/NACK with a timeout and is re-sent a bounded number of times if no reply
comes (a reply can be lost on a noisy line; a NACK is an answer and is never retried). Data packets that
arrive while a command waits are kept for the reader, not thrown away.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

from pydantic import Field

from pierlio.core.errors import DriverError, ProtocolError
from pierlio.core.model import StrictModel
from pierlio.drivers.mip import commands as cmd
from pierlio.drivers.mip.fields import FILTER_SET, FIRST_DATA_SET, SENSOR_SET
from pierlio.drivers.mip.packet import MipPacket
from pierlio.drivers.mip.parser import MipParser, ParserStats
from pierlio.drivers.serial_port import ByteLink


class MipStreamConfig(StrictModel):
    """What to stream: {field descriptor: rate in Hz} per data set, and how patient to be with replies."""

    imu_rates_hz: dict[int, float] = Field(default_factory=lambda: {0x04: 100.0, 0x05: 100.0, 0xD5: 100.0})
    filter_rates_hz: dict[int, float] = Field(default_factory=dict)
    reply_timeout_s: float = Field(default=0.5, gt=0.0)
    retries: int = Field(default=2, ge=0, le=10)


@dataclass(frozen=True, slots=True)
class StreamSetup:
    """What the device was told: its identity, base rates and the decimations chosen per set."""

    device: cmd.DeviceInfo
    base_rates_hz: dict[int, int]
    decimations: dict[int, dict[int, int]]


class MipDevice:
    """A MIP device on a transport; owns a parser so no byte is read twice or lost between calls."""

    def __init__(self, transport: ByteLink, reply_timeout_s: float = 0.5, retries: int = 2) -> None:
        self._transport = transport
        self._timeout_s = reply_timeout_s
        self._retries = retries
        self._parser = MipParser()
        self._backlog: deque[MipPacket] = deque()
        self.attempts_sent = 0  # every command packet written, retries included

    @property
    def parser_stats(self) -> ParserStats:
        return self._parser.stats

    def execute(self, command: cmd.Command) -> cmd.Reply:
        """Send ``command`` and wait for its reply; ProtocolError on a NACK, DriverError on silence."""
        for _ in range(self._retries + 1):
            self._transport.write(command.to_bytes())
            self.attempts_sent += 1
            reply = self._await_reply(command)
            if reply is None:
                continue
            if not reply.ok:
                raise ProtocolError(
                    f"device refused command {command.name}: NACK {reply.code} ({cmd.describe_code(reply.code)})"
                )
            return reply
        raise DriverError(
            f"no reply to command {command.name} after {self._retries + 1} attempts of {self._timeout_s} s"
        )

    def _await_reply(self, command: cmd.Command) -> cmd.Reply | None:
        deadline = time.monotonic() + self._timeout_s
        reply: cmd.Reply | None = None
        while reply is None and (remaining := deadline - time.monotonic()) > 0:
            # Look at every packet of the chunk: data that came in behind the reply must not be lost.
            for packet in self._parser.feed(self._transport.read(remaining)):
                answer = cmd.reply_to(command, packet) if reply is None else None
                if answer is not None:
                    reply = answer
                elif packet.descriptor_set >= FIRST_DATA_SET:
                    self._backlog.append(packet)
        return reply

    def ping(self) -> None:
        self.execute(cmd.ping())

    def set_idle(self) -> None:
        self.execute(cmd.set_idle())
        self._backlog.clear()  # whatever streamed before idling belongs to the old configuration

    def resume(self) -> None:
        self.execute(cmd.resume())

    def device_info(self) -> cmd.DeviceInfo:
        return cmd.decode_device_info(self.execute(cmd.get_device_info()))

    def base_rate_hz(self, descriptor_set: int) -> int:
        return cmd.decode_base_rate(self.execute(cmd.get_base_rate(descriptor_set)), descriptor_set)

    def set_message_format(self, descriptor_set: int, rates_hz: dict[int, float]) -> dict[int, int]:
        """Ask for ``rates_hz`` in ``descriptor_set``; returns the decimations sent."""
        chosen = cmd.decimations(self.base_rate_hz(descriptor_set), rates_hz)
        self.execute(cmd.message_format(descriptor_set, chosen))
        return chosen

    def enable_stream(self, descriptor_set: int, enable: bool) -> None:
        self.execute(cmd.control_data_stream(descriptor_set, enable))

    def configure(self, config: MipStreamConfig) -> StreamSetup:
        """Idle the unit, identify it, set each data set's format and streaming, then resume."""
        self.set_idle()
        self.ping()
        info = self.device_info()
        base_rates: dict[int, int] = {}
        chosen: dict[int, dict[int, int]] = {}
        for descriptor_set, rates in (
            (SENSOR_SET, config.imu_rates_hz),
            (FILTER_SET, config.filter_rates_hz),
        ):
            if not rates:
                continue
            base_rates[descriptor_set] = self.base_rate_hz(descriptor_set)
            chosen[descriptor_set] = cmd.decimations(base_rates[descriptor_set], rates)
            self.execute(cmd.message_format(descriptor_set, chosen[descriptor_set]))
            self.enable_stream(descriptor_set, True)
        self.resume()
        return StreamSetup(info, base_rates, chosen)

    def read_packets(self, timeout_s: float) -> list[MipPacket]:
        """Data packets received so far, waiting up to ``timeout_s`` for at least one."""
        if not self._backlog:
            deadline = time.monotonic() + timeout_s
            while not self._backlog and (remaining := deadline - time.monotonic()) > 0:
                for packet in self._parser.feed(self._transport.read(remaining)):
                    if packet.descriptor_set >= FIRST_DATA_SET:
                        self._backlog.append(packet)
        out = list(self._backlog)
        self._backlog.clear()
        return out


def open_configured(transport: ByteLink, config: MipStreamConfig) -> tuple[MipDevice, StreamSetup]:
    """A device on ``transport`` configured per ``config``."""
    device = MipDevice(transport, config.reply_timeout_s, config.retries)
    return device, device.configure(config)
