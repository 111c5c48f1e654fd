"""Receiving VLP-16 packets live over UDP, bounded by a packet count and/or a time budget.

The socket gets a large receive buffer: the sensor sends ~754 packets/s in dual mode in bursts, and a
Python consumer that pauses (garbage collection, a slow batch) must not lose them to a small kernel queue.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

from pierlio.core.errors import TransportError
from pierlio.drivers.vlp16.packet import DATA_PORT, Datagram

DEFAULT_RCVBUF = 16 * 1024 * 1024
_MAX_DATAGRAM = 2048


@dataclass
class UdpReceiver:
    """A bound UDP socket; ``source`` keeps only datagrams from that IP (others are counted)."""

    host: str = "127.0.0.1"
    port: int = DATA_PORT
    source: str | None = None
    rcvbuf_bytes: int = DEFAULT_RCVBUF
    filtered: int = 0
    _sock: socket.socket | None = field(default=None, repr=False)

    def __enter__(self) -> UdpReceiver:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.rcvbuf_bytes)
            sock.bind((self.host, self.port))
        except OSError as err:
            sock.close()
            raise TransportError(f"cannot listen on udp://{self.host}:{self.port}: {err.strerror or err}") from err
        self._sock = sock
        self.port = sock.getsockname()[1]  # the real port when 0 asked for any free one
        return self

    def __exit__(self, *exc: object) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    @property
    def rcvbuf_granted(self) -> int:
        """What the kernel actually gave (Linux doubles the request, capped by net.core.rmem_max)."""
        if self._sock is None:
            return 0
        return int(self._sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))

    def receive(self, max_packets: int | None = None, timeout_s: float | None = None) -> Iterator[Datagram]:
        """Yield datagrams until ``max_packets`` have arrived or ``timeout_s`` has passed (either bound
        may be None; with neither, run until the caller stops iterating)."""
        if self._sock is None:
            raise TransportError("receiver is not open (use it as a context manager)")
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        count = 0
        while max_packets is None or count < max_packets:
            wait = None if deadline is None else deadline - time.monotonic()
            if wait is not None and wait <= 0:
                return
            self._sock.settimeout(wait)
            try:
                payload, (address, _) = self._sock.recvfrom(_MAX_DATAGRAM)
            except TimeoutError:
                return
            except OSError as err:
                raise TransportError(f"udp://{self.host}:{self.port}: {err.strerror or err}") from err
            if self.source is not None and address != self.source:
                self.filtered += 1
                continue
            count += 1
            yield Datagram(time.time_ns(), payload, self.port)
