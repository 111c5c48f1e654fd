"""cyclonedds IDL types built from the rosbags message definitions, named as ROS 2 names them on DDS.

rosidl turns ``sensor_msgs/msg/Imu`` into the IDL struct ``sensor_msgs::msg::dds_::Imu_``: ``T[N]`` an
array, ``T[]`` / ``T[<=N]`` (bounded) sequences, ``string<=N`` a bounded string, structs final (XCDR1, no
member headers). ``byte`` and ``char`` are both uint8 here, as rmw_cyclonedds_cpp describes them in the
XTypes type information it builds for ROS types (its dyntype.cpp), so that a Cyclone peer that compares type
information finds ours identical. The DDS topic thus carries the type name ROS 2 matches on and type
information that describes the payload. These types are used for topic creation only: payloads are
rosbags' CDR bytes (cdds.py).
"""

from __future__ import annotations

import importlib
import threading
from typing import Any

from rosbags.typesys.store import Typestore

from pierlio.core.errors import TransportError

_LOCK = threading.Lock()
_CACHE: dict[tuple[int, str], tuple[Typestore, Any]] = {}  # the store is kept so that its id stays unique


def dds_type_name(msgtype: str) -> str:
    """``pkg/msg/Name`` -> ``pkg::msg::dds_::Name_`` (the name rmw implementations register)."""
    parts = msgtype.split("/")
    if len(parts) != 3 or not all(parts):
        raise TransportError(f"'{msgtype}' is not a ROS 2 message type name (pkg/msg/Name)")
    pkg, kind, name = parts
    return f"{pkg}::{kind}::dds_::{name}_"


def idl_struct(msgtype: str, store: Typestore) -> Any:
    """The IdlStruct class of ``msgtype`` (nested types made as needed); one class per store and type."""
    with _LOCK:
        return _build(msgtype, store)


def _build(msgtype: str, store: Typestore) -> Any:
    key = (id(store), msgtype)
    cached = _CACHE.get(key)
    if cached is not None:
        return cached[1]
    if msgtype not in store.fielddefs:
        raise TransportError(f"message type {msgtype} is not in the ROS 2 type store")
    idl = importlib.import_module("cyclonedds.idl")
    _, fields = store.fielddefs[msgtype]
    annotations = {name: _field_type(node, store) for name, node in fields}
    cls = idl.make_idl_struct(msgtype.rsplit("/", 1)[-1] + "_", dds_type_name(msgtype), annotations)
    _CACHE[key] = (store, cls)
    return cls


def _base_types() -> dict[str, Any]:
    t = importlib.import_module("cyclonedds.idl.types")
    return {
        "bool": bool,
        "byte": t.uint8,  # rosidl's IDL says octet; rmw_cyclonedds' type information says uint8
        "char": t.uint8,
        "int8": t.int8,
        "uint8": t.uint8,
        "int16": t.int16,
        "uint16": t.uint16,
        "int32": t.int32,
        "uint32": t.uint32,
        "int64": t.int64,
        "uint64": t.uint64,
        "float32": t.float32,
        "float64": t.float64,
        "string": str,
    }


def _field_type(node: tuple[Any, Any], store: Typestore) -> Any:
    t = importlib.import_module("cyclonedds.idl.types")
    kind, detail = node
    if kind.name == "BASE":
        name, bound = detail
        if name == "string" and bound:
            return t.bounded_str[bound]
        base = _base_types().get(name)
        if base is None:
            raise TransportError(f"ROS field type '{name}' has no IDL mapping here (wstring is not supported)")
        return base
    if kind.name == "NAME":
        return _build(detail, store)
    if kind.name == "ARRAY":
        sub, length = detail
        return t.array[_field_type(sub, store), length]
    if kind.name == "SEQUENCE":
        sub, bound = detail
        element = _field_type(sub, store)
        return t.sequence[element, bound] if bound else t.sequence[element]
    raise TransportError(f"unknown rosbags field node {kind!r}")
