"""Velodyne VLP-16 (and Puck Hi-Res): packets <-> points, sweeps, position packets, and packet sources.

Typical use::

    from pierlio.drivers.vlp16 import open_source, decode_datagrams
    result = decode_datagrams(open_source("capture.pcap"), cut_angle_deg=0.0)
    last = [s for s in result.scans if s.complete][-1].cloud   # a PointCloud in the sensor frame
"""

from __future__ import annotations

from pierlio.drivers.vlp16.calibration import Calibration, default_calibration, load_calibration
from pierlio.drivers.vlp16.decode import DecodedPoints, decode_packets, stack_payloads
from pierlio.drivers.vlp16.encode import Firings, encode_packets, unpack_firings
from pierlio.drivers.vlp16.packet import Datagram, Model, ReturnMode, ReturnType
from pierlio.drivers.vlp16.position import PositionPacket, decode_position, encode_position
from pierlio.drivers.vlp16.scans import Scan, ScanAssembler
from pierlio.drivers.vlp16.sources import DecodeResult, decode_datagrams, open_source

__all__ = [
    "Calibration",
    "Datagram",
    "DecodeResult",
    "DecodedPoints",
    "Firings",
    "Model",
    "PositionPacket",
    "ReturnMode",
    "ReturnType",
    "Scan",
    "ScanAssembler",
    "decode_datagrams",
    "decode_packets",
    "decode_position",
    "default_calibration",
    "encode_packets",
    "encode_position",
    "load_calibration",
    "open_source",
    "stack_payloads",
    "unpack_firings",
]
