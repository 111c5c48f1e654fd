"""The streaming reader: chunking, NMEA interleaving, corrupted frames and random garbage."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pierlio.drivers.ubx.stream import UbxStreamReader, nmea_sentence_ok, read_all
from pierlio.drivers.ubx.synth import boat_track, epoch_burst

RATES = {"NAV-PVT": 1, "NAV-HPPOSLLH": 1, "NAV-COV": 1, "NAV-SAT": 2, "NAV-EOE": 1}
GGA = b"$GPGGA,211921.00,4552.6515107,S,17030.0079656,E,1,00,0.77,27.55,M,5.124,M,,*77\r\n"


def frames(epochs: int = 3) -> list[bytes]:
    """Individual good UBX frames, in order, from a few synthetic epochs."""
    out: list[bytes] = []
    for i in range(epochs):
        msgs, _ = read_all(epoch_burst(boat_track(i, 200), RATES, i))
        out += [bytes(m.serialize()) for m in msgs]
    return out


FRAMES = frames()
assert len(FRAMES) == 14  # 3 epochs: PVT, HPPOSLLH, COV, EOE each, NAV-SAT on epochs 0 and 2


def feed_in_chunks(data: bytes, cuts: list[int]) -> tuple[list[bytes], UbxStreamReader]:
    reader = UbxStreamReader()
    found: list[bytes] = []
    start = 0
    for cut in sorted(c % (len(data) + 1) for c in cuts):
        found += [bytes(m.serialize()) for m in reader.feed(data[start:cut])]
        start = max(start, cut)
    found += [bytes(m.serialize()) for m in reader.feed(data[start:])]
    found += [bytes(m.serialize()) for m in reader.finish()]
    return found, reader


def is_subsequence(needles: list[bytes], haystack: list[bytes]) -> bool:
    it = iter(haystack)
    return all(any(n == h for h in it) for n in needles)


def test_clean_stream_in_any_chunking_is_exact() -> None:
    data = b"".join(FRAMES)
    for cuts in ([], list(range(0, len(data), 1)), list(range(0, len(data), 7))):
        found, reader = feed_in_chunks(data, cuts)
        assert found == FRAMES
        assert reader.stats.stray_bytes == 0 and reader.stats.checksum_errors == 0


def test_nmea_is_recognised_not_junk() -> None:
    data = GGA + FRAMES[0] + GGA + GGA + FRAMES[1]
    found, reader = feed_in_chunks(data, [5, 90, 91, 200])
    assert found == FRAMES[:2]
    assert reader.stats.nmea_sentences == 3
    assert reader.stats.stray_bytes == 0
    assert nmea_sentence_ok(GGA)
    assert not nmea_sentence_ok(GGA.replace(b"*77", b"*78"))


def test_bad_nmea_checksum_is_stray() -> None:
    bad = GGA.replace(b"*77", b"*78")
    msgs, stats = read_all(bad + FRAMES[0])
    assert len(msgs) == 1
    assert stats.nmea_sentences == 0 and stats.stray_bytes == len(bad)


def test_corrupted_length_does_not_swallow_the_next_messages() -> None:
    # The first frame claims 4000 bytes of payload: a trusting reader would eat every frame after it.
    victim = bytearray(FRAMES[0])
    victim[4:6] = (4000).to_bytes(2, "little")
    data = bytes(victim) + b"".join(FRAMES[1:])
    found, reader = feed_in_chunks(data, [])
    assert found == FRAMES[1:]
    assert reader.stats.truncated  # the bogus frame never completed before the end


def test_checksum_error_is_counted_and_skipped() -> None:
    bad = bytearray(FRAMES[0])
    bad[10] ^= 0xFF
    msgs, stats = read_all(bytes(bad) + FRAMES[1])
    assert [bytes(m.serialize()) for m in msgs] == [FRAMES[1]]
    assert stats.checksum_errors == 1
    assert stats.stray_bytes == len(bad)


def test_stream_ending_mid_message_keeps_everything_before() -> None:
    data = b"".join(FRAMES[:4]) + FRAMES[4][:-3]
    msgs, stats = read_all(data)
    assert [bytes(m.serialize()) for m in msgs] == FRAMES[:4]
    assert stats.truncated
    assert stats.ubx_bytes + stats.stray_bytes == len(data)


junk = st.lists(st.sampled_from([b"\xb5", b"b", b"\xb5b", b"$", b"\r\n", b"\x00", b"\x01\x07", b"*"]), max_size=12)
garbage = st.one_of(st.binary(max_size=40), junk.map(b"".join))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    gaps=st.lists(garbage, min_size=len(FRAMES) + 1, max_size=len(FRAMES) + 1),
    corrupt=st.sets(st.integers(0, len(FRAMES) - 1), max_size=4),
    flip_at=st.integers(0, 10_000),
    cuts=st.lists(st.integers(0, 10_000), max_size=8),
)
def test_garbage_never_loses_an_untouched_message(
    gaps: list[bytes], corrupt: set[int], flip_at: int, cuts: list[int]
) -> None:
    pieces = []
    untouched = []
    for k, frame in enumerate(FRAMES):
        pieces.append(gaps[k])
        if k in corrupt:
            bad = bytearray(frame)
            bad[flip_at % len(bad)] ^= 0x5A
            pieces.append(bytes(bad))
        else:
            pieces.append(frame)
            untouched.append(frame)
    pieces.append(gaps[-1])
    data = b"".join(pieces)
    found, reader = feed_in_chunks(data, cuts)
    assert is_subsequence(untouched, found)
    s = reader.stats
    assert s.ubx_bytes + s.nmea_bytes + s.stray_bytes == len(data)
    assert reader.pending_bytes == 0
