"""Sequence numbers and stamps carried by every setpoint and sample.

A stamp is wall-clock time (``time.time_ns``) so that it can be compared across processes and, with synchronised
clocks (PTP/chrony), across machines; ages measured inside one process use the monotonic clock instead. On the
twin's simulated clock (``cograsp.runtime.clock``) both are its simulated time.
"""

from __future__ import annotations

import itertools
import threading
import time
from typing import NamedTuple

from cograsp.runtime.clock import WALL, Clock

#: [s] a setpoint or mocap sample whose header stamp is older than this by the receiver's wall clock is refused
#: (``Reject.STAMP_OLD``): five default setpoint timeouts, room for a receiver stalled by a garbage-collector sweep
#: (0.1-0.3 s) and for clocks synchronised by chrony or PTP (well under 1 ms apart); a replayed, long-delayed or
#: wrongly stamped payload (1970) is never current.
STAMP_MAX_AGE = 0.5
#: [s] a stamp this far ahead of the receiver's clock is refused (``Reject.STAMP_FUTURE``): the sender's clock is
#: wrong (2038). It also bounds how long a future-stamped payload can make later genuine ones look old (see
#: :class:`StreamOrder`).
STAMP_MAX_LEAD = 0.05
#: gaps in sequence numbers larger than this are not counted as lost (a new stream, or a sender's fault)
MAX_COUNTED_GAP = 2**32


class Stamp(NamedTuple):
    """One stamp: ``seq`` counts from 1 per stream; ``ns`` is wall-clock time [ns]."""

    seq: int
    ns: int


class Stamper:
    """Hands out increasing sequence numbers with the current time of ``clock``; safe to call from several
    threads."""

    def __init__(self, start: int = 1, clock: Clock = WALL):
        self._count = itertools.count(start)
        self._lock = threading.Lock()
        self.clock = clock

    def next(self) -> Stamp:
        with self._lock:
            return Stamp(next(self._count), self.clock.time_ns())


def split_ns(ns: int) -> tuple[int, int]:
    """``ns`` [ns] as ROS ``builtin_interfaces/Time`` (sec, nanosec)."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return sec, nanosec


def join_ns(sec: int, nanosec: int) -> int:
    """ROS (sec, nanosec) back to [ns]."""
    return int(sec) * 1_000_000_000 + int(nanosec)


def stamp_age_fault(ns: int, now_ns: int) -> str | None:
    """``"old"`` or ``"future"`` when stamp ``ns`` [ns] is outside [now - STAMP_MAX_AGE, now + STAMP_MAX_LEAD] of the
    receiver's wall clock ``now_ns`` [ns], else None."""
    if now_ns - ns > STAMP_MAX_AGE * 1e9:
        return "old"
    if ns - now_ns > STAMP_MAX_LEAD * 1e9:
        return "future"
    return None


class StreamOrder:
    """Accepts a stream's messages in the order of their stamps and counts what went missing.

    A message is new when its (stamp, sequence number) is above the last accepted one's: a duplicate, a reordered
    or a replayed message is not (``accept`` returns False). The stamp leads, so that no sequence number can lock a
    stream out: a payload with seq 2^64-1 (or a foreign message that happens to decode) is passed by the next
    message stamped after it. Stamps are bounded by the receiver's clock (:func:`stamp_age_fault`), and a last
    stamp more than ``STAMP_MAX_LEAD`` ahead of the clock (a clock stepped back) is forgotten, so nothing holds a
    stream up for longer than that. Sequence numbers only break ties and count losses.

    Attributes:
        last: the last accepted sequence number (0 before the first).
        last_ns: its stamp [ns].
        lost: sequence numbers skipped between accepted ones (gaps above ``MAX_COUNTED_GAP`` are not counted).
        stale: messages refused as not new.
    """

    def __init__(self):
        self.last = 0
        self.last_ns = -1
        self.lost = 0
        self.stale = 0

    def accept(self, seq: int, ns: int, now_ns: int | None = None) -> bool:
        now_ns = time.time_ns() if now_ns is None else now_ns
        if self.last_ns - now_ns > STAMP_MAX_LEAD * 1e9:
            self.last_ns, self.last = -1, 0
        if (ns, seq) <= (self.last_ns, self.last):
            self.stale += 1
            return False
        if self.last and 0 < seq - self.last <= MAX_COUNTED_GAP:
            self.lost += seq - self.last - 1
        self.last, self.last_ns = seq, ns
        return True
