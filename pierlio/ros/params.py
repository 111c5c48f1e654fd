"""ROS 2 parameter files (``node_name: ros__parameters: {...}``) read into the flat names a node sees.

The format is rcl's: top-level keys name nodes (``name``, ``/name``, ``/ns/name``, ``/**`` for every node,
``/**/name`` for a name in any namespace); each holds ``ros__parameters``. Nested mappings become dotted names
(``group.key``), as ROS 2 declares them. Values are what a ROS 2 parameter can hold: bool, int, float, string
or a list of one of those. Sections that match are applied in file order, later ones winning.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pierlio.core.errors import ConfigError
from pierlio.core.model import read_yaml
from pierlio.ros.interface import ParameterValue, validate_namespace, validate_node_name

PARAMS_KEY = "ros__parameters"


def load_parameter_file(path: Path, node_name: str, namespace: str = "/") -> dict[str, ParameterValue]:
    """The parameters ``path`` gives the node ``namespace``/``node_name``; a file without a section for it
    is an error (a misnamed section would otherwise silently leave every parameter at its default)."""
    data = read_yaml(path)
    return parameters_for_node(data, node_name, namespace, str(path))


def parameters_for_node(data: Any, node_name: str, namespace: str, source: str) -> dict[str, ParameterValue]:
    validate_node_name(node_name)
    validate_namespace(namespace)
    if not isinstance(data, dict) or not data:
        raise ConfigError(f"{source}: expected a mapping of node names to '{PARAMS_KEY}'")
    out: dict[str, ParameterValue] = {}
    matched = False
    for key, section in data.items():
        if not isinstance(key, str) or not _matches(key, node_name, namespace):
            continue
        if not isinstance(section, dict) or set(section) != {PARAMS_KEY}:
            raise ConfigError(f"{source}: section '{key}' must hold exactly one key, '{PARAMS_KEY}'")
        params = section[PARAMS_KEY]
        if params is None:
            params = {}
        if not isinstance(params, dict):
            raise ConfigError(f"{source}: '{key}.{PARAMS_KEY}' must be a mapping")
        out.update(flatten(params, f"{source}: {key}.{PARAMS_KEY}"))
        matched = True
    if not matched:
        full = namespace.rstrip("/") + "/" + node_name
        raise ConfigError(f"{source}: no section for node {full} (sections: {', '.join(map(str, data))})")
    return out


def _matches(key: str, node_name: str, namespace: str) -> bool:
    full = namespace.rstrip("/") + "/" + node_name
    if key in ("/**", full, "/**/" + node_name):
        return True
    return namespace == "/" and key == node_name


def flatten(params: dict[Any, Any], where: str, prefix: str = "") -> dict[str, ParameterValue]:
    """Nested mappings to dotted names, each value checked to be a ROS 2 parameter value."""
    out: dict[str, ParameterValue] = {}
    for key, value in params.items():
        if not isinstance(key, str) or not key or "." in key:
            raise ConfigError(f"{where}: parameter key {key!r} must be a non-empty string without '.'")
        name = prefix + key
        if isinstance(value, dict):
            out.update(flatten(value, where, name + "."))
        else:
            out[name] = check_value(value, f"{where}: {name}")
    return out


def check_value(value: Any, where: str) -> ParameterValue:
    """A bool, int, float, str or a homogeneous list of one of those (ints may join a list of floats)."""
    if isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        if math.isnan(value):
            raise ConfigError(f"{where}: NaN is not a usable parameter value")
        return value
    if isinstance(value, list):
        return _check_list(value, where)
    raise ConfigError(f"{where}: {type(value).__name__} is not a ROS 2 parameter type (bool, int, float, str, list)")


def _check_list(value: list[Any], where: str) -> ParameterValue:
    if not value:
        raise ConfigError(f"{where}: an empty list has no ROS 2 parameter type; give at least one element")
    kinds = {type(v) for v in value}
    if kinds <= {bool} or kinds <= {str}:
        return list(value)
    if kinds <= {int}:
        return [int(v) for v in value]
    if kinds <= {int, float} and bool not in kinds:
        floats = [float(v) for v in value]
        if any(math.isnan(v) for v in floats):
            raise ConfigError(f"{where}: NaN is not a usable parameter value")
        return floats
    names = ", ".join(sorted(k.__name__ for k in kinds))
    raise ConfigError(f"{where}: a list parameter must hold one type, not a mix of {names}")
