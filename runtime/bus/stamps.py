"""Sequence numbers and stamps carried by every setpoint and sample.

A stamp is wall-clock time (``time.time_ns``) so that it can be compared across processes and, with synchronised
clocks (PTP/chrony), across machines; ages measured inside one process use the monotonic clock instead.
"""

from __future__ import annotations

import itertools
import threading
import time
from typing import NamedTuple


class Stamp(NamedTuple):
    """One stamp: ``seq`` counts from 1 per stream; ``ns`` is wall-clock time [ns]."""

    seq: int
    ns: int


class Stamper:
    """Hands out increasing sequence numbers with the current time; safe to call from several threads."""

    def __init__(self, start: int = 1):
        self._count = itertools.count(start)
        self._lock = threading.Lock()

    def next(self) -> Stamp:
        with self._lock:
            return Stamp(next(self._count), time.time_ns())


def split_ns(ns: int) -> tuple[int, int]:
    """``ns`` [ns] as ROS ``builtin_interfaces/Time`` (sec, nanosec)."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return sec, nanosec


def join_ns(sec: int, nanosec: int) -> int:
    """ROS (sec, nanosec) back to [ns]."""
    return int(sec) * 1_000_000_000 + int(nanosec)


class SeqTracker:
    """Accepts only increasing sequence numbers per stream and counts what went missing.

    Attributes:
        last: the last accepted sequence number (0 before the first).
        lost: sequence numbers skipped between accepted ones.
        stale: messages refused because their number was not above ``last`` (duplicates, reordering, replays).
    """

    def __init__(self):
        self.last = 0
        self.lost = 0
        self.stale = 0

    def accept(self, seq: int) -> bool:
        if seq <= self.last:
            self.stale += 1
            return False
        if self.last:
            self.lost += seq - self.last - 1
        self.last = seq
        return True
