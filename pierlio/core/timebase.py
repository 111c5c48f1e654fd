"""Integer-nanosecond time, the only time used inside; float seconds exist only at the edges."""

from __future__ import annotations

NS_PER_S = 1_000_000_000


def s_to_ns(seconds: float) -> int:
    """Float seconds (an edge value: CLI, plots) to integer nanoseconds, rounded to nearest."""
    return round(seconds * NS_PER_S)


def ns_to_s(ns: int) -> float:
    """Integer nanoseconds to float seconds, for printing and plotting only."""
    return ns / NS_PER_S
