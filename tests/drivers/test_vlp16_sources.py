"""Packet sources (pcap, bag, live UDP), sweep assembly and the `pierlio decode vlp16` command."""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from pierlio.core.errors import RecordingError
from pierlio.drivers.vlp16 import Datagram, ReturnMode, decode_datagrams, encode_packets, open_source
from pierlio.drivers.vlp16.pcap import read_pcap, write_pcap
from pierlio.drivers.vlp16.position import PpsStatus, encode_position
from pierlio.drivers.vlp16.udp import UdpReceiver

RMC = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A"
T0_NS = 1_700_000_000_000_000_000


def _sweeps(n_packets: int, start_cdeg: int = 0, mode: ReturnMode = ReturnMode.STRONGEST) -> list[Datagram]:
    """A sensor spinning at 10 Hz (0.2 deg per sequence), each laser seeing a wall 5 m away."""
    sequences = np.arange(n_packets * 12).reshape(n_packets, 12) * 2
    if mode == ReturnMode.DUAL:
        sequences = np.arange(n_packets * 6).reshape(n_packets, 6).repeat(2, axis=1) * 2
    azimuth = np.radians(((start_cdeg + sequences * 20) % 36000) / 100.0)
    per_packet_us = 1327 if mode != ReturnMode.DUAL else 664
    toh = (np.arange(n_packets) * per_packet_us + 100_000_000) % 3_600_000_000
    raw = encode_packets(np.full((n_packets, 12, 32), 5.0), np.full((n_packets, 12, 32), 7), azimuth, mode, toh)
    return [Datagram(T0_NS + int(t) * 1000, row.tobytes()) for t, row in zip(toh, raw, strict=True)]


