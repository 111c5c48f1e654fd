"""Writing valid VLP-16 data packets from per-channel measurements (the simulator's sensor output).

The inverse of ``unpack_firings``: arrays shaped (n_packets, 12 blocks, 32 channels) of distance in metres
and intensity, block azimuths in radians, one return mode, and top-of-hour stamps in microseconds. Values
are quantized as the sensor does (2 mm, 0.01 deg); a distance of 0 or NaN means "no return".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pierlio.core.errors import DriverError
from pierlio.drivers.vlp16.packet import (
    AZIMUTH_UNITS,
    BLOCK_FLAG,
    BLOCKS_PER_PACKET,
    CHANNELS_PER_BLOCK,
    DISTANCE_UNIT_M,
    MICROSECONDS_PER_HOUR,
    PACKET_DTYPE,
    PACKET_SIZE,
    Model,
    ReturnMode,
)

FloatArray = npt.NDArray[np.float64]
MAX_DISTANCE_M = 65535 * DISTANCE_UNIT_M


@dataclass(frozen=True, slots=True)
class Firings:
    """The raw content of N packets, in the encoder's units (metres, radians, microseconds)."""

    distance_m: FloatArray  # (N, 12, 32), 0 = no return
    intensity: npt.NDArray[np.uint8]  # (N, 12, 32)
    azimuth_rad: FloatArray  # (N, 12)
    return_mode: npt.NDArray[np.uint8]  # (N,)
    model: npt.NDArray[np.uint8]  # (N,)
    toh_us: npt.NDArray[np.uint32]  # (N,)


def azimuth_to_cdeg(azimuth_rad: FloatArray) -> npt.NDArray[np.uint16]:
    """Radians to the packet's 0.01 deg units, wrapped into [0, 36000)."""
    return (np.rint(np.degrees(azimuth_rad) * 100.0) % AZIMUTH_UNITS).astype(np.uint16)


def encode_packets(
    distance_m: FloatArray,
    intensity: npt.ArrayLike,
    azimuth_rad: FloatArray,
    return_mode: ReturnMode,
    toh_us: npt.ArrayLike,
    model: Model = Model.VLP16,
) -> npt.NDArray[np.uint8]:
    """Build an (N, 1206) uint8 array of packets; refuses values the format cannot carry."""
    dist = np.nan_to_num(np.asarray(distance_m, dtype=np.float64), nan=0.0)
    n = dist.shape[0] if dist.ndim == 3 else -1
    inten = np.asarray(intensity)
    az = np.asarray(azimuth_rad, dtype=np.float64)
    stamps = np.asarray(toh_us, dtype=np.int64).reshape(-1)
    _check_shapes(dist, inten, az, stamps, n)
    if np.any(dist < 0) or np.any(dist > MAX_DISTANCE_M):
        raise DriverError(f"distances must lie in [0, {MAX_DISTANCE_M:.2f}] m")
    if np.any(inten < 0) or np.any(inten > 255):
        raise DriverError("intensities must lie in [0, 255]")
    if np.any(stamps < 0) or np.any(stamps >= MICROSECONDS_PER_HOUR):
        raise DriverError("top-of-hour stamps must lie in [0, 3600 s) as microseconds")
    cdeg = azimuth_to_cdeg(az)
    if return_mode == ReturnMode.DUAL and np.any(cdeg[:, ::2] != cdeg[:, 1::2]):
        raise DriverError("dual-return packets need equal azimuths in each block pair (last, strongest)")

    packets = np.zeros(n, dtype=PACKET_DTYPE)
    blocks = packets["blocks"]
    blocks["flag"] = BLOCK_FLAG
    blocks["azimuth"] = cdeg
    blocks["channels"]["distance"] = np.rint(dist / DISTANCE_UNIT_M).astype(np.uint16)
    blocks["channels"]["intensity"] = inten.astype(np.uint8)
    packets["toh_us"] = stamps.astype(np.uint32)
    packets["return_mode"] = int(return_mode)
    packets["model"] = int(model)
    return packets.view(np.uint8).reshape(n, PACKET_SIZE)


def _check_shapes(
    dist: FloatArray, inten: npt.NDArray[np.generic], az: FloatArray, stamps: npt.NDArray[np.int64], n: int
) -> None:
    grid = (n, BLOCKS_PER_PACKET, CHANNELS_PER_BLOCK)
    if dist.shape != grid or inten.shape != grid:
        raise DriverError(f"distance and intensity must be shaped (n, 12, 32), got {dist.shape} and {inten.shape}")
    if az.shape != (n, BLOCKS_PER_PACKET) or stamps.shape != (n,):
        raise DriverError(f"azimuths must be (n, 12) and stamps (n,), got {az.shape} and {stamps.shape}")


def unpack_firings(raw: npt.NDArray[np.uint8]) -> Firings:
    """The raw fields of an (N, 1206) batch, without any geometry (what ``encode_packets`` consumed)."""
    pk = np.ascontiguousarray(raw).view(PACKET_DTYPE)[:, 0]
    blocks = pk["blocks"]
    return Firings(
        distance_m=blocks["channels"]["distance"] * DISTANCE_UNIT_M,
        intensity=blocks["channels"]["intensity"].copy(),
        azimuth_rad=np.radians(blocks["azimuth"] / 100.0),
        return_mode=pk["return_mode"].copy(),
        model=pk["model"].copy(),
        toh_us=pk["toh_us"].copy(),
    )
