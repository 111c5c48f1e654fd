"""The one serial transport every device driver runs over: a pyserial port, 8N1, no flow control.

Protocols (MIP, UBX, the thruster link) are written against ``ByteLink``, so the same configure sequences
and readers run over a real port, a pseudo-terminal in the tests, or anything else that moves bytes.
"""

from __future__ import annotations

from types import TracebackType
from typing import Protocol

import serial

from pierlio.core.errors import TransportError


class ByteLink(Protocol):
    """A bidirectional byte pipe."""

    def write(self, data: bytes) -> None: ...

    def read(self, timeout_s: float) -> bytes:
        """What arrives within ``timeout_s``: returns as soon as anything does, b"" if nothing (0 polls)."""
        ...

    def close(self) -> None: ...


class SerialPort:
    """A pyserial port; every failure surfaces as a TransportError naming the port."""

    def __init__(self, port: str, baudrate: int, write_timeout_s: float = 2.0, max_read: int = 65_536) -> None:
        self.port = port
        self._max_read = max_read
        try:
            self._serial = serial.Serial(
                port,
                baudrate=baudrate,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                timeout=0.0,
                write_timeout=write_timeout_s,
                xonxoff=False,
                rtscts=False,
            )
        except (serial.SerialException, OSError, ValueError) as err:
            raise TransportError(f"{port}: cannot open serial port: {err}") from err

    def write(self, data: bytes) -> None:
        try:
            self._serial.write(data)
            self._serial.flush()
        except (serial.SerialException, OSError) as err:
            raise TransportError(f"{self.port}: write failed: {err}") from err

    def read(self, timeout_s: float) -> bytes:
        try:
            # Block for the first byte only, then take whatever else is already waiting.
            self._serial.timeout = max(timeout_s, 0.0)
            first = bytes(self._serial.read(1))
            if not first:
                return b""
            waiting = min(int(self._serial.in_waiting), self._max_read - 1)
            return first + (bytes(self._serial.read(waiting)) if waiting > 0 else b"")
        except (serial.SerialException, OSError) as err:
            raise TransportError(f"{self.port}: read failed: {err}") from err

    def close(self) -> None:
        try:
            self._serial.close()
        except (serial.SerialException, OSError) as err:
            raise TransportError(f"{self.port}: close failed: {err}") from err

    def __enter__(self) -> SerialPort:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
