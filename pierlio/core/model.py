"""Strict, immutable parameter models and the YAML loader that validates them.

A typo in a config key must be an error that names the key, never a silently ignored default; so every
parameter model forbids extra keys and is frozen once built.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

from pierlio.core.errors import ConfigError

M = TypeVar("M", bound=BaseModel)


class StrictModel(BaseModel):
    """Base for every parameter model: unknown keys are refused and instances are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


def describe_validation_error(err: ValidationError, source: str) -> str:
    """One line naming the offending key path and what is wrong with it (an unknown key first: a typo also
    makes the intended key look missing, and the typo is what the user must see)."""
    errors = sorted(err.errors(), key=lambda e: e["type"] != "extra_forbidden")
    first = errors[0]
    where = ".".join(str(part) for part in first["loc"]) or "<root>"
    more = f" (and {err.error_count() - 1} more)" if err.error_count() > 1 else ""
    if first["type"] == "extra_forbidden":
        return f"{source}: unknown key '{where}'{more}"
    return f"{source}: '{where}': {first['msg']}{more}"


def validate_mapping(model: type[M], data: Any, source: str) -> M:
    """Build ``model`` from a mapping, turning pydantic's report into a one-line ConfigError."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise ConfigError(describe_validation_error(err, source)) from err


def read_yaml(path: Path) -> Any:
    """Parse a YAML file; a missing or malformed file is a ConfigError naming it."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"{path}: cannot read config: {err.strerror or err}") from err
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{at}") from err


def load_model(model: type[M], path: Path) -> M:
    """Read ``path`` as YAML and validate it against ``model``."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of keys at the top level")
    return validate_mapping(model, data, str(path))
