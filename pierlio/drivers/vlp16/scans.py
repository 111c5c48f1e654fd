"""Cutting the stream of decoded points into sweeps where the azimuth crosses a cut angle.

The encoder azimuth of every block is unwrapped into a running angle (blocks exist whether or not the
lasers saw anything, so a half-empty sweep over open water cannot confuse the count); each point's
running angle is its block's plus its in-block interpolation, and its sweep is how many full turns past
the cut angle that is. Cutting per point, not per packet, puts every point in the sweep it belongs to,
also in dual mode where the last and strongest blocks of a pair interleave in time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pierlio.drivers.types import PointCloud
from pierlio.drivers.vlp16.decode import DecodedPoints
from pierlio.drivers.vlp16.packet import AZIMUTH_UNITS

_HALF_TURN = AZIMUTH_UNITS // 2


@dataclass(frozen=True, slots=True)
class Scan:
    """One sweep: ``index`` counts turns from the first sweep seen (0); ``complete`` is False for a sweep
    whose start or end was not observed (the first and the last of a recording)."""

    index: int
    cloud: PointCloud
    complete: bool


@dataclass(frozen=True, slots=True)
class _Pending:
    xyz_m: npt.NDArray[np.float64]
    intensity: npt.NDArray[np.uint8]
    ring: npt.NDArray[np.uint16]
    time_ns: npt.NDArray[np.int64]
    return_type: npt.NDArray[np.uint8]
    turn: npt.NDArray[np.int64]

    @staticmethod
    def join(parts: list[_Pending]) -> _Pending:
        return _Pending(*(np.concatenate([getattr(p, f) for p in parts]) for f in _Pending.__slots__))

    def select(self, mask: npt.NDArray[np.bool_]) -> _Pending:
        return _Pending(*(getattr(self, f)[mask] for f in _Pending.__slots__))


class ScanAssembler:
    """Feed decoded batches in arrival order; get back each sweep as soon as the next one has begun."""

    def __init__(self, cut_angle_deg: float = 0.0) -> None:
        self._cut_cdeg = (cut_angle_deg % 360.0) * 100.0
        self._last_block_cdeg: float | None = None
        self._last_unwrapped = 0.0
        self._first_turn: int | None = None
        self._pending: list[_Pending] = []

    def push(self, points: DecodedPoints) -> list[Scan]:
        """Add a batch; return the sweeps it completed (possibly none)."""
        blocks = points.block_azimuth_cdeg.astype(np.float64)
        if blocks.size == 0:
            return []
        unwrapped = self._unwrap_blocks(blocks)
        # Signed wrap: a point at its block's own azimuth may come back from radians a hair below it.
        offset = (np.degrees(points.azimuth_rad) * 100.0 - blocks[points.block] + _HALF_TURN) % AZIMUTH_UNITS
        offset -= _HALF_TURN
        turn = self._turn_of(unwrapped[points.block] + offset)
        if self._first_turn is None:
            self._first_turn = int(self._turn_of(unwrapped[:1])[0])
        self._pending.append(
            _Pending(points.xyz_m, points.intensity, points.ring, points.time_ns, points.return_type, turn)
        )
        # A block starting in turn t means every earlier turn is over (angles only grow).
        return self._emit(below_turn=int(self._turn_of(unwrapped[-1:])[0]), complete=True)

    def finish(self) -> list[Scan]:
        """Flush what is left: sweeps whose end was never seen, marked incomplete."""
        return self._emit(below_turn=None, complete=False)

    def _turn_of(self, unwrapped_cdeg: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
        return np.floor((unwrapped_cdeg - self._cut_cdeg) / AZIMUTH_UNITS).astype(np.int64)

    def _unwrap_blocks(self, blocks: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        previous = blocks[0] if self._last_block_cdeg is None else self._last_block_cdeg
        start = blocks[0] if self._last_block_cdeg is None else self._last_unwrapped
        step = np.diff(blocks, prepend=previous) % AZIMUTH_UNITS
        # A step of more than half a turn is a small step backwards (jitter), not almost a full turn.
        step[step > _HALF_TURN] -= AZIMUTH_UNITS
        unwrapped = start + np.cumsum(step)
        self._last_block_cdeg = float(blocks[-1])
        self._last_unwrapped = float(unwrapped[-1])
        return unwrapped

    def _emit(self, below_turn: int | None, complete: bool) -> list[Scan]:
        if not self._pending:
            return []
        pending = _Pending.join(self._pending)
        done = pending.turn < below_turn if below_turn is not None else np.ones(len(pending.turn), bool)
        rest = pending.select(~done)
        self._pending = [rest] if len(rest.turn) else []
        finished = pending.select(done)
        scans = []
        for turn in np.unique(finished.turn):
            part = finished.select(finished.turn == turn)
            first = self._first_turn if self._first_turn is not None else int(turn)
            scans.append(Scan(int(turn) - first, _cloud(part), complete and int(turn) != first))
        return scans


def _cloud(part: _Pending) -> PointCloud:
    return PointCloud(
        stamp_ns=int(part.time_ns.min()),
        xyz_m=part.xyz_m,
        intensity=part.intensity,
        ring=part.ring,
        time_ns=part.time_ns,
        return_type=part.return_type,
    )
