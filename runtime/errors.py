"""One exception base for cograsp; every message says what was wrong and what is allowed."""

from __future__ import annotations

from pathlib import Path


class CograspError(Exception):
    """Base of every error cograsp raises on purpose."""


class ConfigError(CograspError, ValueError):
    """A configuration file holds something invalid.

    The message reads ``FILE: FIELD.PATH: what is wrong (what is allowed)``, e.g.
    ``configs/objects/bar.yaml: grasp_points[3]: point is 0.40 m from the polygon boundary (max 0.05)``.
    """

    def __init__(self, source: str | Path | None, field: str, message: str):
        self.source = str(source) if source is not None else "<config>"
        self.field = field
        self.reason = message
        where = f"{self.source}: {field}: " if field else f"{self.source}: "
        super().__init__(where + message)


class GeometryError(CograspError, ValueError):
    """Geometry input that no computation can use (degenerate polygon, empty set, ...)."""


class ModelError(CograspError, ValueError):
    """A ranking model or its inputs cannot be used: metadata or input names that do not match, m < 2, NaN inputs,
    a map of the wrong size. The message says what was found and what is expected."""


class TimingError(CograspError, ValueError):
    """A path or move that cannot be timed: non-finite points, limits that are zero, negative or NaN, a rate out of
    range. The message names the input and says what is allowed."""
