"""The drivers' own path, for a node that runs alone on the boat: VLP-16 over UDP, 3DM-GX5 and ZED-F9P over
serial ports, each read in a thread of its own that feeds the node's measurement queue.

A driver that cannot open its port, or loses it, is reported (health, diagnostics) and retried once a second:
a USB adapter that is re-plugged comes back without restarting the node. Every stamp is put on the host clock
through the device's ClockMapper (clock.py) before it leaves the thread.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from pierlio.core.errors import PierlioError
from pierlio.drivers.mip.device import MipDevice, MipStreamConfig, open_configured
from pierlio.drivers.mip.fields import decode_packet
from pierlio.drivers.mip.imu import to_imu_sample
from pierlio.drivers.serial_port import SerialPort
from pierlio.drivers.types import PointCloud
from pierlio.drivers.ubx.config import UbxReceiverConfig, configure_steps
from pierlio.drivers.ubx.configure import configure
from pierlio.drivers.ubx.fixes import UbxFixReader
from pierlio.drivers.vlp16.decode import resolve_top_of_hour, stack_payloads
from pierlio.drivers.vlp16.packet import PACKET_DTYPE
from pierlio.drivers.vlp16.udp import UdpReceiver
from pierlio.node.clock import ClockMapper
from pierlio.node.health import Health, InputStatus
from pierlio.node.inputs import Sink
from pierlio.node.params import DriverParams, NodeParams
from pierlio.recordings.sweeps import SweepDecoder

_RETRY_S = 1.0
_BATCH_S = 0.02  # UDP datagrams are decoded in batches of this span (a sweep is 100 ms)
_READ_S = 0.1
# MIP fields the node asks for: scaled accelerometer, scaled gyroscope, the reference time.
_MIP_FIELDS = (0x04, 0x05, 0xD5)


def shift_cloud(cloud: PointCloud, offset_ns: int) -> PointCloud:
    return dataclasses.replace(cloud, stamp_ns=cloud.stamp_ns + offset_ns, time_ns=cloud.time_ns + offset_ns)


class DriverThread:
    """One driver loop in a daemon thread: ``session`` runs until the stop event or a failure."""

    def __init__(self, name: str, status: InputStatus, session: Callable[[threading.Event], None]) -> None:
        self.name, self.status = name, status
        self._session = session
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"driver-{name}", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._session(self._stop)
            except PierlioError as err:
                self.status.error(f"{type(err).__name__}: {err}")
            except Exception as err:  # a driver bug must not kill the node silently: report and retry
                self.status.error(f"unexpected {type(err).__name__}: {err}")
            self._stop.wait(_RETRY_S)


class DriverInputs:
    """Starts the drivers ``params.drivers`` names (an empty device path leaves that sensor out)."""

    def __init__(self, params: NodeParams, sink: Sink, health: Health, clock_ns: Callable[[], int]) -> None:
        self._p: DriverParams = params.drivers
        self._sink = sink
        self._clock_ns = clock_ns
        t = params.timeouts
        self.lidar = health.add("lidar", t.lidar_s, required=True)
        self.imu = health.add("imu", t.imu_s, required=True)
        self.gnss = health.add("gnss", t.gnss_s, required=False)
        self.clocks = {name: ClockMapper(name) for name in ("lidar", "imu", "gnss")}
        self.threads = [DriverThread("lidar", self.lidar, self._lidar_session)]
        if self._p.imu_device:
            self.threads.append(DriverThread("imu", self.imu, self._imu_session))
        if self._p.gnss_device:
            self.threads.append(DriverThread("gnss", self.gnss, self._gnss_session))
        self.udp_port: int | None = None  # the port actually bound (when 0 asked for any)
        self._bound = threading.Event()

    def start(self) -> None:
        for thread in self.threads:
            thread.start()

    def stop(self) -> None:
        for thread in self.threads:
            thread.stop()

    def wait_bound(self, timeout_s: float) -> bool:
        return self._bound.wait(timeout_s)

    # -- VLP-16 ------------------------------------------------------------------------------------------

    def _lidar_session(self, stop: threading.Event) -> None:
        decoder = SweepDecoder()
        with UdpReceiver(self._p.vlp16_host, self._p.vlp16_port) as receiver:
            self.udp_port = receiver.port
            self._bound.set()
            while not stop.is_set():
                datagrams = list(receiver.receive(timeout_s=_BATCH_S))
                if datagrams:
                    self._lidar_batch(decoder, [d.payload for d in datagrams], [d.stamp_ns for d in datagrams])

    def _lidar_batch(self, decoder: SweepDecoder, payloads: list[bytes], rx_ns: list[int]) -> None:
        sizes_ok = np.array([len(p) for p in payloads]) == PACKET_DTYPE.itemsize
        raw, skipped = stack_payloads(payloads)
        if skipped:
            self.lidar.bad(f"{sum(skipped.values())} datagrams of the wrong size")
        if raw.shape[0] == 0:
            return
        rx = np.asarray(rx_ns, dtype=np.int64)[sizes_ok]
        before = sum(decoder.skipped.values())
        try:
            clouds = decoder.push(raw, rx)
        except PierlioError as err:  # e.g. another Velodyne model on the port
            self.lidar.error(str(err))
            return
        if sum(decoder.skipped.values()) > before:
            self.lidar.bad(f"packets skipped: {dict(decoder.skipped)}")
        self.lidar.extra["packets"] = decoder.packets
        toh = np.ascontiguousarray(raw).view(PACKET_DTYPE)[:, 0]["toh_us"]
        device = resolve_top_of_hour(toh, rx)
        i = int(np.argmin(rx - device))
        clock = self.clocks["lidar"]
        clock.observe(int(device[i]), int(rx[i]))
        for cloud in clouds:
            assert clock.offset_ns is not None
            self.lidar.seen()
            self._sink("scan", shift_cloud(cloud, clock.offset_ns))

    # -- 3DM-GX5 over MIP --------------------------------------------------------------------------------

    def _imu_session(self, stop: threading.Event) -> None:
        port = SerialPort(self._p.imu_device, self._p.imu_baud)
        try:
            if self._p.imu_configure:
                rates = dict.fromkeys(_MIP_FIELDS, self._p.imu_rate_hz)
                device, _ = open_configured(port, MipStreamConfig(imu_rates_hz=rates))
            else:
                device = MipDevice(port)
            while not stop.is_set():
                packets = device.read_packets(_READ_S)
                self._imu_packets(packets, self._clock_ns())
                stats = device.parser_stats
                self.imu.extra.update(
                    packets=stats.packets, checksum_errors=stats.checksum_errors, stray_bytes=stats.stray_bytes
                )
        finally:
            port.close()

    def _imu_packets(self, packets: list[Any], rx_ns: int) -> None:
        clock = self.clocks["imu"]
        for packet in packets:
            sample = to_imu_sample(decode_packet(packet), fallback_stamp_ns=None)
            if sample is None:
                self.imu.bad("a MIP packet without accelerometer, gyroscope and time")
                continue
            stamp = clock.map(sample.stamp_ns, rx_ns)
            self.imu.seen()
            self._sink("imu", dataclasses.replace(sample, stamp_ns=stamp))

    # -- ZED-F9P over UBX --------------------------------------------------------------------------------

    def _gnss_session(self, stop: threading.Event) -> None:
        port = SerialPort(self._p.gnss_device, self._p.gnss_baud)
        try:
            if self._p.gnss_configure:
                configure(port, configure_steps(UbxReceiverConfig(meas_rate_hz=self._p.gnss_rate_hz)))
            reader = UbxFixReader()
            clock = self.clocks["gnss"]
            while not stop.is_set():
                chunk = port.read(_READ_S)
                if not chunk:
                    continue
                rx = self._clock_ns()
                for ubx in reader.feed(chunk, rx):
                    stamp = clock.map(ubx.fix.stamp_ns, rx)
                    self.gnss.seen()
                    self._sink("gnss", dataclasses.replace(ubx.fix, stamp_ns=stamp))
                stats = reader.stats
                self.gnss.extra.update(messages=stats.ubx_messages, checksum_errors=stats.checksum_errors,
                                       parse_errors=stats.parse_errors, stray_bytes=stats.stray_bytes)  # fmt: skip
        finally:
            port.close()
