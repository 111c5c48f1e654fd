"""VLP-16 data-packet layout and the sensor's fixed timing, as numpy dtypes and constants.

A data packet is the 1206-byte UDP payload on port 2368: 12 blocks of 100 bytes (flag 0xFFEE, azimuth in
0.01 deg, 32 channels of uint16 distance in 2 mm units plus uint8 intensity), then a uint32 microseconds
past the top of the hour, a return-mode byte and a model byte. Each block holds two firing sequences of
the 16 lasers; in dual-return mode blocks come in pairs (last, strongest) that share one azimuth.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

PACKET_SIZE = 1206
BLOCKS_PER_PACKET = 12
CHANNELS_PER_BLOCK = 32
LASERS = 16
FIRINGS_PER_BLOCK = 2
BLOCK_FLAG = 0xFFEE  # the bytes FF EE; the dtype reads this field big-endian
DISTANCE_UNIT_M = 0.002
AZIMUTH_UNITS = 36000  # 0.01 deg per unit
MICROSECONDS_PER_HOUR = 3_600_000_000
NS_PER_HOUR = 3_600_000_000_000

# Velodyne's VLP-16 timing table: lasers fire 2.304 us apart; a firing sequence (16 lasers plus
# recharge) lasts 55.296 us. Both are whole nanoseconds, so point times stay exact integers.
LASER_PERIOD_NS = 2_304
SEQUENCE_PERIOD_NS = 55_296
BLOCK_DURATION_NS = FIRINGS_PER_BLOCK * SEQUENCE_PERIOD_NS

DATA_PORT = 2368
POSITION_PORT = 8308


class ReturnMode(enum.IntEnum):
    """The return-mode byte (offset 1204)."""

    STRONGEST = 0x37
    LAST = 0x38
    DUAL = 0x39


class Model(enum.IntEnum):
    """Model bytes (offset 1205) this driver accepts: both fire 16 lasers with the same timing."""

    VLP16 = 0x22
    PUCK_HIRES = 0x24


# Other Velodyne model bytes, so that a refusal can say what was actually connected.
OTHER_MODELS = {0x21: "HDL-32E", 0x28: "VLP-32C", 0xA1: "VLS-128"}


class ReturnType(enum.IntEnum):
    """Per-point return type, as in PointCloud.return_type."""

    STRONGEST = 0
    LAST = 1
    BOTH = 2  # dual mode, the only return of its pair (Velodyne reports identical returns once)


CHANNEL_DTYPE = np.dtype([("distance", "<u2"), ("intensity", "u1")])
BLOCK_DTYPE = np.dtype([("flag", ">u2"), ("azimuth", "<u2"), ("channels", CHANNEL_DTYPE, (CHANNELS_PER_BLOCK,))])
PACKET_DTYPE = np.dtype(
    [
        ("blocks", BLOCK_DTYPE, (BLOCKS_PER_PACKET,)),
        ("toh_us", "<u4"),
        ("return_mode", "u1"),
        ("model", "u1"),
    ]
)
assert PACKET_DTYPE.itemsize == PACKET_SIZE


def _channel_time_offsets_ns(dual: bool) -> np.ndarray:
    """(12, 32) time of each channel after the packet's stamp (the first firing of block 0).

    Single-return packets cover 24 consecutive sequences; dual packets repeat each pair's two sequences.
    """
    block = np.arange(BLOCKS_PER_PACKET)[:, None]
    channel = np.arange(CHANNELS_PER_BLOCK)[None, :]
    first_sequence = (block // 2) * 2 if dual else block * 2
    sequence = first_sequence + channel // LASERS
    return (sequence * SEQUENCE_PERIOD_NS + (channel % LASERS) * LASER_PERIOD_NS).astype(np.int64)


CHANNEL_TIME_NS = {False: _channel_time_offsets_ns(False), True: _channel_time_offsets_ns(True)}

# Time of each channel after its block's first firing, in firing sequences: the weight with which the
# azimuth advances at the packet's rotation rate (0.01 deg per sequence).
CHANNEL_SEQUENCES = (np.arange(CHANNELS_PER_BLOCK) // LASERS) + (
    np.arange(CHANNELS_PER_BLOCK) % LASERS
) * LASER_PERIOD_NS / SEQUENCE_PERIOD_NS


def describe_model(model_byte: int) -> str:
    """A human name for a model byte, for error messages."""
    try:
        return Model(model_byte).name
    except ValueError:
        return OTHER_MODELS.get(model_byte, "unknown model")


@dataclass(frozen=True, slots=True)
class Datagram:
    """One UDP payload as a source delivered it, with the source's own time (receive, capture or bag)."""

    stamp_ns: int
    payload: bytes
    port: int = 0  # destination UDP port when the source knows it, else 0
