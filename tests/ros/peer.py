"""A second process for the two-process tests: ``python -m tests.ros.peer COUNT``.

It subscribes (raw, reliable) to the test topic of every node type, prints ``ready`` once its readers
exist, echoes every payload it receives back on ``/echo`` + topic (as serialized bytes, unchanged), and when
it has COUNT messages of every type prints one JSON line {msgtype: [payload hex, ...]} and exits.
"""

from __future__ import annotations

import json
import sys
import time
from typing import Any

from pierlio.ros.dds_backend import DdsBackend
from pierlio.ros.interface import DEFAULT_QOS
from tests.ros.messages import NODE_TYPES, topic_of

TIMEOUT_S = 20.0


def main(count: int) -> int:
    received: dict[str, list[str]] = {t: [] for t in NODE_TYPES}
    with DdsBackend("peer") as node:
        echoes = {t: node.publisher("/echo" + topic_of(t), t, DEFAULT_QOS) for t in NODE_TYPES}

        def handler(msgtype: str) -> Any:
            def on_payload(data: bytes) -> None:
                received[msgtype].append(bytes(data).hex())
                echoes[msgtype].publish_serialized(data)

            return on_payload

        for msgtype in NODE_TYPES:
            node.subscription(topic_of(msgtype), msgtype, DEFAULT_QOS, handler(msgtype), raw=True)
        print("ready", flush=True)
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline and any(len(v) < count for v in received.values()):
            node.spin_once(0.05)
        for publisher in echoes.values():
            publisher.wait_for_all_acked(2.0)
    print(json.dumps(received), flush=True)
    return 0 if all(len(v) >= count for v in received.values()) else 1


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1])))
