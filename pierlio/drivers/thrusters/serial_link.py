"""The byte transport under the thruster link: a serial port through pyserial (USB-serial to the M5Stack).

Kept apart from the protocol so that the link can run over anything that moves bytes (a pty in tests).
"""

from __future__ import annotations

from typing import Protocol

import serial

from pierlio.core.errors import TransportError

DEFAULT_BAUD = 115_200


class ByteTransport(Protocol):
    """A bidirectional byte pipe; ``read`` returns what arrived within its own short timeout (maybe b"")."""

    def write(self, data: bytes) -> None: ...

    def read(self) -> bytes: ...

    def close(self) -> None: ...


class SerialTransport:
    """pyserial port opened raw, 8N1, no flow control; every failure becomes a TransportError."""

    def __init__(self, port: str, baudrate: int = DEFAULT_BAUD, read_timeout_s: float = 0.01) -> None:
        self.port = port
        try:
            self._serial = serial.Serial(
                port,
                baudrate=baudrate,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                timeout=read_timeout_s,
                write_timeout=1.0,
                xonxoff=False,
                rtscts=False,
            )
        except (serial.SerialException, OSError, ValueError) as err:
            raise TransportError(f"{port}: cannot open serial port: {err}") from err

    def write(self, data: bytes) -> None:
        try:
            self._serial.write(data)
        except (serial.SerialException, OSError) as err:
            raise TransportError(f"{self.port}: write failed: {err}") from err

    def read(self) -> bytes:
        try:
            # Block for one byte (up to the timeout), then take whatever else is already buffered.
            first = self._serial.read(1)
            waiting = self._serial.in_waiting if first else 0
            return bytes(first + (self._serial.read(waiting) if waiting else b""))
        except (serial.SerialException, OSError) as err:
            raise TransportError(f"{self.port}: read failed: {err}") from err

    def close(self) -> None:
        try:
            self._serial.close()
        except (serial.SerialException, OSError) as err:
            raise TransportError(f"{self.port}: close failed: {err}") from err
