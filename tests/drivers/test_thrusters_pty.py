"""Safety of the thruster link end to end: pyserial on a pseudo-terminal against the emulator, real timing.

Two kinds of PC side: the real ThrusterLink, and a raw port that writes hand-made frames, to show that the
firmware enforces each rule by itself (the PC would never send those frames).
"""

from __future__ import annotations

import itertools
import os
import time
import tty
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import pytest

from pierlio.core.errors import DriverError, TransportError
from pierlio.drivers.serial_port import SerialPort
from pierlio.drivers.thrusters.emulator import EmulatorThread
from pierlio.drivers.thrusters.firmware import FirmwareConfig
from pierlio.drivers.thrusters.link import LinkConfig, ThrusterLink
from pierlio.drivers.thrusters.protocol import (
    Command,
    Control,
    FrameType,
    LinkState,
    Message,
    MessageDecoder,
    Telemetry,
    encode,
)
from pierlio.drivers.types import ThrustCommand

MS = 1_000_000
NEUTRAL = (1500, 1500, 1500, 1500)
FAST = FirmwareConfig(watchdog_timeout_ns=1000 * MS, telemetry_period_ns=20 * MS, supply_mv=16000)


@contextmanager
def pty_pair() -> Iterator[tuple[int, str]]:
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no CR/LF translation before pyserial takes over
    try:
        yield master, os.ttyname(slave)
    finally:
        os.close(master)
        os.close(slave)


@contextmanager
def rig(fw: FirmwareConfig = FAST, cfg: LinkConfig | None = None) -> Iterator[tuple[ThrusterLink, EmulatorThread]]:
    with pty_pair() as (master, path), EmulatorThread(master, fw) as emu:
        link = ThrusterLink(SerialPort(path, 115_200), config=cfg)
        with link:
            yield link, emu


class RawPort:
    """Hand-made frames in, telemetry out: a PC that does not follow the rules."""

    def __init__(self, path: str) -> None:
        self.port = SerialPort(path, 115_200)
        self.decoder = MessageDecoder()

    def send(self, *msgs: Message) -> None:
        self.port.write(b"".join(encode(m) for m in msgs))

    def wait(self, pred: Callable[[Telemetry], bool], timeout_s: float = 1.0) -> Telemetry:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for m in self.decoder.feed(self.port.read(0.01)):
                if isinstance(m, Telemetry) and pred(m):
                    return m
        raise AssertionError("no matching telemetry")

    def sync(self, seq: int) -> Telemetry:
        """A HEARTBEAT with ``seq``; its acknowledgement reflects every frame sent before it."""
        self.send(Control(seq, FrameType.HEARTBEAT))
        return self.wait(lambda t: t.ack_seq == seq)


@contextmanager
def raw_rig(fw: FirmwareConfig = FAST) -> Iterator[tuple[RawPort, EmulatorThread]]:
    with pty_pair() as (master, path), EmulatorThread(master, fw) as emu:
        raw = RawPort(path)
        try:
            yield raw, emu
        finally:
            raw.port.close()


def forces(f: float) -> ThrustCommand:
    return ThrustCommand(time.monotonic_ns(), (f, f, -f, -f))


def drive(link: ThrusterLink, f: float, duration_s: float, period_s: float = 0.02) -> None:
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        link.command(forces(f))
        time.sleep(period_s)


def assert_thrust_only_when_armed(emu: EmulatorThread) -> None:
    for _, state, pwm in emu.history:
        assert pwm == NEUTRAL or state is LinkState.ARMED, (state, pwm)


def test_thrust_only_when_armed() -> None:
    with rig() as (link, emu):
        assert link.telemetry is not None and link.telemetry.state is LinkState.DISARMED
        with pytest.raises(DriverError, match="not armed"):
            link.command(forces(10.0))
        link.arm()
        drive(link, 10.0, 0.3)
        t = link.wait_telemetry(lambda t: t.pwm_out_us[0] > 1600)
        assert t.state is LinkState.ARMED and t.pwm_out_us[2] < 1400
        link.disarm()
        assert link.wait_telemetry(lambda t: t.pwm_out_us == NEUTRAL).state is LinkState.DISARMED
        with pytest.raises(DriverError, match="not armed"):
            link.command(forces(10.0))
    assert_thrust_only_when_armed(emu)


