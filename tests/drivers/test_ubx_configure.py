"""Configuring the receiver over real serial (pyserial on a pseudo-terminal) against the emulator."""

from __future__ import annotations

import itertools
import os
import time
import tty
from collections.abc import Iterator
from pathlib import Path

import pytest

from pierlio.core.errors import ConfigError, DriverError, ProtocolError, TransportError
from pierlio.core.model import validate_mapping
from pierlio.drivers.serial_port import SerialPort
from pierlio.drivers.types import FixQuality
from pierlio.drivers.ubx.config import UbxReceiverConfig, configure_steps
from pierlio.drivers.ubx.configure import configure
from pierlio.drivers.ubx.decode import UbxFix
from pierlio.drivers.ubx.emulator import ReceiverEmulator
from pierlio.drivers.ubx.fixes import UbxFixReader

FAST = 0.3  # ACK timeout in tests; the emulator answers within milliseconds, this leaves room for load


@pytest.fixture
def pty_pair() -> Iterator[tuple[int, str]]:
    """(master fd for the emulator, slave path for pyserial), in raw mode so no byte is translated."""
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        yield master, os.ttyname(slave)
    finally:
        os.close(master)
        os.close(slave)


def test_configure_then_stream_fixes(pty_pair: tuple[int, str]) -> None:
    master, path = pty_pair
    config = UbxReceiverConfig(meas_rate_hz=5.0, dyn_model="sea", port="UART1")
    with ReceiverEmulator(master, speedup=10.0) as emu, SerialPort(path, 38_400) as link:
        report = configure(link, configure_steps(config), timeout_s=FAST, retries=2)
        reader = UbxFixReader()
        fixes: list[UbxFix] = []
        deadline = time.monotonic() + 5.0
        while len(fixes) < 10 and time.monotonic() < deadline:
            fixes += reader.feed(link.read(0.05))
    assert [s.attempts for s in report.steps] == [1] * 7
    assert emu.settings["CFG_RATE_MEAS"] == 200
    assert emu.settings["CFG_NAVSPG_DYNMODEL"] == 5
    assert emu.settings["CFG_MSGOUT_UBX_NAV_COV_UART1"] == 1
    assert emu.settings["CFG_MSGOUT_UBX_NAV_SAT_UART1"] == 5
    assert len(fixes) >= 10
    assert all(f.fix.quality is FixQuality.RTK_FIXED and f.cov_source == "NAV-COV" for f in fixes)
    assert reader.stats.ubx_messages >= 40
    itows = [f.itow_ms for f in fixes]
    assert all(b - a == 200 for a, b in itertools.pairwise(itows))


def test_nak_stops_at_the_refused_step(pty_pair: tuple[int, str]) -> None:
    master, path = pty_pair
    with (
        ReceiverEmulator(master, nak_keys={"CFG_NAVSPG_DYNMODEL"}) as emu,
        SerialPort(path, 38_400) as link,
        pytest.raises(ProtocolError, match=r"dynamic model 'sea'.*ACK-NAK"),
    ):
        configure(link, configure_steps(UbxReceiverConfig()), timeout_s=FAST, retries=3)
    assert (emu.valsets, emu.acks, emu.naks) == (2, 1, 1)  # a NAK is not retried
    assert "CFG_NAVSPG_DYNMODEL" not in emu.settings


def test_dropped_replies_are_retried(pty_pair: tuple[int, str]) -> None:
    master, path = pty_pair
    steps = configure_steps(UbxReceiverConfig(messages={"NAV-PVT": 1}))
    with ReceiverEmulator(master, drop_replies=2) as emu, SerialPort(path, 38_400) as link:
        report = configure(link, steps, timeout_s=FAST, retries=2)
    assert [s.attempts for s in report.steps] == [3, 1, 1]
    assert report.resends == 2
    assert emu.dropped_replies == 2 and emu.valsets == 5


def test_silent_receiver_gives_up_after_bounded_retries(pty_pair: tuple[int, str]) -> None:
    master, path = pty_pair
    with ReceiverEmulator(master, drop_replies=100) as emu, SerialPort(path, 38_400) as link:
        started = time.monotonic()
        with pytest.raises(DriverError, match=r"no ACK for measurement rate .* after 2 attempts"):
            configure(link, configure_steps(UbxReceiverConfig()), timeout_s=FAST, retries=1)
        elapsed = time.monotonic() - started
    assert emu.valsets == 2
    assert 2 * FAST <= elapsed < 2 * FAST + 1.0


def test_missing_port_is_a_transport_error(tmp_path: Path) -> None:
    with pytest.raises(TransportError, match="cannot open serial port"):
        SerialPort(str(tmp_path / "no-such-tty"), 38_400)


def test_config_model_refuses_typos_and_unknown_messages() -> None:
    with pytest.raises(ConfigError, match="unknown key 'dynmodel'"):
        validate_mapping(UbxReceiverConfig, {"dynmodel": "sea"}, "gnss.yaml")
    with pytest.raises(ConfigError, match="NAV-FOO"):
        validate_mapping(UbxReceiverConfig, {"messages": {"NAV-FOO": 1}}, "gnss.yaml")
    with pytest.raises(ConfigError, match="dyn_model"):
        validate_mapping(UbxReceiverConfig, {"dyn_model": "submarine"}, "gnss.yaml")
    usb = UbxReceiverConfig(port="USB", meas_rate_hz=8.0, layers=("ram", "bbr"))
    names = [s.name for s in configure_steps(usb)]
    assert names[0] == "measurement rate 8 Hz" and "NAV-PVT output on USB every 1" in names
    assert usb.meas_period_ms == 125 and usb.layer_mask == 3
