"""A summary of any recording: topics and rates, GNSS quality over time, wave-induced angular rates, and
the simulator's scenario. Missing topics are left out of the report, never guessed.

GNSS categories: RTK fixed, RTK float, single-or-DGNSS, no fix, and corrupted. "Corrupted" is decided only
when the bag has the simulator's ``/sim/gnss_truth`` (NavSatFix of the true antenna position at each fix's
stamp): a fix further from the truth, horizontally, than max(3 x its reported sigma, 0.5 m) is corrupted,
whatever quality it claims. That is the under-pier failure the paper saw: metres off, modest accuracy.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pierlio.core.errors import RecordingError
from pierlio.core.geodesy import Datum, geodetic_to_enu
from pierlio.drivers.types import FixQuality, GnssFix
from pierlio.recordings import convert
from pierlio.recordings.recording import Recording
from pierlio.recordings.source import open_recording
from pierlio.recordings.storage import RawMessage, TruncatedRecordingError
from pierlio.recordings.topics import Topics
from pierlio.recordings.typestore import IMU, NAVSATFIX, STRING

CATEGORIES = ("rtk_fixed", "rtk_float", "single_dgnss", "no_fix", "corrupted")
TIMELINE_CHARS = {"rtk_fixed": "F", "rtk_float": "f", "single_dgnss": "s", "no_fix": "-", "corrupted": "X"}
NO_MESSAGES_CHAR = "."
CORRUPT_SIGMAS = 3.0
CORRUPT_MIN_M = 0.5


@dataclass(frozen=True, slots=True)
class TopicStats:
    topic: str
    msgtype: str
    count: int
    first_log_ns: int | None
    last_log_ns: int | None
    rate_hz: float | None


@dataclass(frozen=True, slots=True)
class GnssReport:
    """Shares of each category over the run, and per bin of ``bin_s`` seconds from the recording start."""

    topic: str
    fixes: int
    shares: dict[str, float]
    corruption_checked: bool
    fixes_without_truth: int
    bin_s: float
    timeline: tuple[dict[str, float], ...]
    timeline_chars: str


@dataclass(frozen=True, slots=True)
class ImuRates:
    """RMS body rates: roll (x), pitch (y), and the roll/pitch magnitude sqrt(wx^2 + wy^2) (design 6)."""

    topic: str
    samples: int
    roll_rate_rms_rad_s: float
    pitch_rate_rms_rad_s: float
    roll_pitch_rate_rms_rad_s: float


@dataclass(frozen=True, slots=True)
class InspectReport:
    path: str
    duration_s: float
    topics: tuple[TopicStats, ...]
    gnss: GnssReport | None = None
    imu: ImuRates | None = None
    scenario: Any = None
    custom_data: dict[str, str] = field(default_factory=dict)
    truncated: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: SI values as stored, plus degrees per second beside the angular rates."""
        out = asdict(self)
        if self.imu is not None:
            for name in ("roll_rate_rms", "pitch_rate_rms", "roll_pitch_rate_rms"):
                out["imu"][f"{name}_deg_s"] = math.degrees(getattr(self.imu, f"{name}_rad_s"))
        return out


def inspect_recording(path: Path, topics: Topics = Topics(), bin_s: float = 5.0) -> InspectReport:
    """Read every message of the recording once and summarise it (``bin_s``: GNSS timeline bin)."""
    if not bin_s > 0:
        raise RecordingError(f"GNSS timeline bin must be positive, not {bin_s} s")
    with open_recording(path, topics) as rec:
        types = {info.topic: info.msgtype for info in rec.topics_info()}
        acc = _Accumulator(rec, topics, types)
        truncated = None
        try:
            for raw in rec.messages(list(types)):
                acc.add(raw)
        except TruncatedRecordingError as err:
            truncated = str(err)
        return acc.report(bin_s, truncated, rec.custom_data())


