"""Shared fixtures: the real recordings in ../shared/data and the private-network-namespace guard."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED_DATA = REPO.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real recordings; tests that need it skip (saying why) on a user's fresh clone."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real recordings not present at {SHARED_DATA} (they are beside the repo only in CI)")
    return SHARED_DATA


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # Socket tests must never run in the host's network namespace: scripts/netns-run sets PIERLIO_NETNS.
    if os.environ.get("PIERLIO_NETNS") == "1":
        return
    skip = pytest.mark.skip(reason="opens sockets: run inside scripts/netns-run (a private namespace)")
    for item in items:
        if "netns" in item.keywords:
            item.add_marker(skip)
