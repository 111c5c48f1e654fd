"""Two processes over loopback DDS (private network namespace only): every node type goes to a peer
process and comes back, byte for byte, through the real network path (and DDS fragmentation: a
VelodyneScan is larger than a UDP datagram)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from pierlio.ros.interface import DEFAULT_QOS
from tests.ros.dds_helpers import spin_until, wait_matched
from tests.ros.messages import NODE_TYPES, cdr, message, topic_of

pytest.importorskip("cyclonedds", reason="the DDS backend needs the cyclonedds package")
from pierlio.ros.dds_backend import DdsBackend
from pierlio.ros.wire import pad4

pytestmark = pytest.mark.netns
REPO = Path(__file__).resolve().parents[2]
SEEDS = (11, 12, 13)


def test_every_type_crosses_to_another_process_and_back() -> None:
    peer = subprocess.Popen(
        [sys.executable, "-m", "tests.ros.peer", str(len(SEEDS))],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert peer.stdout is not None
        assert peer.stdout.readline().strip() == "ready"
        echoed: dict[str, list[bytes]] = {t: [] for t in NODE_TYPES}
        with DdsBackend("origin") as node:
            for msgtype in NODE_TYPES:

                def keep(data: Any, into: list[bytes] = echoed[msgtype]) -> None:
                    into.append(bytes(data))

                node.subscription("/echo" + topic_of(msgtype), msgtype, DEFAULT_QOS, keep, raw=True)
            publishers = [node.publisher(topic_of(t), t, DEFAULT_QOS) for t in NODE_TYPES]
            wait_matched(publishers, timeout_s=10.0)
            for seed in SEEDS:
                for publisher in publishers:
                    publisher.publish(message(publisher.msgtype, seed))
            assert spin_until([node], lambda: all(len(v) == len(SEEDS) for v in echoed.values()), 15.0)
        out, err = peer.communicate(timeout=20)
    finally:
        if peer.poll() is None:
            peer.kill()
            peer.wait()
    assert peer.returncode == 0, err
    at_peer = json.loads(out.strip().splitlines()[-1])
    for msgtype in NODE_TYPES:
        expected = [pad4(cdr(message(msgtype, s), msgtype)) for s in SEEDS]
        assert [bytes.fromhex(h) for h in at_peer[msgtype]] == expected, f"{msgtype} as the peer received it"
        assert echoed[msgtype] == expected, f"{msgtype} as it came back"
