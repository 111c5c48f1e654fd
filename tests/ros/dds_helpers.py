"""Shared bits of the DDS tests: spinning until a condition holds, and matching endpoints."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from pierlio.ros.interface import Backend, Publisher


def spin_until(backends: Sequence[Backend], done: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    """Spin every backend in turn until ``done()`` or the timeout; True when done."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if done():
            return True
        for backend in backends:
            backend.spin_once(0.005)
    return done()


def wait_matched(publishers: Sequence[Publisher], count: int = 1, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.subscription_count() >= count for p in publishers):
            return
        time.sleep(0.005)
    late = [p.topic for p in publishers if p.subscription_count() < count]
    raise AssertionError(f"no subscriber matched {late} within {timeout_s} s")
