"""velodyne-decoder (an independent VLP-16 implementation) set up with our nominal laser table."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pierlio.drivers.vlp16 import default_calibration


def nominal_calibration_yaml(path: Path) -> Path:
    """Our nominal table (no offsets, as ros-drivers' VLP16db.yaml) in the ros-drivers YAML format.

    velodyne-decoder's built-in VLP-16 table carries the manual's per-laser vertical offsets instead, so a
    comparison must hand it ours."""
    cal = default_calibration()
    lasers = [
        {"laser_id": i, "vert_correction": float(cal.elevation_rad[i]), "rot_correction": 0.0,
         "dist_correction": 0.0, "vert_offset_correction": 0.0, "horiz_offset_correction": 0.0}
        for i in range(16)
    ]  # fmt: skip
    path.write_text(yaml.safe_dump({"lasers": lasers, "num_lasers": 16, "distance_resolution": 0.002}))
    return path


def decode_with_velodyne_decoder(
    vd: Any, payloads: Iterable[bytes], stamps_ns: Iterable[int], workdir: Path
) -> tuple[float, np.ndarray]:
    """(device stamp s, points (n, 8+)) as velodyne-decoder decodes the packets with our nominal table."""
    calibration = vd.Calibration.read(str(nominal_calibration_yaml(workdir / "vlp16-nominal.yaml")))
    packets = vd.PacketVector()
    for stamp, payload in zip(stamps_ns, payloads, strict=True):
        packets.append(vd.VelodynePacket(stamp / 1e9, payload))
    stamp, points = vd.ScanDecoder(vd.Config(model=vd.Model.VLP16, calibration=calibration, min_range=0.0)).decode(
        packets
    )
    return float(stamp.device), np.asarray(points)
