"""`pierlio decode mip FILE --out FILE.csv`: a recorded 3DM-GX5 (MIP) byte stream to a CSV table."""

from __future__ import annotations

import csv
from pathlib import Path

import typer
from rich.console import Console

from pierlio.app.decode import decode_app
from pierlio.core.errors import RecordingError
from pierlio.drivers.mip.capture import COLUMNS, read_capture

console = Console()


@decode_app.command("mip")
def decode_mip(
    file: Path = typer.Argument(..., help="A raw MIP byte stream, as read from the device's serial port."),
    out: Path = typer.Option(..., "--out", "-o", help="Where to write the CSV (one row per good packet)."),
) -> None:
    """Decode every checksum-valid MIP packet; report what was skipped."""
    result = read_capture(file)
    try:
        with out.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(result.rows())
    except OSError as err:
        raise RecordingError(f"{out}: cannot write: {err.strerror or err}") from err
    stats = result.stats
    console.print(
        f"{stats.packets} packets decoded, {stats.checksum_errors} checksum errors, "
        f"{stats.malformed_packets} malformed, {stats.stray_bytes} stray bytes -> {out}",
        highlight=False,
        soft_wrap=True,
    )
    if stats.ended_mid_packet:
        console.print("stream ended inside a packet: its bytes are counted as stray", highlight=False, soft_wrap=True)
