"""Typed reading of one YAML mapping, with errors that name the file and the field path.

Every config loader reads its mapping through a :class:`Fields`; it checks types, signs and unknown keys, and
raises :class:`~cograsp.runtime.errors.ConfigError` with ``file: field.path: message (allowed ...)``.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import yaml

from cograsp.runtime.errors import ConfigError

_MISSING = object()


#: the largest config file read [bytes]: the biggest shipped config is under 4 KiB; a megabyte is a file that is no
#: config (a log, a data dump) or a generated one that would take seconds to check
MAX_FILE_BYTES = 1 << 20
#: the deepest nesting of lists and mappings [levels]: shipped configs nest 4 deep; PyYAML composes recursively, and
#: a few thousand levels end in a RecursionError
MAX_DEPTH = 32
#: the most YAML nodes a file may hold once every alias is expanded: an alias repeats a node without copying it in
#: the file, so ten nested aliases of ten make 10^10 nodes out of a few hundred bytes (a "billion laughs" bomb)
MAX_NODES = 100_000
#: the most characters of scalars a file may hold once every alias is expanded
MAX_SCALAR_CHARS = 4 << 20


class _TooDeep(Exception):
    def __init__(self, mark):
        self.mark = mark


try:  # libyaml scans and parses (fast, and not recursive); the composer below stays Python, to bound the depth
    from yaml._yaml import CParser as _Parser
except ImportError:  # pragma: no cover - PyYAML built without libyaml
    from yaml.parser import Parser as _Parser
    from yaml.reader import Reader as _Reader
    from yaml.scanner import Scanner as _Scanner

    class _Parser(_Reader, _Scanner, _Parser):  # type: ignore[no-redef]
        def __init__(self, stream):
            _Reader.__init__(self, stream)
            _Scanner.__init__(self)
            _Parser.__init__(self)


class _Loader(yaml.composer.Composer, _Parser, yaml.constructor.SafeConstructor, yaml.resolver.Resolver):
    """PyYAML's safe loading (the tags ``yaml.safe_load`` knows), composed in Python so that it stops past
    :data:`MAX_DEPTH` levels, before any recursion limit."""

    def __init__(self, stream):
        _Parser.__init__(self, stream)
        yaml.composer.Composer.__init__(self)
        yaml.constructor.SafeConstructor.__init__(self)
        yaml.resolver.Resolver.__init__(self)
        self._depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _TooDeep(self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _line(node) -> str:
    return f"line {node.start_mark.line + 1}"


def _key_text(node) -> str:
    return str(node.value) if isinstance(node, yaml.ScalarNode) else f"<{node.id} key>"


def _check_nodes(root, path: Path) -> None:
    """Refuse duplicate keys, recursive aliases and documents that expand past :data:`MAX_NODES` nodes."""
    sizes: dict[int, tuple[int, int]] = {}
    active: set[int] = set()

    def walk(node, field: str) -> tuple[int, int]:
        key = id(node)
        if key in sizes:
            return sizes[key]
        if key in active:
            raise ConfigError(path, field, f"an alias refers to a node that contains it ({_line(node)}); a config "
                                           "cannot be recursive")
        active.add(key)
        nodes, chars = 1, 0
        if isinstance(node, yaml.ScalarNode):
            chars = len(node.value)
        elif isinstance(node, yaml.SequenceNode):
            for i, child in enumerate(node.value):
                n, c = walk(child, f"{field}[{i}]")
                nodes, chars = nodes + n, chars + c
                if nodes > MAX_NODES or chars > MAX_SCALAR_CHARS:
                    break
        else:
            seen: dict[tuple[str, str], Any] = {}
            for k_node, v_node in node.value:
                name = _key_text(k_node)
                sub = f"{field}.{name}" if field else name
                if k_node.tag != "tag:yaml.org,2002:merge" and isinstance(k_node, yaml.ScalarNode):
                    ident = (k_node.tag, k_node.value)
                    if ident in seen:
                        raise ConfigError(path, sub, f"duplicate key {name!r} ({_line(k_node)}; first at "
                                                     f"{_line(seen[ident])}): YAML would silently keep only the "
                                                     "second; write each key once")
                    seen[ident] = k_node
                for child, child_field in ((k_node, sub), (v_node, sub)):
                    n, c = walk(child, child_field)
                    nodes, chars = nodes + n, chars + c
                if nodes > MAX_NODES or chars > MAX_SCALAR_CHARS:
                    break
        active.discard(key)
        if nodes > MAX_NODES or chars > MAX_SCALAR_CHARS:
            raise ConfigError(path, field, f"expands to more than {MAX_NODES} YAML nodes or {MAX_SCALAR_CHARS} "
                                           "characters once its aliases are expanded (an alias bomb?); a config "
                                           "is far smaller")
        sizes[key] = (nodes, chars)
        return nodes, chars

    walk(root, "")


def parse_yaml_bytes(raw: bytes, path: str | Path) -> Any:
    """The YAML document in ``raw`` (the bytes of the file ``path``), checked before it is built.

    Refused with a :class:`~cograsp.runtime.errors.ConfigError` naming the file (and the field or line): more than
    :data:`MAX_FILE_BYTES` bytes, bytes that are not UTF-8, invalid YAML, more than one document, nesting deeper
    than :data:`MAX_DEPTH`, a key written twice in one mapping, a recursive alias, more than :data:`MAX_NODES`
    nodes once aliases are expanded, and scalars no loader can build (an integer of thousands of digits).
    """
    path = Path(path)
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError(path, "", f"file is {len(raw)} bytes, more than the {MAX_FILE_BYTES} a config may have")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ConfigError(path, "", f"byte {exc.start} (line {line}) is not UTF-8 ({raw[exc.start:exc.start + 1]!r});"
                                    " configs are UTF-8 text") from None
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_nodes(node, path)
        return loader.construct_document(node)
    except ConfigError:
        raise
    except _TooDeep as exc:
        raise ConfigError(path, "", f"nested deeper than {MAX_DEPTH} levels (line {exc.mark.line + 1}); configs "
                                    f"nest a few levels") from None
    except yaml.YAMLError as exc:
        if "maximum nesting depth" in str(exc):  # libyaml's own limit, met while it scans ahead
            mark = getattr(exc, "problem_mark", None)
            at = f" (line {mark.line + 1})" if mark is not None else ""
            raise ConfigError(path, "", f"nested deeper than {MAX_DEPTH} levels{at}; configs nest a few levels") \
                from None
        raise ConfigError(path, "", f"not valid YAML: {exc}") from None
    except (ValueError, OverflowError, TypeError, RecursionError) as exc:  # a scalar PyYAML cannot build
        raise ConfigError(path, "", f"not a usable YAML value: {exc}") from None
    finally:
        if hasattr(loader, "dispose"):
            loader.dispose()


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML file that must hold one mapping (see :func:`parse_yaml_bytes` for what is refused)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(path, "", "file not found")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ConfigError(path, "", f"file is {size} bytes, more than the {MAX_FILE_BYTES} a config may have")
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(path, "", f"cannot be read: {exc.strerror or exc}") from None
    data = parse_yaml_bytes(raw, path)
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
        minimum: float | None = None,
        maximum: float | None = None,
        why: str = "",
    ) -> float:
        """A finite number; ``minimum`` and ``maximum`` are inclusive bounds, and ``why`` (the reason for them) is
        added to the message of a value outside them."""
        value = self.raw(key, default)
        return _number(value, self, key, positive=positive, nonnegative=nonnegative, unit=unit, minimum=minimum,
                       maximum=maximum, why=why)

    def integer(self, key: str, default: Any = _MISSING, *, minimum: int | None = None,
                maximum: int | None = None, why: str = "") -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"expected an integer, got {_type_name(value)}", key)
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            shown = str(value) if abs(value) < 10**15 else (
                f"{float(value):g}" if abs(value) < 10**300 else f"an integer of {len(str(abs(value)))} digits")
            if maximum is None:
                raise self.error(f"must be at least {minimum}, got {shown}", key)
            lo = "" if minimum is None else f"{minimum} to "
            raise self.error(f"must be {lo or 'at most '}{maximum}, got {shown}" + (f" ({why})" if why else ""), key)
        return value

    # -- vectors ---------------------------------------------------------------------------------------------------
    def vector(
        self, key: str, length: int, default: Any = _MISSING, *, positive: bool = False, unit: str = "",
        minimum: float | None = None, maximum: float | None = None, why: str = "",
    ) -> tuple[float, ...]:
        """``length`` finite numbers; ``minimum``, ``maximum`` and ``why`` bound each (see :meth:`number`)."""
        value = self.raw(key, default)
        return _vector(value, length, self, key, positive=positive, unit=unit, minimum=minimum, maximum=maximum,
                       why=why)

    def points(self, key: str, *, min_count: int = 1, max_count: int | None = None, limit: float | None = None,
               why: str = "") -> tuple[tuple[float, float], ...]:
        """A list of [x, y] points [m]: at most ``max_count`` of them, each coordinate within +-``limit``; ``why``
        gives the reason for both bounds."""
        value = self.raw(key)
        if not isinstance(value, list):
            raise self.error(f"expected a list of [x, y] points, got {_type_name(value)}", key)
        if len(value) < min_count:
            raise self.error(f"needs at least {min_count} points, got {len(value)}", key)
        if max_count is not None and len(value) > max_count:
            raise self.error(f"at most {max_count} points, got {len(value)}" + (f" ({why})" if why else ""), key)
        at = self.child(key)
        lo = None if limit is None else -limit
        return tuple(_vector(p, 2, at, i, unit="m" if limit is not None else "", minimum=lo, maximum=limit, why=why)
                     for i, p in enumerate(value))  # type: ignore[return-value]

    def mapping(self, key: str) -> Fields:
        return Fields(self.raw(key), self.source, self.field(key))

    def items(self, key: str, *, min_count: int = 0, max_count: int | None = None, why: str = "") -> list[Fields]:
        """A list of mappings (``min_count`` to ``max_count`` of them)."""
        value = self.raw(key)
        if not isinstance(value, list):
            raise self.error(f"expected a list, got {_type_name(value)}", key)
        if len(value) < min_count:
            raise self.error(f"needs at least {min_count} entries, got {len(value)}", key)
        if max_count is not None and len(value) > max_count:
            raise self.error(f"at most {max_count} entries, got {len(value)}" + (f" ({why})" if why else ""), key)
        return [Fields(v, self.source, f"{self.field(key)}[{i}]") for i, v in enumerate(value)]


def _number(value: Any, at: Where, key: str | int, *, positive=False, nonnegative=False, unit="",
            minimum: float | None = None, maximum: float | None = None, why: str = "") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise at.error(f"expected a number, got {_type_name(value)}", key)
    try:
        value = float(value)
    except OverflowError:
        value = math.inf if value > 0 else -math.inf
    if not math.isfinite(value):
        raise at.error(f"must be finite, got {value}", key)
    u = f" {unit}" if unit else ""
    if positive and value <= 0.0:
        raise at.error(f"must be positive, got {value:g}{u}", key)
    if nonnegative and value < 0.0:
        raise at.error(f"must not be negative, got {value:g}{u}", key)
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        if minimum is None:
            allowed = f"at most {maximum:g}{u}"
        elif maximum is None:
            allowed = f"at least {minimum:g}{u}"
        else:
            allowed = f"within [{minimum:g}, {maximum:g}]{u}"
        raise at.error(f"must be {allowed}, got {value:g}{u}" + (f" ({why})" if why else ""), key)
    return value


def _vector(
    value: Any, length: int, at: Where, key: str | int, *, positive=False, unit="", minimum=None, maximum=None,
    why="",
) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != length:
        got = _type_name(value) + (f" of length {len(value)}" if isinstance(value, (list, tuple)) else "")
        raise at.error(f"expected a list of {length} numbers, got {got}", key)
    sub = at.child(key)
    return tuple(_number(v, sub, i, positive=positive, unit=unit, minimum=minimum, maximum=maximum, why=why)
                 for i, v in enumerate(value))
