"""ROS 2's conventions on DDS, as rmw_cyclonedds_cpp and rmw_fastrtps_cpp (Jazzy) apply them.

- A ROS topic ``/a/b`` is the DDS topic ``rt/a/b`` (services would be rq/ rr/; not used here).
- A message is serialized as XCDR1 little endian after the 4-byte encapsulation header 00 01 00 00
  (CDR_LE); rosbags' ``serialize_cdr`` writes exactly that, header included. rmw_cyclonedds pads its
  serialized samples with zero bytes to a multiple of 4 (and cyclonedds' own writer does the same), which
  every ROS 2 deserializer and rosbags accept; the payload here is padded the same way.
- Every reader and writer announces ``typehash=RIHS01_<sha256>;`` in its USER_DATA (REP-2011); the
  participant announces ``enclave=/;`` (without it rmw_dds_common's graph ignores the participant).
"""

from __future__ import annotations

from functools import lru_cache

from rosbags.typesys.store import Typestore

from pierlio.core.errors import TransportError

TOPIC_PREFIX = "rt"
CDR_LE_HEADER = b"\x00\x01\x00\x00"
_CDR_BE = b"\x00\x00"
_CDR_LE = b"\x00\x01"


def dds_topic_name(ros_topic: str) -> str:
    """``/imu/data`` -> ``rt/imu/data`` (a fully qualified ROS name is expected)."""
    if not ros_topic.startswith("/"):
        raise TransportError(f"'{ros_topic}' is not a fully qualified ROS topic name")
    return TOPIC_PREFIX + ros_topic


def pad4(data: bytes | memoryview) -> bytes:
    """The payload padded with zero bytes to a multiple of 4, as rmw_cyclonedds puts it on the wire."""
    raw = bytes(data)
    return raw + b"\x00" * (-len(raw) % 4)


def serialize(msg: object, msgtype: str, store: Typestore) -> bytes:
    """The wire payload of a message object: rosbags' CDR (little endian, header included), padded."""
    actual = getattr(msg, "__msgtype__", None)
    if actual != msgtype:
        raise TransportError(f"cannot send a {actual or type(msg).__name__} as {msgtype}")
    try:
        return pad4(store.serialize_cdr(msg, msgtype, little_endian=True))
    except Exception as err:  # rosbags raises struct, attribute and type errors on a malformed object
        raise TransportError(f"cannot serialize {msgtype}: {type(err).__name__}: {err}") from err


def normalize_serialized(data: bytes | memoryview, msgtype: str, store: Typestore) -> bytes:
    """An already serialized message as the wire payload: little endian CDR kept as is (padded); a big
    endian one is rewritten little endian, because rmw_cyclonedds' deserializer assumes little endian."""
    head = bytes(data[:2])
    if head == _CDR_LE:
        return pad4(data)
    if head == _CDR_BE:
        return serialize(deserialize(data, msgtype, store), msgtype, store)
    raise TransportError(f"{msgtype}: not CDR (encapsulation header {bytes(data[:4]).hex() or 'missing'})")


def deserialize(data: bytes | memoryview, msgtype: str, store: Typestore) -> object:
    """A received payload as a message object; anything that is not valid CDR of ``msgtype`` raises."""
    try:
        return store.deserialize_cdr(bytes(data), msgtype)
    except Exception as err:  # rosbags' SerdeError, struct and unicode errors
        raise TransportError(f"malformed {msgtype}: {type(err).__name__}: {err}") from err


@lru_cache(maxsize=256)
def _type_hash(msgtype: str, store: Typestore) -> str:
    return str(store.hash_rihs01(msgtype))


def type_hash(msgtype: str, store: Typestore) -> str:
    """REP-2011's RIHS01 hash of ``msgtype`` (what Jazzy's rmw layers put in USER_DATA)."""
    try:
        return _type_hash(msgtype, store)
    except Exception as err:  # rosbags raises on a type it cannot describe
        raise TransportError(f"cannot compute the RIHS01 type hash of {msgtype}: {err}") from err


def endpoint_user_data(msgtype: str, store: Typestore) -> bytes:
    return f"typehash={type_hash(msgtype, store)};".encode("ascii")


def participant_user_data(enclave: str = "/") -> bytes:
    return f"enclave={enclave};".encode("ascii")


def parse_user_data(data: bytes) -> dict[str, str]:
    """``key=value;key=value;`` (rmw's USER_DATA format) as a mapping; malformed parts are skipped."""
    out = {}
    for part in data.decode("utf-8", "replace").split(";"):
        key, sep, value = part.partition("=")
        if sep and key:
            out[key] = value
    return out
