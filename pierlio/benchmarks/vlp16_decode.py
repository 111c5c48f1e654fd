"""Decode throughput of our VLP-16 decoder against velodyne-decoder (C++) on the same packets.

Run: ``python -m pierlio.benchmarks.vlp16_decode [BAG]``. Without a bag it uses the Nebula dual-return
recording beside the repository if present, otherwise synthetic dual-return packets. Prints packets/s for
both and the ratio (how many times slower we are); the goal is within 3x.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from pierlio.drivers.vlp16 import ReturnMode, decode_packets, encode_packets, open_source, stack_payloads

_DEFAULT_BAG = Path(__file__).resolve().parents[2].parent / "shared/data/vlp16/nebula-vlp16-dual/bag"
_REPEAT = 20


def _packets(bag: Path | None) -> tuple[np.ndarray, np.ndarray, str]:
    if bag is not None and bag.exists():
        datagrams = list(open_source(str(bag)))
        raw, _ = stack_payloads(dg.payload for dg in datagrams)
        return raw, np.array([dg.stamp_ns for dg in datagrams], dtype=np.int64), str(bag)
    rng = np.random.default_rng(0)
    n = 600
    distance = rng.uniform(0.5, 60.0, (n, 12, 32))
    azimuth = np.radians((np.arange(n * 6).repeat(2).reshape(n, 12) * 40 % 36000) / 100)
    raw = encode_packets(distance, rng.integers(0, 255, (n, 12, 32)), azimuth, ReturnMode.DUAL, np.arange(n) * 664)
    return raw, np.arange(n, dtype=np.int64) * 664_000, "synthetic dual-return packets"


def _best_rate(run: Callable[[], object], n_packets: int) -> float:
    best = float("inf")
    for _ in range(_REPEAT):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return n_packets / best


def main(argv: list[str]) -> int:
    bag = Path(argv[0]) if argv else _DEFAULT_BAG
    raw, stamps, what = _packets(bag)
    ours = _best_rate(lambda: decode_packets(raw, stamps), len(raw))
    print(f"packets: {len(raw)} from {what}")
    print(f"pierlio:          {ours:12,.0f} packets/s")
    try:
        import velodyne_decoder as vd
    except ImportError:
        print("velodyne-decoder not installed: no comparison")
        return 0
    vector = vd.PacketVector()
    for stamp, packet in zip(stamps, raw, strict=True):
        vector.append(vd.VelodynePacket(stamp / 1e9, packet.tobytes()))
    decoder = vd.ScanDecoder(vd.Config(model=vd.Model.VLP16))
    theirs = _best_rate(lambda: decoder.decode(vector), len(raw))
    print(f"velodyne-decoder: {theirs:12,.0f} packets/s")
    print(f"ratio (theirs / ours): {theirs / ours:.2f}x  (goal: <= 3x)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
