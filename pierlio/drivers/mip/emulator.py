"""A 3DM-GX5 stand-in that speaks MIP on a file descriptor (the master side of a pseudo-terminal).

It answers the configure commands the driver sends, then streams the requested fields at base rate /
decimation, describing a boat rolling and pitching in waves (see ``motion.py``). Faults can be injected:
drop the next reply to a command (to exercise timeouts and retries) or answer it with a given NACK.
"""

from __future__ import annotations

import errno
import math
import os
import select
import threading
import time
from dataclasses import dataclass, field

from pierlio.core.errors import ProtocolError
from pierlio.drivers.mip import commands as cmd
from pierlio.drivers.mip.fields import FILTER_SET, SENSOR_SET
from pierlio.drivers.mip.motion import WaveMotion, fields_at
from pierlio.drivers.mip.packet import MipPacket, build_packet
from pierlio.drivers.mip.parser import MipParser

BASE_RATES_HZ = {SENSOR_SET: 1000, FILTER_SET: 500}
SUPPORTED_FIELDS = {
    SENSOR_SET: frozenset({0x04, 0x05, 0x06, 0x07, 0x08, 0x0A, 0x0C, 0xD5, 0xD6}),
    FILTER_SET: frozenset({0x03, 0x05, 0x10, 0xD5, 0xD6}),
}
DEVICE_INFO = cmd.DeviceInfo(1234, "3DM-GX5-AHRS", "6251-4220", "EMU-0001", "LOT-42", "8g,300dps")
_MAX_TICKS_PER_LOOP = 50  # when the host falls behind, catch up in bounded steps


@dataclass
class _SetState:
    decimations: dict[int, int] = field(default_factory=dict)
    enabled: bool = False
    next_tick: int = 0


