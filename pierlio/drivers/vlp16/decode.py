"""Pure, vectorized decoding of batches of VLP-16 data packets into points (no I/O here).

A batch is an (N, 1206) uint8 array viewed through ``PACKET_DTYPE``; every step is a numpy operation over
all N x 12 x 32 channels. Corrupt packets are counted by reason and dropped before decoding, so good
packets after bad ones are never lost; a well-formed packet from another model is a ProtocolError.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pierlio.core.errors import ProtocolError
from pierlio.drivers.vlp16.calibration import Calibration, default_calibration
from pierlio.drivers.vlp16.packet import (
    AZIMUTH_UNITS,
    BLOCK_FLAG,
    CHANNEL_SEQUENCES,
    CHANNEL_TIME_NS,
    LASERS,
    MICROSECONDS_PER_HOUR,
    NS_PER_HOUR,
    PACKET_DTYPE,
    PACKET_SIZE,
    Model,
    ReturnMode,
    ReturnType,
    describe_model,
)

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
ByteArray = npt.NDArray[np.uint8]

_LASER_OF_CHANNEL = np.arange(32) % LASERS


@dataclass(frozen=True, slots=True)
class DecodedPoints:
    """Points of a batch in packet order; ``block`` indexes ``block_azimuth_cdeg`` (packet * 12 + block).

    ``time_ns`` is absolute when the batch had reference stamps, otherwise nanoseconds past the hour.
    ``azimuth_rad`` is the encoder azimuth interpolated to the point's firing time, in [0, 2 pi).
    """

    xyz_m: FloatArray
    intensity: npt.NDArray[np.uint8]
    ring: npt.NDArray[np.uint16]
    time_ns: IntArray
    return_type: npt.NDArray[np.uint8]
    azimuth_rad: FloatArray
    block: IntArray
    block_azimuth_cdeg: npt.NDArray[np.uint16]
    packets: int
    skipped: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.xyz_m.shape[0])


def stack_payloads(payloads: Iterable[bytes]) -> tuple[ByteArray, Counter[str]]:
    """Join the 1206-byte payloads into an (N, 1206) array; other sizes are counted, not fatal."""
    good: list[bytes] = []
    skipped: Counter[str] = Counter()
    for payload in payloads:
        if len(payload) == PACKET_SIZE:
            good.append(bytes(payload))
        else:
            skipped["wrong size"] += 1
    return _as_batch(b"".join(good)), skipped


def _as_batch(buffer: bytes) -> ByteArray:
    return np.frombuffer(buffer, dtype=np.uint8).reshape(-1, PACKET_SIZE)


def check_packets(raw: ByteArray, force_model: Model | None = None) -> tuple[npt.NDArray[np.bool_], Counter[str]]:
    """Mask of decodable packets and the count of the others by reason.

    Raises ProtocolError for a structurally sound packet whose model byte is not a VLP-16's (unless the
    caller forces a model): that is a wrong sensor, not a corrupt packet.
    """
    pk = np.ascontiguousarray(raw).view(PACKET_DTYPE)[:, 0]
    skipped: Counter[str] = Counter()
    flags_ok = np.all(pk["blocks"]["flag"] == BLOCK_FLAG, axis=1)
    mode_ok = np.isin(pk["return_mode"], [int(m) for m in ReturnMode])
    stamp_ok = pk["toh_us"] < MICROSECONDS_PER_HOUR
    skipped["bad block flag"] = int(np.count_nonzero(~flags_ok))
    skipped["bad return mode"] = int(np.count_nonzero(flags_ok & ~mode_ok))
    skipped["bad timestamp"] = int(np.count_nonzero(flags_ok & mode_ok & ~stamp_ok))
    good = flags_ok & mode_ok & stamp_ok
    if force_model is None:
        foreign = good & ~np.isin(pk["model"], [int(m) for m in Model])
        if foreign.any():
            byte = int(pk["model"][np.argmax(foreign)])
            raise ProtocolError(
                f"not a VLP-16: model byte 0x{byte:02X} ({describe_model(byte)}) in "
                f"{int(foreign.sum())} packet(s); force a model to decode anyway"
            )
    return good, +skipped


def resolve_top_of_hour(toh_us: npt.NDArray[np.uint32], reference_ns: IntArray) -> IntArray:
    """Absolute ns of each microseconds-past-the-hour stamp: the instant nearest its reference time.

    The reference (receive, bag or capture time) must be within half an hour of the truth.
    """
    half = NS_PER_HOUR // 2
    delta = toh_us.astype(np.int64) * 1000 - reference_ns % NS_PER_HOUR
    return np.asarray(reference_ns + (delta + half) % NS_PER_HOUR - half, dtype=np.int64)


def rotation_rate(azimuth: npt.NDArray[np.uint16], dual: npt.NDArray[np.bool_]) -> FloatArray:
    """(N,) each packet's mean spin in 0.01 deg per firing sequence, from its first to its last block.

    A packet-wide mean (as velodyne-decoder does) smooths the 0.01 deg quantization of the per-block
    encoder readings and needs no guess for the last block. Block 11 starts 22 sequences after block 0,
    or 10 in dual mode where blocks come in pairs.
    """
    span = np.where(dual, 10.0, 22.0)
    return ((azimuth[:, -1].astype(np.float64) - azimuth[:, 0]) % AZIMUTH_UNITS) / span


# Row 0: single-return timing of the 384 channels of a packet; row 1: dual-return timing.
_TIME_TABLE_NS = np.stack([CHANNEL_TIME_NS[False].reshape(-1), CHANNEL_TIME_NS[True].reshape(-1)])
_ODD_BLOCK = (np.arange(12) % 2 == 1)[None, :, None]


def _return_types(
    distance: npt.NDArray[np.uint16], mode: npt.NDArray[np.uint8]
) -> tuple[ByteArray, npt.NDArray[np.bool_]]:
    """(N, 12, 32) return type per channel and a mask of channels to keep (before the range test).

    In dual mode even blocks hold the last return and odd blocks the strongest; when the two are the same
    distance the sensor repeats it, and (as Nebula does) it is kept once, from the even block, as BOTH;
    a return whose partner is empty is the only one, so BOTH as well.
    """
    dual = (mode == ReturnMode.DUAL)[:, None, None]
    # Per packet and block (small): LAST/STRONGEST by block parity in dual mode, else the packet's mode.
    single = np.where(mode == ReturnMode.LAST, ReturnType.LAST, ReturnType.STRONGEST)[:, None, None]
    base = np.where(dual, np.where(_ODD_BLOCK, ReturnType.STRONGEST, ReturnType.LAST), single).astype(np.uint8)
    keep = distance > 0
    if not dual.any():
        return np.broadcast_to(base, distance.shape), keep
    other = distance.reshape(-1, 6, 2, 32)[:, :, ::-1, :].reshape(distance.shape)
    same = (other == distance) & dual
    rtype: ByteArray = np.where(same | ((other == 0) & dual), np.uint8(ReturnType.BOTH), base)
    keep &= ~(same & _ODD_BLOCK)
    return rtype, keep


def decode_packets(
    raw: ByteArray,
    reference_ns: IntArray | None = None,
    calibration: Calibration | None = None,
    force_model: Model | None = None,
    min_range_m: float = 0.0,
) -> DecodedPoints:
    """Decode an (N, 1206) batch. ``reference_ns`` (one per packet) turns stamps into absolute time."""
    cal = calibration or default_calibration()
    good, skipped = check_packets(raw, force_model)
    pk = np.ascontiguousarray(raw).view(PACKET_DTYPE)[:, 0]
    if not good.all():  # copying a structured array is slow: only when something was dropped
        pk = pk[good]
    blocks = pk["blocks"]
    distance = np.ascontiguousarray(blocks["channels"]["distance"])
    dual = pk["return_mode"] == ReturnMode.DUAL
    rtype, keep = _return_types(distance, pk["return_mode"])
    if min_range_m > 0:
        dist_all = distance * cal.distance_resolution_m + cal.dist_correction_m[_LASER_OF_CHANNEL]
        keep &= dist_all >= min_range_m
    # From here on only the kept channels: idx = (packet * 12 + block) * 32 + channel.
    idx = np.nonzero(keep.reshape(-1))[0]
    packet, block, channel = idx // 384, idx // 32, idx % 32
    laser = _LASER_OF_CHANNEL[channel]
    dist_m = distance.reshape(-1)[idx] * cal.distance_resolution_m + cal.dist_correction_m[laser]

    rate = rotation_rate(blocks["azimuth"], dual)
    block_az = blocks["azimuth"].reshape(-1)
    # Rounded to the encoder's 0.01 deg (half away from zero), as the reference decoders do.
    azimuth_cdeg = np.floor(block_az[block] + rate[packet] * CHANNEL_SEQUENCES[channel] + 0.5).astype(np.int64)
    azimuth_cdeg %= AZIMUTH_UNITS
    xyz = _to_xyz(dist_m, azimuth_cdeg, laser, cal)
    if reference_ns is None:
        packet_ns = pk["toh_us"].astype(np.int64) * 1000
    else:
        packet_ns = resolve_top_of_hour(pk["toh_us"], np.asarray(reference_ns, dtype=np.int64)[good])
    in_packet = idx % 384
    time_ns = packet_ns[packet] + _TIME_TABLE_NS[dual[packet].astype(np.intp), in_packet]
    return DecodedPoints(
        xyz_m=xyz,
        intensity=blocks["channels"]["intensity"].reshape(-1)[idx],
        ring=cal.ring[laser],
        time_ns=time_ns,
        return_type=rtype.reshape(-1)[idx],
        azimuth_rad=_AZIMUTH_RAD[azimuth_cdeg],
        block=block,
        block_azimuth_cdeg=block_az.copy(),
        packets=int(pk.shape[0]),
        skipped=dict(skipped),
    )


# Azimuths are whole 0.01 deg after interpolation, so cosines and sines come from a table, as in the
# reference decoders: the same values, without 2 x 400 k trigonometric calls per second of data.
_AZIMUTH_RAD = np.radians(np.arange(AZIMUTH_UNITS) / 100.0)
_COS_AZ, _SIN_AZ = np.cos(_AZIMUTH_RAD), np.sin(_AZIMUTH_RAD)


def _to_xyz(dist_m: FloatArray, azimuth_cdeg: IntArray, laser: IntArray, cal: Calibration) -> FloatArray:
    """Spherical to REP-103 Cartesian (x forward at azimuth 0, y left; the sensor spins clockwise)."""
    cos_el, sin_el = np.cos(cal.elevation_rad)[laser], np.sin(cal.elevation_rad)[laser]
    cos_az, sin_az = _COS_AZ[azimuth_cdeg], _SIN_AZ[azimuth_cdeg]
    if np.any(cal.rot_correction_rad):
        cos_rc, sin_rc = np.cos(cal.rot_correction_rad)[laser], np.sin(cal.rot_correction_rad)[laser]
        # cos and sin of (azimuth - rot_correction)
        cos_az, sin_az = cos_az * cos_rc + sin_az * sin_rc, sin_az * cos_rc - cos_az * sin_rc
    xyz = np.empty((dist_m.shape[0], 3))
    if np.any(cal.vert_offset_m) or np.any(cal.horiz_offset_m):
        vert, horiz = cal.vert_offset_m[laser], cal.horiz_offset_m[laser]
        xy = dist_m * cos_el - vert * sin_el
        xyz[:, 0] = xy * cos_az + horiz * sin_az
        xyz[:, 1] = -xy * sin_az + horiz * cos_az
        xyz[:, 2] = dist_m * sin_el + vert * cos_el
    else:  # the usual VLP-16 table: skip the offset terms
        xy = dist_m * cos_el
        xyz[:, 0] = xy * cos_az
        xyz[:, 1] = -xy * sin_az
        xyz[:, 2] = dist_m * sin_el
    return xyz
