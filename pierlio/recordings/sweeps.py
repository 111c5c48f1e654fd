"""Raw VLP-16 packets (from VelodyneScan messages or a pcap) to whole sweeps, one batch at a time.

Decoding and cutting are the vlp16 driver's; this keeps the counts a reader reports: packets decoded and
skipped (by reason), and the sweeps left out because their start or end was not recorded.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import numpy.typing as npt

from pierlio.drivers.types import PointCloud
from pierlio.drivers.vlp16.calibration import Calibration
from pierlio.drivers.vlp16.decode import decode_packets
from pierlio.drivers.vlp16.packet import PACKET_SIZE, Model
from pierlio.drivers.vlp16.scans import ScanAssembler


class SweepDecoder:
    """Push packets in arrival order; get back each sweep once the next one has begun."""

    def __init__(
        self, calibration: Calibration | None = None, cut_angle_deg: float = 0.0, force_model: Model | None = None
    ) -> None:
        self._assembler = ScanAssembler(cut_angle_deg)
        self._calibration = calibration
        self._force_model = force_model
        self.packets = 0
        self.skipped: Counter[str] = Counter()
        self.partial_sweeps = 0

    def push(self, raw: npt.NDArray[np.uint8], stamps_ns: npt.NDArray[np.int64]) -> list[PointCloud]:
        """Decode (n, 1206) packets stamped by their source (receive or capture time); complete sweeps out."""
        if raw.shape[0] == 0:
            return []
        if raw.ndim != 2 or raw.shape[1] != PACKET_SIZE:
            self.skipped["wrong size"] += int(raw.shape[0])
            return []
        points = decode_packets(raw, stamps_ns, self._calibration, self._force_model)
        self.packets += points.packets
        self.skipped.update(points.skipped)
        clouds = []
        for scan in self._assembler.push(points):
            if scan.complete:
                clouds.append(scan.cloud)
            else:  # the first sweep of a recording began before it
                self.partial_sweeps += 1
        return clouds

    def finish(self) -> None:
        """End of the recording: the sweep in progress was never completed; count it, do not emit it."""
        self.partial_sweeps += len(self._assembler.finish())
