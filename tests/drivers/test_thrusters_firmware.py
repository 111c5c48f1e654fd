"""The reference firmware as a pure state machine, with a hand-driven clock (no threads, no tty)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from pierlio.drivers.thrusters.firmware import Firmware, FirmwareConfig, next_state
from pierlio.drivers.thrusters.protocol import (
    Command,
    Control,
    FrameType,
    LinkState,
    Message,
    MessageDecoder,
    Telemetry,
    TelemetryFlag,
    encode,
)

MS = 1_000_000
NEUTRAL = (1500, 1500, 1500, 1500)


def replies(fw: Firmware, msgs: list[Message], now_ns: int) -> list[Telemetry]:
    out = MessageDecoder().feed(fw.receive(b"".join(encode(m) for m in msgs), now_ns))
    return [m for m in out if isinstance(m, Telemetry)]


def armed_firmware(**cfg: int) -> Firmware:
    fw = Firmware(FirmwareConfig(**cfg), boot_ns=0)
    replies(fw, [Control(1, FrameType.ARM)], 0)
    assert fw.state is LinkState.ARMED
    return fw


def test_control_frames_are_acknowledged_with_telemetry() -> None:
    fw = Firmware(FirmwareConfig(supply_mv=15900), boot_ns=0)
    (t,) = replies(fw, [Control(41, FrameType.ARM)], 5 * MS)
    assert (t.state, t.ack_seq, t.supply_v, t.uptime_ms) == (LinkState.ARMED, 41, 15.9, 5)


def test_command_ignored_unless_armed() -> None:
    fw = Firmware(FirmwareConfig(), boot_ns=0)
    replies(fw, [Command(1, (1700, 1700, 1700, 1700))], 0)
    assert fw.pwm_out_us == NEUTRAL


def test_repeated_arm_does_not_feed_the_watchdog() -> None:
    fw = armed_firmware(watchdog_timeout_ns=50 * MS)
    replies(fw, [Command(2, (1600, 1600, 1600, 1600))], 10 * MS)
    for i, t in enumerate(range(20, 100, 10)):
        replies(fw, [Control(3 + i, FrameType.ARM), Control(100 + i, FrameType.HEARTBEAT)], t * MS)
    fw.tick(100 * MS)
    assert fw.state is LinkState.WATCHDOG_TRIPPED
    assert fw.pwm_out_us == NEUTRAL


def test_stale_estop_is_still_honoured_but_stale_arm_is_not() -> None:
    fw = armed_firmware()
    replies(fw, [Command(10, (1600,) * 4)], MS)
    (t,) = replies(fw, [Control(3, FrameType.ESTOP)], 2 * MS)  # 3 is older than 10
    assert t.state is LinkState.ESTOPPED and t.stale_count == 1
    replies(fw, [Control(11, FrameType.CLEAR_ESTOP)], 3 * MS)
    replies(fw, [Control(5, FrameType.ARM)], 4 * MS)
    assert fw.state is LinkState.DISARMED and fw.stale_count == 2


def test_telemetry_from_the_pc_side_counts_as_bad() -> None:
    fw = Firmware(FirmwareConfig(), boot_ns=0)
    tel = Telemetry(0, LinkState.ARMED, TelemetryFlag.NONE, 0, NEUTRAL, 0, 0, 0, 0, 0)
    replies(fw, [tel, Control(1, FrameType.ARM)], 0)
    assert fw.bad_frame_count == 1 and fw.state is LinkState.ARMED


def test_periodic_telemetry_rate() -> None:
    fw = Firmware(FirmwareConfig(telemetry_period_ns=50 * MS), boot_ns=0)
    sent = sum(1 for t in range(0, 1000 * MS, MS) if fw.tick(t))
    assert sent == 20


kinds = st.sampled_from([FrameType.ARM, FrameType.DISARM, FrameType.ESTOP, FrameType.CLEAR_ESTOP, FrameType.HEARTBEAT])


@settings(max_examples=200)
@given(st.lists(kinds, max_size=12), kinds)
def test_estop_latches_until_clear_and_clear_never_arms(before: list[FrameType], after: FrameType) -> None:
    state = LinkState.DISARMED
    for k in [*before, FrameType.ESTOP]:
        state = next_state(state, k)
    assert state is LinkState.ESTOPPED
    nxt = next_state(state, after)
    assert nxt is (LinkState.DISARMED if after is FrameType.CLEAR_ESTOP else LinkState.ESTOPPED)


@settings(max_examples=100)
@given(st.lists(st.tuples(st.integers(0, 0xFFFF), st.integers(0, 3000)), min_size=1, max_size=20))
def test_outputs_always_within_limits(cmds: list[tuple[int, int]]) -> None:
    fw = armed_firmware()
    clamped = 0
    for i, (seq_step, pwm) in enumerate(cmds):
        replies(fw, [Command((2 + i) & 0xFFFF, (pwm, 3000 - pwm, 1500, seq_step % 2200))], MS * (i + 1))
        assert all(1100 <= p <= 1900 for p in fw.pwm_out_us)
        clamped += sum(not 1100 <= p <= 1900 for p in (pwm, 3000 - pwm, 1500, seq_step % 2200))
    assert fw.clamped_count == clamped