@pytest.mark.parametrize(("big_endian", "nanosecond"), [(False, False), (True, False), (False, True), (True, True)])
def test_pcap_round_trip(tmp_path: Path, big_endian: bool, nanosecond: bool) -> None:
    datagrams = [*_sweeps(5), Datagram(T0_NS + 123_456_789, encode_position(5, PpsStatus.LOCKED, RMC), 8308)]
    path = tmp_path / "capture.pcap"
    write_pcap(path, datagrams, big_endian=big_endian, nanosecond=nanosecond)
    back = list(read_pcap(path))
    assert [dg.payload for dg in back] == [dg.payload for dg in datagrams]
    tick = 1 if nanosecond else 1000
    assert [dg.stamp_ns for dg in back] == [dg.stamp_ns // tick * tick for dg in datagrams]
    assert back[-1].port == 8308 and back[0].port == 2368


def test_pcap_truncated_tail_keeps_what_came_before(tmp_path: Path) -> None:
    path = tmp_path / "cut.pcap"
    write_pcap(path, _sweeps(3))
    path.write_bytes(path.read_bytes()[:-100])
    skipped: Counter[str] = Counter()
    assert len(list(read_pcap(path, skipped))) == 2 and skipped == {"truncated pcap record": 1}
    (tmp_path / "junk.pcap").write_bytes(b"not a capture at all" * 4)
    with pytest.raises(RecordingError, match="not a classic pcap"):
        list(read_pcap(tmp_path / "junk.pcap"))


@pytest.mark.parametrize("cut_deg", [0.0, 90.0, 359.0])
def test_scans_cut_at_the_cut_angle(cut_deg: float) -> None:
    result = decode_datagrams(_sweeps(760, start_cdeg=1234), cut_angle_deg=cut_deg)  # ~5 turns
    complete = [scan for scan in result.scans if scan.complete]
    assert len(complete) >= 4 and not result.scans[0].complete and not result.scans[-1].complete
    assert sum(len(s.cloud) for s in result.scans) == result.packets * 384
    for scan in complete:
        azimuth = np.degrees(np.arctan2(-scan.cloud.xyz_m[:, 1], scan.cloud.xyz_m[:, 0]))
        phase = (azimuth - cut_deg) % 360
        first = np.argmin(scan.cloud.time_ns)
        assert phase[first] < 0.5 and phase.max() > 359.5  # one whole turn, starting at the cut
        assert len(scan.cloud) == pytest.approx(1800 * 16, rel=0.01)


def test_dual_mode_sweeps_keep_each_point_once() -> None:
    result = decode_datagrams(_sweeps(760, mode=ReturnMode.DUAL), cut_angle_deg=45.0)
    assert sum(len(s.cloud) for s in result.scans) == result.packets * 192  # identical returns once
    assert all(np.all(s.cloud.return_type == 2) for s in result.scans)


def _bag_dataset(shared_data: Path) -> Path:
    return shared_data / "vlp16" / "nebula-vlp16-dual" / "bag"


def test_bag_missing_topic_and_corrupt_bag(shared_data: Path, tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="no topic /nope"):
        list(open_source(str(_bag_dataset(shared_data)), topic="/nope"))
    broken = tmp_path / "broken"
    shutil.copytree(_bag_dataset(shared_data), broken)
    for db in broken.glob("*.db3"):
        db.chmod(0o644)
        db.write_bytes(b"garbage" * 100)
    with pytest.raises(RecordingError, match="broken"):
        list(open_source(str(broken)))


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    code = "from pierlio.app.cli import main; main()"
    return subprocess.run(
        [sys.executable, "-c", code, "decode", "vlp16", *args], capture_output=True, text=True, timeout=120
    )


def test_cli_decodes_a_pcap_and_refuses_junk(tmp_path: Path) -> None:
    pcap = tmp_path / "capture.pcap"
    write_pcap(pcap, _sweeps(400))
    out = tmp_path / "points.npz"
    done = _cli(str(pcap), "--out", str(out), "--cut-angle", "10")
    assert done.returncode == 0, done.stderr
    assert "packets 400" in done.stdout
    with np.load(out) as arrays:
        assert set(arrays.files) == {"x", "y", "z", "intensity", "ring", "time_ns", "return_type", "scan"}
        assert len(arrays["x"]) == 400 * 384 and arrays["scan"].max() >= 2
    junk = tmp_path / "junk.pcap"
    junk.write_bytes(bytes(range(256)) * 20)
    failed = _cli(str(junk), "--out", str(out))
    assert failed.returncode == 1 and "Traceback" not in failed.stderr
    assert len(failed.stderr.strip().splitlines()) == 1


def test_cli_on_the_real_bag(shared_data: Path, tmp_path: Path) -> None:
    done = _cli(str(_bag_dataset(shared_data)), "--out", str(tmp_path / "bag.npz"))
    assert done.returncode == 0, done.stderr
    assert "packets 603" in done.stdout and "points 59414" in done.stdout


@pytest.mark.netns
def test_udp_receiver_loses_nothing_at_twice_the_dual_rate() -> None:
    import socket

    payloads = [dg.payload for dg in _sweeps(3016, mode=ReturnMode.DUAL)]  # 2 s at 1508 packets/s
    with UdpReceiver("127.0.0.1", 0) as receiver:
        port = receiver.port

        def send() -> None:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                start = time.monotonic()
                for i, payload in enumerate(payloads):
                    while time.monotonic() < start + i / 1508:
                        time.sleep(0.0002)
                    sock.sendto(payload, ("127.0.0.1", port))

        sender = threading.Thread(target=send)
        sender.start()
        received = list(receiver.receive(max_packets=len(payloads), timeout_s=10.0))
        sender.join()
    assert [dg.payload for dg in received] == payloads
    result = decode_datagrams(received)
    assert result.packets == 3016 and not result.skipped


@pytest.mark.netns
def test_udp_source_filter_and_time_bound() -> None:
    import socket

    with UdpReceiver("127.0.0.1", 0, source="127.0.0.2") as receiver:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.sendto(b"x" * 1206, ("127.0.0.1", receiver.port))
        start = time.monotonic()
        assert list(receiver.receive(timeout_s=0.3)) == []
        assert 0.25 < time.monotonic() - start < 2.0
        assert receiver.filtered == 1
