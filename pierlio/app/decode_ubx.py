"""`pierlio decode ubx FILE --out FILE.csv`: a u-blox UBX byte stream to one CSV row per navigation epoch."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from pierlio.app.decode import decode_app
from pierlio.core.errors import RecordingError
from pierlio.drivers.ubx.fixes import UbxDecodeResult, decode_ubx_bytes
from pierlio.drivers.ubx.table import COLUMNS, fix_row

console = Console(soft_wrap=True)


def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as err:
        raise RecordingError(f"{path}: cannot read: {err.strerror or err}") from err


def _write_csv(result: UbxDecodeResult, out: Path) -> None:
    try:
        with out.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(fix_row(f) for f in result.fixes)
    except OSError as err:
        raise RecordingError(f"{out}: cannot write: {err.strerror or err}") from err


def _counts_line(result: UbxDecodeResult) -> str:
    s = result.stats
    return (
        f"{s.ubx_messages} good UBX messages, {s.checksum_errors} checksum errors, "
        f"{s.stray_bytes} stray bytes, {s.nmea_sentences} NMEA sentences skipped"
    )


@decode_app.command("ubx")
def decode_ubx(
    file: Annotated[Path, typer.Argument(help="Raw UBX byte stream as read from the receiver.")],
    out: Annotated[Path, typer.Option("--out", help="CSV to write, one row per navigation epoch.")],
) -> None:
    """Decode a ZED-F9P UBX stream (NAV-PVT/HPPOSLLH/COV/SAT) into one CSV row per epoch."""
    result = decode_ubx_bytes(_read(file))
    if not result.fixes:
        raise RecordingError(f"{file}: no navigation epoch decoded ({_counts_line(result)})")
    _write_csv(result, out)
    console.print(f"{file}: {len(result.fixes)} epochs -> {out}", highlight=False)
    console.print(_counts_line(result), highlight=False)
    if result.stats.truncated:
        console.print("the stream ends inside a message; decoded up to the last good one", highlight=False)
