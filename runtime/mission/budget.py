"""Work and time budgets of the mission's bounded stages, with progress logging.

A :class:`Budget` counts the work a stage does in units it names (grid cells searched, regions grown, convex
solves, approaches planned) against a limit per unit, and the seconds it has run against a time limit (a safety
net on the wall clock: the work limits decide on a loaded machine too). Spending over a limit raises
:class:`~cograsp.runtime.mission.errors.BudgetExceeded` naming the stage, the unit and both numbers. Every spend
and check logs the stage's progress at INFO at most every ``PROGRESS_S`` seconds, so a long stage is never silent.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping

from cograsp.runtime.mission.errors import BudgetExceeded, Stage

log = logging.getLogger(__name__)

PROGRESS_S = 2.0   # [s] at most this long between two progress lines of a running stage


class Budget:
    """The budget of one run of ``stage`` (``what`` names it in messages: ``approach robot1``).

    Args:
        limits: the most of each unit of work the run may spend (units not named are not limited).
        time_limit: [s] on ``clock`` (default ``time.monotonic``) from the budget's creation.
    """

    def __init__(self, stage: Stage, what: str, limits: Mapping[str, float] | None = None,
                 time_limit: float = math.inf, clock: Callable[[], float] = time.monotonic):
        self.stage, self.what = stage, what
        self.limits = dict(limits or {})
        self.time_limit = float(time_limit)
        self.clock = clock
        self.t0 = self._last_log = clock()
        self.used: dict[str, float] = {unit: 0 for unit in self.limits}

    def elapsed(self) -> float:
        return self.clock() - self.t0

    def remaining(self) -> float:
        """[s] left of the time limit (inf without one)."""
        return self.time_limit - self.elapsed()

    def left(self, unit: str) -> float:
        """How much of ``unit`` may still be spent (inf when it is not limited)."""
        return self.limits.get(unit, math.inf) - self.used.get(unit, 0)

    def spend(self, unit: str, n: float = 1, note: str = "") -> None:
        """Count ``n`` of ``unit`` about to be spent; raises BudgetExceeded when it would pass the limit."""
        used = self.used.get(unit, 0) + n
        limit = self.limits.get(unit, math.inf)
        if used > limit:
            raise BudgetExceeded(f"{self.stage}: {self.what}: over its budget of {limit:g} {unit} ({used:g} needed"
                                 f"{'; ' + note if note else ''})", self.stage, unit, used, limit)
        self.used[unit] = used
        self.check(note)

    def check(self, note: str = "") -> None:
        """Raise BudgetExceeded past the time limit; log progress every ``PROGRESS_S``."""
        now = self.clock()
        if now - self.t0 > self.time_limit:
            raise BudgetExceeded(f"{self.stage}: {self.what}: over its time limit of {self.time_limit:g} s "
                                 f"({self.summary()}{'; ' + note if note else ''})", self.stage, "s",
                                 now - self.t0, self.time_limit)
        if now - self._last_log >= PROGRESS_S:
            self._last_log = now
            log.info("%s: %s: %s%s", self.stage, self.what, self.summary(), f" ({note})" if note else "")

    def summary(self) -> str:
        spent = ", ".join(f"{v:g} of {self.limits[u]:g} {u}" if u in self.limits else f"{v:g} {u}"
                          for u, v in self.used.items())
        return f"{self.elapsed():.1f} s" + (f", {spent}" if spent else "")

    def as_dict(self) -> dict[str, float]:
        return {**self.used, "s": self.elapsed()}
