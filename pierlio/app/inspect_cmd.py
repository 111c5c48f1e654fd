"""`pierlio inspect BAG`: what a recording holds, how good its GNSS was over time, how much it rolled.

A thin layer over ``pierlio.recordings.inspect``: rich tables on the console, optionally the same report
as JSON. Registered on the app by cli.py (``app.command()(inspect)``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from pierlio.core.errors import ConfigError
from pierlio.core.model import validate_mapping
from pierlio.recordings.inspect import NO_MESSAGES_CHAR, TIMELINE_CHARS, InspectReport, inspect_recording
from pierlio.recordings.topics import Topics

console = Console(width=132) if Console().width < 132 else Console()  # the topic table needs the room
_DEFAULT = Topics()
_LABELS = {
    "rtk_fixed": "RTK fixed",
    "rtk_float": "RTK float",
    "single_dgnss": "single / DGNSS",
    "no_fix": "no fix",
    "corrupted": "corrupted",
}


def _topic_option(kind: str) -> Any:
    return typer.Option(f"--{kind}-topic", help=f"the {kind} topic")


def inspect(
    bag: Annotated[Path, typer.Argument(help="a rosbag2 folder, .mcap, .db3, ROS1 .bag, or .pcap")],
    json_out: Annotated[Path | None, typer.Option("--json", help="also write the report to this JSON file")] = None,
    bin_s: Annotated[float, typer.Option("--bin", help="GNSS timeline bin, seconds")] = 5.0,
    points_topic: Annotated[str, _topic_option("points")] = _DEFAULT.points,
    packets_topic: Annotated[str, _topic_option("packets")] = _DEFAULT.packets,
    imu_topic: Annotated[str, _topic_option("imu")] = _DEFAULT.imu,
    gnss_topic: Annotated[str, _topic_option("gnss")] = _DEFAULT.gnss,
    truth_topic: Annotated[str, _topic_option("truth")] = _DEFAULT.truth,
) -> None:
    """Summarise a recording: topics and rates, GNSS quality and its timeline, angular rates, scenario."""
    if not math.isfinite(bin_s) or bin_s <= 0:
        raise ConfigError("--bin must be a positive number of seconds")
    overrides = {"points": points_topic, "packets": packets_topic, "imu": imu_topic, "gnss": gnss_topic}
    topics = validate_mapping(Topics, {**overrides, "truth": truth_topic}, "topic options")
    report = inspect_recording(bag, topics, bin_s)
    _print(report)
    if json_out is not None:
        try:
            json_out.write_text(json.dumps(report.as_dict(), indent=2, allow_nan=True) + "\n", encoding="utf-8")
        except OSError as err:
            raise ConfigError(f"{json_out}: cannot write: {err.strerror or err}") from err
        console.print(f"wrote {json_out}", highlight=False)


def _print(report: InspectReport) -> None:
    console.print(f"[bold]{report.path}[/]  duration {report.duration_s:.2f} s", highlight=False)
    if report.truncated:
        console.print(f"[bold yellow]warning:[/] {report.truncated}", highlight=False)
    console.print(_topics_table(report))
    if report.gnss is not None:
        console.print(_gnss_table(report))
        legend = ", ".join(f"{c} {_LABELS[k]}" for k, c in TIMELINE_CHARS.items()) + f", {NO_MESSAGES_CHAR} none sent"
        console.print(f"GNSS timeline ({report.gnss.bin_s:g} s per character; {legend}):", highlight=False)
        console.print(report.gnss.timeline_chars, highlight=False, markup=False, soft_wrap=True)
    if report.imu is not None:
        console.print(_imu_table(report))
    if isinstance(report.scenario, dict) and report.scenario:
        console.print(_scenario_table(report.scenario))
    elif report.scenario is not None:
        console.print(f"scenario: {json.dumps(report.scenario)}", highlight=False, markup=False)


def _topics_table(report: InspectReport) -> Table:
    start = min((t.first_log_ns for t in report.topics if t.first_log_ns is not None), default=0)
    table = Table(title="topics (log times in s from the first message)")
    for head in ("topic", "type", "count", "first s", "last s", "rate Hz"):
        table.add_column(head, justify="left" if head in ("topic", "type") else "right")
    for t in report.topics:
        first = f"{(t.first_log_ns - start) / 1e9:.3f}" if t.first_log_ns is not None else "-"
        last = f"{(t.last_log_ns - start) / 1e9:.3f}" if t.last_log_ns is not None else "-"
        rate = f"{t.rate_hz:.2f}" if t.rate_hz is not None else "-"
        table.add_row(t.topic, t.msgtype, str(t.count), first, last, rate)
    return table


def _gnss_table(report: InspectReport) -> Table:
    gnss = report.gnss
    assert gnss is not None
    note = "checked against /sim/gnss_truth" if gnss.corruption_checked else "not checked: no truth topic"
    table = Table(title=f"GNSS {gnss.topic}: {gnss.fixes} fixes (corruption {note})")
    table.add_column("quality")
    table.add_column("share", justify="right")
    for key, share in gnss.shares.items():
        if key == "corrupted" and not gnss.corruption_checked:
            continue
        table.add_row(_LABELS[key], f"{100 * share:.1f} %")
    if gnss.fixes_without_truth:
        table.caption = f"{gnss.fixes_without_truth} fixes had no truth at their stamp"
    return table


def _imu_table(report: InspectReport) -> Table:
    imu = report.imu
    assert imu is not None
    table = Table(title=f"angular rates from {imu.topic} ({imu.samples} samples, RMS)")
    for head in ("rate", "rad/s", "deg/s"):
        table.add_column(head, justify="left" if head == "rate" else "right")
    rows = (
        ("roll (x)", imu.roll_rate_rms_rad_s),
        ("pitch (y)", imu.pitch_rate_rms_rad_s),
        ("sqrt(wx^2 + wy^2)", imu.roll_pitch_rate_rms_rad_s),
    )
    for name, value in rows:
        table.add_row(name, f"{value:.4f}", f"{math.degrees(value):.3f}")
    return table


def _flatten(value: Any, prefix: str = "") -> list[tuple[str, str]]:
    if isinstance(value, dict):
        return [row for key, item in value.items() for row in _flatten(item, f"{prefix}{key}.")]
    return [(prefix.rstrip("."), json.dumps(value))]


def _scenario_table(scenario: dict[str, Any]) -> Table:
    table = Table(title="scenario (/sim/scenario)")
    table.add_column("parameter")
    table.add_column("value", justify="right")
    for key, value in _flatten(scenario):
        table.add_row(key, value)
    return table
