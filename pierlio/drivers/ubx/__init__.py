"""u-blox ZED-F9P over UBX: stream reading, epoch grouping, fixes, configuration, serial link, emulator.

pyubx2 does UBX checksums, field parsing and message building; this package maps messages to the
project's GnssFix, keeps transports apart from decoding, and never loses a good message after a bad one.
"""

from pierlio.drivers.ubx.decode import UbxFix, classify, fix_from_epoch
from pierlio.drivers.ubx.fixes import UbxDecodeResult, UbxFixReader, decode_ubx_bytes
from pierlio.drivers.ubx.stream import StreamStats, UbxStreamReader

__all__ = [
    "StreamStats",
    "UbxDecodeResult",
    "UbxFix",
    "UbxFixReader",
    "UbxStreamReader",
    "classify",
    "decode_ubx_bytes",
    "fix_from_epoch",
]