class MipEmulator:
    """Runs in a daemon thread on ``fd``; ``start``/``stop`` it, or use it as a context manager."""

    def __init__(self, fd: int, motion: WaveMotion | None = None) -> None:
        self._fd = fd
        os.set_blocking(fd, False)  # a full pty buffer drops bytes like an overrun UART, never blocks us
        self._motion = motion or WaveMotion()
        self._parser = MipParser()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mip-emulator", daemon=True)
        self._sets = {s: _SetState() for s in BASE_RATES_HZ}
        self._idle = False
        self._t0 = time.monotonic()
        self._drop: dict[tuple[int, int], int] = {}
        self._nack: dict[tuple[int, int], cmd.NackCode] = {}
        self.commands_seen: list[tuple[int, int]] = []
        self.replies_dropped = 0
        self.bytes_overrun = 0

    # -- fault injection (call from the test thread) --
    def drop_next_replies(self, descriptor_set: int, command: int, count: int = 1) -> None:
        with self._lock:
            self._drop[(descriptor_set, command)] = count

    def nack(self, descriptor_set: int, command: int, code: cmd.NackCode) -> None:
        with self._lock:
            self._nack[(descriptor_set, command)] = code

    # -- lifecycle --
    def start(self) -> MipEmulator:
        self._t0 = time.monotonic()
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def __enter__(self) -> MipEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._fd], [], [], 0.001)
            if ready:
                try:
                    chunk = os.read(self._fd, 4096)
                except OSError:
                    chunk = b""  # slave side closed or not yet opened: nothing to answer
                for packet in self._parser.feed(chunk):
                    self._handle(packet)
            self._stream()

    # -- commands --
    def _handle(self, packet: MipPacket) -> None:
        for raw in packet.fields:
            key = (packet.descriptor_set, raw.descriptor)
            with self._lock:
                self.commands_seen.append(key)
                forced = self._nack.pop(key, None)
                dropping = self._drop.get(key, 0) > 0
                if dropping:
                    self._drop[key] -= 1
            code, extra = (forced, ()) if forced is not None else self._answer(*key, raw.data)
            if dropping:
                self.replies_dropped += 1
                continue
            self._send(cmd.ack_reply(packet.descriptor_set, raw.descriptor, code, extra))

    def _answer(self, descriptor_set: int, command: int, data: bytes) -> tuple[int, tuple[tuple[int, bytes], ...]]:
        ok = cmd.NackCode.OK
        if descriptor_set == cmd.BASE_SET:
            if command == cmd.CMD_PING:
                return ok, ()
            if command in (cmd.CMD_SET_IDLE, cmd.CMD_RESUME):
                self._idle = command == cmd.CMD_SET_IDLE
                return ok, ()
            if command == cmd.CMD_GET_DEVICE_INFO:
                return ok, ((cmd.REPLY_DEVICE_INFO, cmd.encode_device_info(DEVICE_INFO)),)
        if descriptor_set == cmd.THREE_DM_SET:
            for data_set, rate_command in cmd.BASE_RATE_COMMAND.items():
                if command == rate_command:
                    rate = BASE_RATES_HZ[data_set].to_bytes(2, "big")
                    return ok, ((cmd.BASE_RATE_REPLY[data_set], rate),)
            for data_set, format_command in cmd.MESSAGE_FORMAT_COMMAND.items():
                if command == format_command:
                    return self._set_format(data_set, data), ()
            if command == cmd.CMD_CONTROL_DATA_STREAM:
                return self._control_stream(data), ()
        return cmd.NackCode.UNKNOWN_COMMAND, ()

    def _set_format(self, data_set: int, data: bytes) -> int:
        try:
            function, decimations = cmd.parse_message_format(data)
        except ProtocolError:
            return cmd.NackCode.INVALID_PARAMETER
        unknown = set(decimations) - SUPPORTED_FIELDS[data_set]
        if function != cmd.FUNCTION_APPLY or unknown or 0 in decimations.values():
            return cmd.NackCode.INVALID_PARAMETER
        state = self._sets[data_set]
        state.decimations = decimations
        state.next_tick = self._tick_now(data_set)
        return cmd.NackCode.OK

    def _control_stream(self, data: bytes) -> int:
        if len(data) != 3 or data[0] != cmd.FUNCTION_APPLY:
            return cmd.NackCode.INVALID_PARAMETER
        data_set = cmd.DATA_SET_OF_STREAM.get(data[1], -1)
        if data_set not in self._sets:
            return cmd.NackCode.INVALID_PARAMETER
        self._sets[data_set].enabled = bool(data[2])
        return cmd.NackCode.OK

    # -- streaming --
    def _tick_now(self, data_set: int) -> int:
        return int((time.monotonic() - self._t0) * BASE_RATES_HZ[data_set])

    def _stream(self) -> None:
        if self._idle:
            return
        for data_set, state in self._sets.items():
            if not (state.enabled and state.decimations):
                continue
            now_tick = self._tick_now(data_set)
            # Every due tick is a multiple of the decimations' gcd; start on one so fields land on schedule.
            step = math.gcd(*state.decimations.values())
            earliest = max(state.next_tick, now_tick - _MAX_TICKS_PER_LOOP * step)
            state.next_tick = -(-earliest // step) * step
            while state.next_tick <= now_tick:
                self._emit(data_set, state, state.next_tick)
                state.next_tick += step

    def _emit(self, data_set: int, state: _SetState, tick: int) -> None:
        due = [d for d, n in state.decimations.items() if tick % n == 0]
        if not due:
            return
        base = BASE_RATES_HZ[data_set]
        stamp_ns = tick * 1_000_000_000 // base
        dt_ns = min(state.decimations.values()) * 1_000_000_000 // base
        values = fields_at(self._motion, data_set, stamp_ns, dt_ns, due)
        self._send(build_packet(data_set, values))

    def _send(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                view = view[os.write(self._fd, view) :]
            except OSError as err:
                if err.errno not in (errno.EIO, errno.EAGAIN):
                    raise
                self.bytes_overrun += len(view)  # the host stopped reading: the rest is lost, as on a UART
                return