def test_firmware_ignores_commands_while_disarmed() -> None:
    with raw_rig() as (raw, emu):
        raw.send(Command(1, (1800, 1800, 1800, 1800)))
        assert raw.sync(2).pwm_out_us == NEUTRAL
    assert emu.history == []


def test_default_watchdog_trips_200ms_after_the_last_command() -> None:
    with rig(FirmwareConfig()) as (link, emu):  # the shipped default: 200 ms
        link.arm()
        drive(link, 15.0, 0.25)
        last_ns = time.monotonic_ns()
        link.command(forces(15.0))
        t = link.wait_telemetry(lambda t: t.state is LinkState.WATCHDOG_TRIPPED)
        assert t.pwm_out_us == NEUTRAL
        trip_ns = next(ns for ns, s, _ in emu.history if s is LinkState.WATCHDOG_TRIPPED)
        delay_ms = (trip_ns - last_ns) / MS
        assert 199.0 <= delay_ms <= 260.0, delay_ms  # heartbeats kept flowing all along: they do not feed it
        assert link.stats.heartbeats_sent >= 2
        assert not link.armed
        with pytest.raises(DriverError, match="WATCHDOG_TRIPPED"):
            link.command(forces(15.0))
        link.arm()  # a trip is cleared by arming again, deliberately
        drive(link, 15.0, 0.1)
        assert link.wait_telemetry(lambda t: t.pwm_out_us[0] > 1500).state is LinkState.ARMED
    assert_thrust_only_when_armed(emu)


def test_short_watchdog_when_the_controller_stalls_mid_run() -> None:
    fw = FirmwareConfig(watchdog_timeout_ns=60 * MS, telemetry_period_ns=10 * MS)
    with rig(fw) as (link, emu):
        link.arm()
        drive(link, 20.0, 0.2)
        time.sleep(0.1)
        assert link.wait_telemetry(lambda t: t.state is LinkState.WATCHDOG_TRIPPED).pwm_out_us == NEUTRAL
        assert emu.firmware.pwm_out_us == NEUTRAL


def test_estop_latches_and_clear_does_not_rearm() -> None:
    with rig() as (link, emu):
        link.arm()
        drive(link, 20.0, 0.15)
        assert link.estop().pwm_out_us == NEUTRAL
        assert not link.armed
        with pytest.raises(DriverError, match="ARM refused: microcontroller is ESTOPPED"):
            link.arm()
        link.disarm()  # disarming does not clear the e-stop either
        time.sleep(0.1)
        assert link.wait_telemetry(lambda t: True).state is LinkState.ESTOPPED
        assert link.clear_estop().state is LinkState.DISARMED
        time.sleep(0.1)
        assert link.wait_telemetry(lambda t: True).state is LinkState.DISARMED
        with pytest.raises(DriverError, match="not armed"):
            link.command(forces(5.0))
        link.arm()
        drive(link, 5.0, 0.1)
        assert link.wait_telemetry(lambda t: t.pwm_out_us[0] > 1500).state is LinkState.ARMED
    assert_thrust_only_when_armed(emu)


def test_firmware_clamps_out_of_range_pwm_and_counts() -> None:
    with raw_rig() as (raw, emu):
        raw.send(Control(1, FrameType.ARM), Command(2, (900, 2100, 1500, 1950)))
        t = raw.sync(3)
        assert t.pwm_out_us == (1100, 1900, 1500, 1900)
        assert t.clamped_count == 3
        raw.send(Command(4, (0, 65535, 1101, 1899)))
        assert raw.sync(5).clamped_count == 5
    assert all(1100 <= p <= 1900 for _, _, pwm in emu.history for p in pwm)