class _Accumulator:
    """One pass over the messages: per-topic counts and times, and the few topics decoded in full."""

    def __init__(self, rec: Recording, topics: Topics, types: dict[str, str]) -> None:
        self.rec, self.topics, self.types = rec, topics, types
        self.counts = dict.fromkeys(types, 0)
        self.first: dict[str, int] = {}
        self.last: dict[str, int] = {}
        self.gyro_xy: list[tuple[float, float]] = []
        self.fixes: list[tuple[int, GnssFix]] = []
        self.truth: dict[int, GnssFix] = {}
        self.scenario: Any = None

    def _is(self, raw: RawMessage, topic: str, msgtype: str) -> bool:
        return raw.topic == topic and raw.msgtype == msgtype

    def add(self, raw: RawMessage) -> None:
        self.counts[raw.topic] = self.counts.get(raw.topic, 0) + 1
        self.first.setdefault(raw.topic, raw.log_ns)
        self.last[raw.topic] = raw.log_ns
        if self._is(raw, self.topics.imu, IMU):
            msg: Any = self.rec.decode(raw)
            self.gyro_xy.append((float(msg.angular_velocity.x), float(msg.angular_velocity.y)))
        elif self._is(raw, self.topics.gnss, NAVSATFIX):
            self.fixes.append((raw.log_ns, convert.gnss_from_msg(self.rec.decode(raw))))
        elif self._is(raw, self.topics.gnss_truth, NAVSATFIX):
            fix = convert.gnss_from_msg(self.rec.decode(raw))
            self.truth[fix.stamp_ns] = fix
        elif self._is(raw, self.topics.scenario, STRING):
            text = convert.string_from_msg(self.rec.decode(raw))
            try:
                self.scenario = json.loads(text)
            except json.JSONDecodeError as err:
                raise RecordingError(f"{self.rec.path}: {raw.topic} is not JSON: {err}") from err

    def report(self, bin_s: float, truncated: str | None, custom: dict[str, str]) -> InspectReport:
        start = min(self.first.values(), default=0)
        end = max(self.last.values(), default=0)
        return InspectReport(
            path=str(self.rec.path),
            duration_s=(end - start) / 1e9,
            topics=tuple(self._topic_stats(t) for t in sorted(self.counts)),
            gnss=self._gnss(start, end, bin_s),
            imu=self._imu(),
            scenario=self.scenario,
            custom_data=custom,
            truncated=truncated,
        )

    def _topic_stats(self, topic: str) -> TopicStats:
        count, first, last = self.counts[topic], self.first.get(topic), self.last.get(topic)
        span = (last - first) if first is not None and last is not None else 0
        rate = (count - 1) / (span / 1e9) if count > 1 and span > 0 else None
        return TopicStats(topic, self.types.get(topic, "?"), count, first, last, rate)

    def _imu(self) -> ImuRates | None:
        if not self.gyro_xy:
            return None
        w = np.asarray(self.gyro_xy)
        rms = np.sqrt(np.mean(w**2, axis=0))
        both = float(np.sqrt(np.mean(np.sum(w**2, axis=1))))
        return ImuRates(self.topics.imu, len(w), float(rms[0]), float(rms[1]), both)

    def _gnss(self, start: int, end: int, bin_s: float) -> GnssReport | None:
        if not self.fixes:
            return None
        checked = bool(self.truth)
        labels = [classify_fix(fix, self.truth.get(fix.stamp_ns)) for _, fix in self.fixes]
        unmatched = sum(fix.stamp_ns not in self.truth for _, fix in self.fixes) if checked else 0
        bin_ns = round(bin_s * 1e9)
        n_bins = max(1, math.ceil((end - start + 1) / bin_ns))
        bins: list[list[str]] = [[] for _ in range(n_bins)]
        for (log_ns, _), label in zip(self.fixes, labels, strict=True):
            bins[min((log_ns - start) // bin_ns, n_bins - 1)].append(label)
        timeline = tuple(_shares(b) for b in bins)
        chars = "".join(_bin_char(b) for b in bins)
        return GnssReport(self.topics.gnss, len(labels), _shares(labels), checked, unmatched, bin_s, timeline, chars)


def classify_fix(fix: GnssFix, truth: GnssFix | None) -> str:
    """The fix's category; corrupted only when the truth at its stamp is known (see the module doc)."""
    if fix.quality == FixQuality.NO_FIX:
        return "no_fix"
    if truth is not None:
        sigma = convert.horizontal_sigma_m(fix)
        limit = max(CORRUPT_SIGMAS * sigma, CORRUPT_MIN_M) if sigma is not None else CORRUPT_MIN_M
        if not horizontal_distance_m(fix, truth) <= limit:  # NaN positions count as corrupted
            return "corrupted"
    if fix.quality == FixQuality.RTK_FIXED:
        return "rtk_fixed"
    if fix.quality == FixQuality.RTK_FLOAT:
        return "rtk_float"
    return "single_dgnss"


def horizontal_distance_m(a: GnssFix, b: GnssFix) -> float:
    """Horizontal distance of ``a`` from ``b`` in the east-north plane at ``b``."""
    datum = Datum(b.lat_deg, b.lon_deg, b.height_m)
    east, north, _ = geodetic_to_enu(np.array([a.lat_deg, a.lon_deg, a.height_m]), datum)
    return math.hypot(float(east), float(north))


def _shares(labels: Iterable[str]) -> dict[str, float]:
    items = list(labels)
    return {c: (items.count(c) / len(items) if items else 0.0) for c in CATEGORIES}


def _bin_char(labels: list[str]) -> str:
    """The most common category of the bin; a tie goes to the worse one (listed later in CATEGORIES)."""
    if not labels:
        return NO_MESSAGES_CHAR
    best = max(reversed(CATEGORIES), key=labels.count)
    return TIMELINE_CHARS[best]
