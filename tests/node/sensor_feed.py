"""Feeding a bag's sensors to the node the way the hardware would: VLP-16 datagrams over UDP to 127.0.0.1,
the IMU as 3DM-GX5 MIP packets and GNSS as ZED-F9P UBX epochs over pseudo-terminals, each at its
recorded stamp (the stamps become the devices' own clocks; the node must map them to its host clock)."""

from __future__ import annotations

import heapq
import math
import os
import socket
import threading
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pierlio.drivers.mip.fields import SENSOR_SET, ReferenceTime, ScaledAccel, ScaledGyro, encode_field_data
from pierlio.drivers.mip.imu import STANDARD_GRAVITY_M_S2
from pierlio.drivers.mip.packet import build_packet
from pierlio.drivers.types import FixQuality, GnssFix, ImuSample
from pierlio.drivers.ubx.synth import SolutionTruth, epoch_burst
from pierlio.recordings.convert import datagrams_from_msg, horizontal_sigma_m
from pierlio.recordings.source import open_recording

UBX_RATES = {"NAV-PVT": 1, "NAV-HPPOSLLH": 1, "NAV-COV": 1, "NAV-EOE": 1}


def mip_bytes(sample: ImuSample) -> bytes:
    """One MIP sensor packet: scaled accel (g) and gyro in the device's FRD frame, and its reference time."""
    ax, ay, az = (v / STANDARD_GRAVITY_M_S2 for v in sample.linear_acceleration_m_s2)
    gx, gy, gz = sample.angular_velocity_rad_s
    fields = [
        encode_field_data(ScaledAccel((ax, -ay, -az))),
        encode_field_data(ScaledGyro((gx, -gy, -gz))),
        encode_field_data(ReferenceTime(sample.stamp_ns)),
    ]
    return build_packet(SENSOR_SET, fields)


def ubx_bytes(fix: GnssFix) -> bytes:
    """The UBX epoch a ZED-F9P would send for ``fix`` (its stamp as the solution's UTC)."""
    carr = {FixQuality.RTK_FIXED: 2, FixQuality.RTK_FLOAT: 1}.get(fix.quality, 0)
    c = fix.cov_enu_m2
    sigma = horizontal_sigma_m(fix) or 1.0
    truth = SolutionTruth(
        utc_ns=fix.stamp_ns, lat_e9=round(fix.lat_deg * 1e9), lon_e9=round(fix.lon_deg * 1e9),
        height_e4=round(fix.height_m * 1e4), fix_type=3, carr_soln=carr,
        diff_soln=fix.quality >= FixQuality.DGNSS, gnss_fix_ok=fix.quality != FixQuality.NO_FIX,
        h_acc_mm=max(1, round(sigma * 1000)), v_acc_mm=max(1, round(math.sqrt(max(c[2][2], 1e-6)) * 1000)),
        cov_ned_m2=(c[1][1], c[0][1], -c[1][2], c[0][0], -c[0][2], c[2][2]),
    )  # fmt: skip
    return epoch_burst(truth, UBX_RATES)


@dataclass(order=True)
class _Event:
    stamp_ns: int
    kind: str = field(compare=False)
    payload: bytes = field(compare=False)


def schedule(bag: Path, seconds: float | None = None) -> list[_Event]:
    """Every datagram, IMU packet and GNSS epoch of the bag in stamp order (the first ``seconds`` only)."""
    events: list[_Event] = []
    with open_recording(bag) as recording:
        for raw in recording.messages(["/velodyne_packets"]):
            for datagram in datagrams_from_msg(recording.decode(raw)):
                events.append(_Event(datagram.stamp_ns, "udp", datagram.payload))
        for item in recording.measurements(["imu", "gnss"]):
            if isinstance(item.record, ImuSample):
                events.append(_Event(item.record.stamp_ns, "imu", mip_bytes(item.record)))
            elif isinstance(item.record, GnssFix) and np.isfinite(item.record.lat_deg):
                events.append(_Event(item.record.stamp_ns, "gnss", ubx_bytes(item.record)))
    heapq.heapify(events)
    ordered = [heapq.heappop(events) for _ in range(len(events))]
    if seconds is None:
        return ordered
    return [e for e in ordered if e.stamp_ns < ordered[0].stamp_ns + round(seconds * 1e9)]


class Pty:
    """A pseudo-terminal in raw mode: the test writes the master, the node opens ``path``."""

    def __init__(self) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)

    def close(self) -> None:
        for fd in (self.master, self._slave):
            os.close(fd)


class SensorFeeder:
    """Sends the schedule in real time from a thread; ``host_minus_stamp_ns`` maps stamps to host time."""

    def __init__(self, events: list[_Event], udp_port: int, imu: Pty, gnss: Pty) -> None:
        self.events, self.udp_port, self.imu, self.gnss = events, udp_port, imu, gnss
        self.sent = {"udp": 0, "imu": 0, "gnss": 0}
        self.host_minus_stamp_ns = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def join(self, timeout_s: float) -> None:
        self._thread.join(timeout_s)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)

    def stop_imu_after(self, seconds: float) -> None:
        """Fault injection: the IMU goes silent ``seconds`` into the feed."""
        cut = self.events[0].stamp_ns + round(seconds * 1e9)
        self.events = [e for e in self.events if e.kind != "imu" or e.stamp_ns < cut]

    def _run(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0 = self.events[0].stamp_ns
        start = time.monotonic()
        self.host_minus_stamp_ns = time.time_ns() - t0
        try:
            for event in self.events:
                delay = start + (event.stamp_ns - t0) / 1e9 - time.monotonic()
                if delay > 0 and self._stop.wait(delay):
                    return
                if event.kind == "udp":
                    sock.sendto(event.payload, ("127.0.0.1", self.udp_port))
                else:
                    os.write((self.imu if event.kind == "imu" else self.gnss).master, event.payload)
                self.sent[event.kind] += 1
        finally:
            sock.close()


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])
