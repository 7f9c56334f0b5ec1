"""Garbage collection in a real-time loop's slack.

Python's cyclic collector sweeps the old generations when it decides to, and stops every thread of the process for
tens of milliseconds while it does (a driver stops on setpoints 100 ms old; a runtime stops on mocap 100 ms old).
A loop that owns the process's timing freezes what exists when it starts, turns the automatic collector off, and
collects only in its slack: the young generations every ``period`` seconds, everything made since the start every
``full_period`` seconds (short, since the frozen objects are left out).
"""

from __future__ import annotations

import gc


class SlackCollector:
    """``start()`` before the loop, ``collect(now, slack)`` between its steps, ``stop()`` after it.

    Args:
        period: [s] between collections of the young generations.
        full_period: [s] between full collections.
        min_slack: [s] a collection runs only when the next step is at least this far away.
    """

    def __init__(self, period: float = 1.0, full_period: float = 30.0, min_slack: float = 0.002):
        self.period, self.full_period, self.min_slack = period, full_period, min_slack
        self._was_enabled = True
        self._due = self._full_due = 0.0

    def start(self, now: float) -> None:
        """Freeze what exists and take collection over, with the loop's clock at ``now`` [s]."""
        self._was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()
        gc.disable()
        self._due, self._full_due = now + self.period, now + self.full_period

    def collect(self, now: float, slack: float) -> bool:
        """Collect if one is due and the next step is ``slack`` [s] away or more; whether it did."""
        if slack < self.min_slack or now < self._due:
            return False
        full = now >= self._full_due
        gc.collect(2 if full else 1)
        self._due = now + self.period
        if full:
            self._full_due = now + self.full_period
        return True

    def stop(self) -> None:
        """Hand collection back as it was."""
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()