def test_bad_crc_is_dropped_and_counted_and_the_next_frame_acts() -> None:
    with raw_rig() as (raw, emu):
        raw.send(Control(1, FrameType.ARM))
        bad = bytearray(encode(Command(2, (1700, 1700, 1700, 1700))))
        bad[-2] ^= 0x01  # a CRC byte
        raw.port.write(bytes(bad) + encode(Command(3, (1600, 1600, 1600, 1600))))
        t = raw.sync(4)
        assert t.bad_frame_count == 1
        assert t.pwm_out_us == (1600, 1600, 1600, 1600)
        raw.port.write(b"\x13\x37junk\xff" * 20 + b"\x00")  # line noise
        assert raw.sync(5).bad_frame_count >= 2
    assert all(pwm != (1700,) * 4 for _, _, pwm in emu.history)


def test_stale_and_duplicate_sequence_numbers_are_ignored() -> None:
    with raw_rig() as (raw, _emu):
        raw.send(Control(10, FrameType.ARM), Command(11, (1600,) * 4))
        raw.send(Command(11, (1700,) * 4), Command(5, (1800,) * 4))  # duplicate, then stale
        t = raw.sync(12)
        assert (t.pwm_out_us, t.stale_count) == ((1600,) * 4, 2)
        raw.send(Control(12, FrameType.ARM), Control(7, FrameType.CLEAR_ESTOP))
        assert raw.sync(13).stale_count == 4


def test_pc_limits_clamp_and_slew_end_to_end() -> None:
    cfg = LinkConfig.model_validate({"shaping": {"slew_us_per_s": 1000.0}})
    with rig(cfg=cfg) as (link, emu):
        link.arm()
        first = link.command(ThrustCommand(time.monotonic_ns(), (500.0, -500.0, 0.0, 0.0)))
        assert first.forces_clamped == 2 and first.rate_limited
        for _ in range(30):
            time.sleep(0.02)
            link.command(ThrustCommand(time.monotonic_ns(), (500.0, -500.0, 0.0, 0.0)))
        assert link.stats.forces_clamped == 62
        assert first.voltage_v == 16.0  # the emulator measures 16.000 V
    outputs = [pwm[0] for _, _, pwm in emu.history]
    assert max(outputs) == 1900
    steps = [b - a for a, b in itertools.pairwise(outputs)]
    assert max(steps) <= 1000 * 0.1 + 1  # never more than the slew allows over the capped interval
    # 1500 -> 1900 us at 1000 us/s takes 0.4 s of wall time, however often the controller calls.
    t_arm = emu.history[0][0]
    t_full = next(ns for ns, _, pwm in emu.history if pwm[0] == 1900)
    assert (t_full - t_arm) / 1e9 >= 0.39


def test_pc_decoder_resyncs_after_junk_from_the_board() -> None:
    with rig() as (link, emu):
        before = link.stats.telemetry_frames
        emu.inject(b"\x01\x02\x03\xaa" * 30 + b"\x00\x09\x09")
        time.sleep(0.15)
        assert link.stats.telemetry_frames >= before + 3
        assert link.decoder.bad_frames >= 1
        link.arm()


def test_second_session_continues_the_sequence() -> None:
    with pty_pair() as (master, path), EmulatorThread(master, FAST) as emu:
        with ThrusterLink(SerialPort(path, 115_200)) as first:
            first.arm()
            first.disarm()
        with ThrusterLink(SerialPort(path, 115_200)) as second:
            second.arm()  # would be ignored as stale had the new session restarted at 0
            assert emu.firmware.stale_count == 0


def test_silent_board_is_a_clear_error() -> None:
    with pty_pair() as (_master, path):
        link = ThrusterLink(SerialPort(path, 115_200), config=LinkConfig(reply_timeout_ns=100 * MS))
        with pytest.raises(DriverError, match="first telemetry"):
            link.open()
        link.close()


def test_missing_port_is_a_transport_error() -> None:
    with pytest.raises(TransportError, match="cannot open serial port"):
        SerialPort("/dev/does-not-exist-pierlio", 115_200)
