"""`pierlio decode vlp16 SOURCE --out FILE.npz`: VLP-16 packets from a pcap, a bag or live UDP to points.

A thin layer: the library decodes and returns counts; this prints them and writes one row per point
(x y z intensity ring time_ns return_type scan) to a compressed npz.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console

from pierlio.app.decode import decode_app
from pierlio.core.errors import DriverError, RecordingError
from pierlio.drivers.vlp16 import DecodeResult, Model, decode_datagrams, load_calibration, open_source
from pierlio.drivers.vlp16.bag import DEFAULT_TOPIC

DEFAULT_UDP_TIMEOUT_S = 10.0
console = Console()


def _write_npz(result: DecodeResult, out: Path) -> None:
    clouds = [scan.cloud for scan in result.scans]
    scan_index = [np.full(len(scan.cloud), scan.index, dtype=np.int64) for scan in result.scans]
    xyz = np.concatenate([c.xyz_m for c in clouds])
    try:
        np.savez_compressed(
            out,
            x=xyz[:, 0],
            y=xyz[:, 1],
            z=xyz[:, 2],
            intensity=np.concatenate([c.intensity for c in clouds]),
            ring=np.concatenate([c.ring for c in clouds]),
            time_ns=np.concatenate([c.time_ns for c in clouds]),
            return_type=np.concatenate([c.return_type for c in clouds]),
            scan=np.concatenate(scan_index),
        )
    except OSError as err:
        raise RecordingError(f"{out}: cannot write: {err.strerror or err}") from err


@decode_app.command("vlp16")
def decode_vlp16(
    source: Annotated[str, typer.Argument(help="a .pcap, a bag (folder or file), or udp://HOST:PORT")],
    out: Annotated[Path, typer.Option("--out", help="the .npz to write")],
    topic: Annotated[str, typer.Option(help="bag topic of velodyne_msgs/msg/VelodyneScan")] = DEFAULT_TOPIC,
    cut_angle: Annotated[float, typer.Option(help="azimuth (deg) where one sweep ends and the next begins")] = 0.0,
    calibration: Annotated[Path | None, typer.Option(help="calibration YAML (ros-drivers format)")] = None,
    packets: Annotated[int | None, typer.Option(help="udp: stop after this many packets")] = None,
    timeout: Annotated[float | None, typer.Option(help="udp: stop after this many seconds")] = None,
    force_vlp16: Annotated[bool, typer.Option(help="decode even if the model byte is not a VLP-16's")] = False,
) -> None:
    """Decode VLP-16 data packets into sweeps of points."""
    if source.startswith("udp://") and packets is None and timeout is None:
        timeout = DEFAULT_UDP_TIMEOUT_S
    cal = load_calibration(calibration) if calibration is not None else None
    skipped = DecodeResult().skipped
    datagrams = open_source(source, topic, skipped, max_packets=packets, timeout_s=timeout)
    result = decode_datagrams(datagrams, cal, cut_angle, Model.VLP16 if force_vlp16 else None, skipped)
    why = ", ".join(f"{n} {reason}" for reason, n in sorted(result.skipped.items())) or "none"
    console.print(
        f"scans {len(result.scans)}  points {result.points}  packets {result.packets}  "
        f"position packets {len(result.positions)}  skipped {sum(result.skipped.values())} ({why})",
        highlight=False,
    )
    if result.points == 0:
        raise DriverError(f"{source}: no VLP-16 points decoded ({result.packets} packets, skipped: {why})")
    _write_npz(result, out)
    console.print(f"wrote {out}", highlight=False)
