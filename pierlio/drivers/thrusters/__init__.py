"""The thruster link: PC <-> M5Stack microcontroller <-> four Blue Robotics T200 ESCs.

``framing`` (CRC-16, COBS, stream splitting) and ``protocol`` (message layout) are pure byte code;
``firmware`` is the microcontroller's reference state machine and ``emulator`` runs it on a tty;
``shaping`` turns newtons into rate-limited pulse widths; ``link`` is the PC side, over any
``drivers.serial_port.ByteLink``. The wire format is specified in docs/thruster-link.md.
"""

from __future__ import annotations

from pierlio.drivers.thrusters.firmware import Firmware, FirmwareConfig
from pierlio.drivers.thrusters.link import LinkConfig, ThrusterLink
from pierlio.drivers.thrusters.protocol import Command, Control, FrameType, LinkState, Telemetry
from pierlio.drivers.thrusters.shaping import PwmShaper, ShapingConfig

__all__ = [
    "Command",
    "Control",
    "Firmware",
    "FirmwareConfig",
    "FrameType",
    "LinkConfig",
    "LinkState",
    "PwmShaper",
    "ShapingConfig",
    "Telemetry",
    "ThrusterLink",
]
