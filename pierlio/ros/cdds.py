"""The few cyclonedds entry points the DDS backend uses, imported in one place so that its absence is one
clear error, and the raw-payload calls (below the typed DataWriter/DataReader API) are named once.

cyclonedds' ``DataWriter.write`` serializes an IdlStruct instance and hands the bytes to ``ddspy_write``;
``DataReader.take`` gets bytes from ``ddspy_take`` and deserializes them. The backend calls those two
functions itself, with the CDR bytes rosbags produces and consumes, so the payload on the wire is exactly
rosbags' serialization and no per-field conversion runs in Python.
"""

from __future__ import annotations

import importlib
from typing import Any

from pierlio.core.errors import TransportError

INSTALL_HINT = "pip install 'cyclonedds>=11.0.1,<12'"
DDS_INFINITY = 2**63 - 1  # dds_duration_t's "infinite"
_TAKE_ALL_MASK: int | None = None


def require() -> None:
    """Raise a TransportError naming the package when cyclonedds cannot be imported."""
    try:
        importlib.import_module("cyclonedds.domain")
    except ImportError as err:
        raise TransportError(f"the DDS backend needs the cyclonedds Python package ({INSTALL_HINT}): {err}") from err


def _clayer() -> Any:
    return importlib.import_module("cyclonedds._clayer")


def write_raw(writer: Any, payload: bytes) -> None:
    """Write one serialized sample (encapsulation header included, padded to 4 bytes) on a DataWriter."""
    ret = _clayer().ddspy_write(writer._ref, payload)
    if ret < 0:
        raise TransportError(f"DDS write failed on {writer.topic.name}: return code {ret}")


def take_raw(reader: Any, max_samples: int) -> list[tuple[bytes, Any]]:
    """Take up to ``max_samples`` (serialized payload, SampleInfo) pairs from a DataReader, valid or not."""
    ret = _clayer().ddspy_take(reader._ref, take_all_mask(), max_samples)
    if isinstance(ret, int):
        raise TransportError(f"DDS take failed on {reader.topic.name}: return code {ret}")
    return list(ret)


def take_all_mask() -> int:
    """Every sample, whatever its sample, view and instance state."""
    global _TAKE_ALL_MASK
    if _TAKE_ALL_MASK is None:
        core = importlib.import_module("cyclonedds.core")
        _TAKE_ALL_MASK = int(core.SampleState.Any | core.ViewState.Any | core.InstanceState.Any)
    return _TAKE_ALL_MASK


def delete(entity: Any) -> None:
    """Delete a DDS entity now rather than whenever Python collects it (cyclonedds deletes in ``__del__``,
    which is idempotent), so that peers see readers, writers and the participant leave at shutdown."""
    entity.__del__()
