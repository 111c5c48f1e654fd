"""The project's exception root and one subclass per layer.

Every error a user can provoke (bad config, bad input bytes, a missing topic, an unknown scenario) is a
PierlioError. Lower layers' errors are wrapped with ``raise XError(...) from err`` so that the CLI can print
one line and exit 1 while the cause chain stays available to a debugger.
"""

from __future__ import annotations


class PierlioError(Exception):
    """Root of every error this project raises on purpose."""


class ConfigError(PierlioError):
    """A configuration file or value is missing, malformed or out of range."""


class DriverError(PierlioError):
    """Bytes could not be turned into measurements (or back), or a device did not answer."""


class ProtocolError(DriverError):
    """A device spoke something that is not its protocol (wrong model, NACK, bad framing)."""


class TransportError(DriverError):
    """A socket, serial port or file could not be opened, read or written."""


class NavError(PierlioError):
    """Guidance or control was given an impossible request (empty mission, degenerate segment)."""


class SimError(PierlioError):
    """A simulation was asked for something it cannot do (unknown case, unstable step)."""


class RecordingError(PierlioError):
    """A recording (bag, pcap, capture file) is missing, corrupt or lacks a needed topic."""
