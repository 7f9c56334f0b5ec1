"""Typed reading of one YAML mapping, with errors that name the file and the field path.

Every config loader reads its mapping through a :class:`Fields`; it checks types, signs and unknown keys, and
raises :class:`~runtime.errors.ConfigError` with ``file: field.path: message (allowed ...)``.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from runtime.errors import ConfigError

_MISSING = object()


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML file that must hold one mapping."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(path, "", "file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(path, "", f"not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(path, "", f"expected a mapping of keys, got {_type_name(data)}")
    return data


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename, so a crash leaves old or new, never half."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a result file should read like any other
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _type_name(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


class Where:
    """A place inside a config file: the file and a field path such as ``obstacles[2].size``."""

    def __init__(self, source: str | Path | None, path: str = ""):
        self.source = source
        self.path = path

    def field(self, key: str | int) -> str:
        if isinstance(key, int):
            return f"{self.path}[{key}]"
        return f"{self.path}.{key}" if self.path else key

    def child(self, key: str | int) -> Where:
        return Where(self.source, self.field(key))

    def error(self, message: str, key: str | int | None = None) -> ConfigError:
        return ConfigError(self.source, self.path if key is None else self.field(key), message)


class Fields(Where):
    """A view of one mapping at a field path inside a file.

    Args:
        data: the mapping.
        source: the file it came from (for messages).
        path: the field path of ``data`` inside the file ("" for the top level).
    """

    def __init__(self, data: Any, source: str | Path | None, path: str = ""):
        super().__init__(source, path)
        if not isinstance(data, dict):
            raise self.error(f"expected a mapping, got {_type_name(data)}")
        self.data = data

    def check_keys(self, required: Iterable[str], optional: Iterable[str] = ()) -> None:
        """Reject unknown keys and missing required ones, listing the allowed keys."""
        required, optional = list(required), list(optional)
        allowed = required + optional
        for key in self.data:
            if key not in allowed:
                raise self.error(f"unknown key {key!r} (allowed: {', '.join(allowed)})", str(key))
        for key in required:
            if key not in self.data:
                raise self.error(f"missing required key (required: {', '.join(required)})", key)

    # -- scalars ---------------------------------------------------------------------------------------------------
    def raw(self, key: str, default: Any = _MISSING) -> Any:
        if key not in self.data:
            if default is _MISSING:
                raise self.error("missing required key", key)
            return default
        return self.data[key]

    def has(self, key: str) -> bool:
        return key in self.data

    def string(self, key: str, default: Any = _MISSING, choices: Iterable[str] | None = None) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str) or not value:
            raise self.error(f"expected a non-empty string, got {_type_name(value)}", key)
        if choices is not None:
            choices = list(choices)
            if value not in choices:
                raise self.error(f"{value!r} is not allowed (allowed: {', '.join(choices)})", key)
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(f"expected true or false, got {_type_name(value)}", key)
        return value

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        unit: str = "",
    ) -> float:
        value = self.raw(key, default)
        return _number(value, self, key, positive=positive, nonnegative=nonnegative, unit=unit)

    def integer(self, key: str, default: Any = _MISSING, *, minimum: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"expected an integer, got {_type_name(value)}", key)
        if minimum is not None and value < minimum:
            raise self.error(f"must be at least {minimum}, got {value}", key)
        return value

    # -- vectors ---------------------------------------------------------------------------------------------------
    def vector(
        self, key: str, length: int, default: Any = _MISSING, *, positive: bool = False, unit: str = ""
    ) -> tuple[float, ...]:
        value = self.raw(key, default)
        return _vector(value, length, self, key, positive=positive, unit=unit)

    def points(self, key: str, *, min_count: int = 1) -> tuple[tuple[float, float], ...]:
        """A list of [x, y] points."""
        value = self.raw(key)
        if not isinstance(value, list):
            raise self.error(f"expected a list of [x, y] points, got {_type_name(value)}", key)
        if len(value) < min_count:
            raise self.error(f"needs at least {min_count} points, got {len(value)}", key)
        at = self.child(key)
        return tuple(_vector(p, 2, at, i) for i, p in enumerate(value))  # type: ignore[return-value]

    def mapping(self, key: str) -> Fields:
        return Fields(self.raw(key), self.source, self.field(key))

    def items(self, key: str, *, min_count: int = 0) -> list[Fields]:
        """A list of mappings."""
        value = self.raw(key)
        if not isinstance(value, list):
            raise self.error(f"expected a list, got {_type_name(value)}", key)
        if len(value) < min_count:
            raise self.error(f"needs at least {min_count} entries, got {len(value)}", key)
        return [Fields(v, self.source, f"{self.field(key)}[{i}]") for i, v in enumerate(value)]


def _number(value: Any, at: Where, key: str | int, *, positive=False, nonnegative=False, unit="") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise at.error(f"expected a number, got {_type_name(value)}", key)
    value = float(value)
    if not math.isfinite(value):
        raise at.error(f"must be finite, got {value}", key)
    u = f" {unit}" if unit else ""
    if positive and value <= 0.0:
        raise at.error(f"must be positive, got {value:g}{u}", key)
    if nonnegative and value < 0.0:
        raise at.error(f"must not be negative, got {value:g}{u}", key)
    return value


def _vector(
    value: Any, length: int, at: Where, key: str | int, *, positive=False, unit=""
) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != length:
        got = _type_name(value) + (f" of length {len(value)}" if isinstance(value, (list, tuple)) else "")
        raise at.error(f"expected a list of {length} numbers, got {got}", key)
    sub = at.child(key)
    return tuple(_number(v, sub, i, positive=positive, unit=unit) for i, v in enumerate(value))
