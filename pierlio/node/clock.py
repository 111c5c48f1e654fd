"""Putting each device's clock on the host's: the drivers' path stamps on one time base.

A VLP-16 stamps packets in microseconds past its own hour, a 3DM-GX5 in nanoseconds since its power-up, a
ZED-F9P in UTC. The estimator needs them on one clock. Each device gets a ``ClockMapper``: host = device +
offset, with the offset the smallest (host arrival - device stamp) seen so far, the arrival least delayed by
the transport. The offset may creep up by ``drift_ppm`` between samples (so that a device clock running
slow relative to the host is followed) and snaps down whenever a faster arrival shows it was too large.
What remains is each device's minimum transport latency (about a millisecond on a UART or a local UDP
socket); a device synchronised to GNSS time (PPS) and an NTP-synchronised host would need no mapping at all.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ClockMapper:
    """Maps one device's stamps to host nanoseconds; monotonic in its output."""

    name: str
    drift_ppm: float = 100.0
    offset_ns: int | None = None
    _last_rx_ns: int = 0
    _last_out_ns: int | None = None
    resets: int = 0
    # A device stamp this far from the prediction means the device restarted or its clock jumped.
    jump_ns: int = 5_000_000_000

    def observe(self, device_ns: int, rx_host_ns: int) -> None:
        """One arrival: the device stamped ``device_ns``, the host received it at ``rx_host_ns``."""
        candidate = int(rx_host_ns) - int(device_ns)
        if self.offset_ns is None or abs(candidate - self.offset_ns) > self.jump_ns:
            if self.offset_ns is not None:
                self.resets += 1
                self._last_out_ns = None
            self.offset_ns = candidate
        else:
            allowance = int((rx_host_ns - self._last_rx_ns) * self.drift_ppm * 1e-6)
            self.offset_ns = min(self.offset_ns + max(allowance, 0), candidate)
        self._last_rx_ns = int(rx_host_ns)

    def to_host(self, device_ns: int) -> int:
        """Host time of a device stamp (call ``observe`` first); never earlier than the previous output."""
        if self.offset_ns is None:
            raise RuntimeError(f"clock of {self.name}: no arrival observed yet")
        out = int(device_ns) + self.offset_ns
        if self._last_out_ns is not None and out <= self._last_out_ns:
            out = self._last_out_ns + 1
        self._last_out_ns = out
        return out

    def map(self, device_ns: int, rx_host_ns: int) -> int:
        self.observe(device_ns, rx_host_ns)
        return self.to_host(device_ns)
