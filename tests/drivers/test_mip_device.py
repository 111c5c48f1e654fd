"""Configure-then-stream end to end: the driver on a real pyserial port, the emulator on the pty master."""

from __future__ import annotations

import os
import time
import tty
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from pierlio.core.errors import DriverError, ProtocolError
from pierlio.drivers.mip import commands as cmd
from pierlio.drivers.mip.device import MipDevice, MipStreamConfig
from pierlio.drivers.mip.emulator import MipEmulator
from pierlio.drivers.mip.fields import FilterQuaternion, decode_packet, first_of
from pierlio.drivers.mip.imu import to_imu_sample
from pierlio.drivers.mip.packet import MipPacket
from pierlio.drivers.serial_port import SerialPort


@dataclass
class Rig:
    emulator: MipEmulator
    device: MipDevice


@pytest.fixture
def rig() -> Iterator[Rig]:
    master, slave = os.openpty()
    tty.setraw(slave)  # no line discipline: MIP is binary
    emulator = MipEmulator(master).start()
    link = SerialPort(os.ttyname(slave), 115_200)
    try:
        yield Rig(emulator, MipDevice(link, reply_timeout_s=0.2, retries=2))
    finally:
        emulator.stop()
        link.close()
        os.close(slave)
        os.close(master)


def _collect(device: MipDevice, seconds: float) -> list[MipPacket]:
    packets: list[MipPacket] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        packets += device.read_packets(0.05)
    return packets


def test_configure_then_stream(rig: Rig) -> None:
    config = MipStreamConfig(
        imu_rates_hz={0x04: 100.0, 0x05: 100.0, 0xD5: 100.0},
        filter_rates_hz={0x03: 50.0, 0xD5: 50.0},
    )
    setup = rig.device.configure(config)
    assert setup.device.model_name == "3DM-GX5-AHRS"
    assert setup.base_rates_hz == {0x80: 1000, 0x82: 500}
    assert setup.decimations == {0x80: {0x04: 10, 0x05: 10, 0xD5: 10}, 0x82: {0x03: 10, 0xD5: 10}}
    records = [decode_packet(p) for p in _collect(rig.device, 0.6)]
    samples = [s for s in (to_imu_sample(r) for r in records if r.descriptor_set == 0x80) if s]
    assert 40 <= len(samples) <= 80  # ~100 Hz for 0.6 s, with slack for a loaded machine
    stamps = np.array([s.stamp_ns for s in samples])
    assert set(np.diff(stamps).tolist()) == {10_000_000}  # device clock: exactly the decimated rate
    accel = np.linalg.norm([s.linear_acceleration_m_s2 for s in samples], axis=1)
    assert np.all(np.abs(accel - 9.80665) < 1.0)  # gravity plus a little heave
    gyro = np.array([s.angular_velocity_rad_s for s in samples])
    assert 0.01 < float(np.abs(gyro[:, 0]).max()) < 0.5  # rolling in waves: a few degrees per second
    quats = [q for r in records if (q := first_of(r, FilterQuaternion)) is not None]
    assert len(quats) >= 15
    assert all(abs(float(np.linalg.norm(q.quat_wxyz)) - 1.0) < 1e-5 for q in quats)
    assert rig.device.parser_stats.checksum_errors == 0
    assert rig.device.attempts_sent == 10  # idle, ping, info, 2 x (rate, format, enable), resume


def test_data_arriving_during_a_command_is_kept(rig: Rig) -> None:
    rig.device.configure(MipStreamConfig(imu_rates_hz={0x04: 100.0, 0x05: 100.0, 0xD5: 100.0}))
    time.sleep(0.1)
    rig.device.ping()  # reply interleaved with streaming data
    records = [decode_packet(p) for p in _collect(rig.device, 0.2)]
    stamps = [s.stamp_ns for s in map(to_imu_sample, records) if s is not None]
    assert len(stamps) > 20
    assert set(np.diff(stamps).tolist()) == {10_000_000}  # no gap: nothing dropped while pinging


def test_nack_is_reported_by_name_and_not_retried(rig: Rig) -> None:
    rig.emulator.nack(cmd.THREE_DM_SET, cmd.CMD_IMU_MESSAGE_FORMAT, cmd.NackCode.COMMAND_FAILED)
    with pytest.raises(ProtocolError, match=r"0x0C/0x08: NACK 4 \(command failed\)"):
        rig.device.set_message_format(0x80, {0x04: 100.0})
    assert rig.device.attempts_sent == 2  # base rate, then the format once


def test_unsupported_field_gets_invalid_parameter(rig: Rig) -> None:
    with pytest.raises(ProtocolError, match="invalid parameter"):
        rig.device.execute(cmd.message_format(0x80, {0x99: 1}))


def test_unknown_command_gets_unknown_command(rig: Rig) -> None:
    with pytest.raises(ProtocolError, match="unknown command"):
        rig.device.execute(cmd.Command(cmd.BASE_SET, 0x55))


def test_lost_reply_is_retried(rig: Rig) -> None:
    rig.emulator.drop_next_replies(cmd.BASE_SET, cmd.CMD_PING, 1)
    rig.device.ping()
    assert rig.emulator.replies_dropped == 1
    assert rig.device.attempts_sent == 2
    assert rig.emulator.commands_seen.count((cmd.BASE_SET, cmd.CMD_PING)) == 2


def test_silence_times_out_after_bounded_retries(rig: Rig) -> None:
    rig.emulator.drop_next_replies(cmd.BASE_SET, cmd.CMD_GET_DEVICE_INFO, 10)
    start = time.monotonic()
    with pytest.raises(DriverError, match=r"no reply to command 0x01/0x03 after 3 attempts"):
        rig.device.device_info()
    assert 0.55 < time.monotonic() - start < 2.0  # three waits of 0.2 s, no more
    assert rig.device.attempts_sent == 3


def test_rate_that_does_not_divide_the_base_rate_is_refused(rig: Rig) -> None:
    with pytest.raises(ProtocolError, match="does not divide the base rate 1000 Hz"):
        rig.device.set_message_format(0x80, {0x04: 300.0})
    with pytest.raises(ProtocolError, match="outside"):
        cmd.decimations(500, {0x03: 1000.0})
    assert cmd.decimations(1000, {0x04: 250.0, 0x05: 1.0}) == {0x04: 4, 0x05: 1000}


def test_serial_port_that_does_not_exist() -> None:
    with pytest.raises(DriverError, match="/dev/nonexistent-mip: cannot open serial port"):
        SerialPort("/dev/nonexistent-mip", 115_200)
