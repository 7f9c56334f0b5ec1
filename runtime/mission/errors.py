"""Errors of the mission runtime."""

from __future__ import annotations

from cograsp.runtime.errors import CograspError


class MissionError(CograspError, RuntimeError):
    """The mission cannot go on (with the reason and, where one exists, the option to change)."""
