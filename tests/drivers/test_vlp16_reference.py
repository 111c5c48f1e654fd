"""Our decoder against velodyne-decoder (C++), point for point, in dual, strongest and last mode.

Dual packets are the real bag's. Strongest and last packets are built from them by taking the odd
(strongest) or even (last) blocks of two consecutive dual packets: twelve blocks of a real scene with
real azimuth steps, re-labelled with the single-return mode byte.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pierlio.drivers.vlp16 import decode_packets, load_calibration, open_source, stack_payloads
from pierlio.drivers.vlp16.packet import PACKET_DTYPE, ReturnMode

vd = pytest.importorskip("velodyne_decoder", reason="velodyne-decoder (a dev dependency) is not installed")


def _bag_packets(shared_data: Path) -> tuple[np.ndarray, np.ndarray]:
    datagrams = list(open_source(str(shared_data / "vlp16" / "nebula-vlp16-dual" / "bag")))
    raw, _ = stack_payloads(dg.payload for dg in datagrams)
    return raw, np.array([dg.stamp_ns for dg in datagrams], dtype=np.int64)


def _single_mode(raw: np.ndarray, mode: ReturnMode) -> np.ndarray:
    pk = raw.view(PACKET_DTYPE)[: len(raw) // 2 * 2, 0].copy()
    first = 1 if mode == ReturnMode.STRONGEST else 0
    pairs = pk.reshape(-1, 2)
    out = pairs[:, 0].copy()
    out["blocks"][:, :6] = pairs[:, 0]["blocks"][:, first::2]
    out["blocks"][:, 6:] = pairs[:, 1]["blocks"][:, first::2]
    out["return_mode"] = int(mode)
    return out.view(np.uint8).reshape(-1, 1206)


def _velodyne_decoder(raw: np.ndarray, stamps_ns: np.ndarray, calibration: Path) -> tuple[np.ndarray, float]:
    config = vd.Config(model=vd.Model.VLP16, calibration=vd.Calibration.read(str(calibration)), min_range=0.0)
    packets = vd.PacketVector()
    for stamp, packet in zip(stamps_ns, raw, strict=True):
        packets.append(vd.VelodynePacket(stamp / 1e9, packet.tobytes()))
    stamp, points = vd.ScanDecoder(config).decode(packets)
    return points, float(stamp.device)


@pytest.mark.parametrize("mode", [ReturnMode.DUAL, ReturnMode.STRONGEST, ReturnMode.LAST])
def test_agrees_with_velodyne_decoder_per_point(shared_data: Path, mode: ReturnMode) -> None:
    calibration = shared_data / "vlp16" / "nebula-vlp16-dual" / "VLP16-calibration.yaml"
    raw, stamps = _bag_packets(shared_data)
    if mode != ReturnMode.DUAL:
        raw, stamps = _single_mode(raw, mode), stamps[: len(raw) // 2 * 2 : 2]
    theirs, device_stamp = _velodyne_decoder(raw, stamps, calibration)
    ours = decode_packets(raw, stamps, load_calibration(calibration))
    assert len(ours) == len(theirs) > 10_000
    # Match on position and time together: the scene is static, so sweeps repeat the same points.
    their_time = device_stamp + theirs[:, 4].astype(np.float64) - ours.time_ns.min() / 1e9
    our_time = (ours.time_ns - ours.time_ns.min()) / 1e9
    keyed_theirs = np.column_stack([theirs[:, :3], their_time * 1e3])
    keyed_ours = np.column_stack([ours.xyz_m, our_time * 1e3])
    _, match = cKDTree(keyed_theirs).query(keyed_ours)
    assert len(np.unique(match)) == len(ours)  # a one-to-one matching
    assert np.max(np.linalg.norm(ours.xyz_m - theirs[match, :3], axis=1)) < 0.001
    assert np.max(np.abs(our_time - their_time[match])) < 2e-6  # float32 seconds on their side
    assert np.array_equal(ours.intensity, theirs[match, 3].astype(np.uint8))
    assert np.array_equal(ours.ring, theirs[match, 6].astype(np.uint16))
    if mode == ReturnMode.DUAL:
        # velodyne-decoder: 1 strongest, 2 last, 3 both. We also call "both" a return whose partner is empty.
        assert np.all((ours.return_type == theirs[match, 7] - 1) | (ours.return_type == 2))
    else:
        assert np.all(ours.return_type == (0 if mode == ReturnMode.STRONGEST else 1))


def test_strongest_and_last_differ(shared_data: Path) -> None:
    raw, _ = _bag_packets(shared_data)
    strongest = decode_packets(_single_mode(raw, ReturnMode.STRONGEST))
    last = decode_packets(_single_mode(raw, ReturnMode.LAST))
    assert len(strongest) != len(last) or not np.allclose(strongest.xyz_m, last.xyz_m)
