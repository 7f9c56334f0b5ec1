"""Clocks: the time that the runtime's timeouts, staleness checks, watchdogs and supervisor read.

Every component that measures an age, waits for a deadline or stamps a message takes a :class:`Clock` and reads it,
never ``time.monotonic`` or ``time.time`` directly:

- :data:`WALL` (:class:`WallClock`), the default and the only clock on the robots: ``now()`` is the monotonic clock,
  ``time_ns()`` (message stamps) the wall clock, waits are real waits.
- :class:`SimClock`, a follower of the simulated clock that the twin publishes on ``cograsp/<fleet>/clock``
  (``cograsp twin serve --sim-time``; ``use_sim_time`` in ROS terms): ``now()`` and ``time_ns()`` are the twin's
  simulated time, and a wait ends when simulated time reaches its deadline. Threads that *take part*
  (:meth:`Clock.attach`) hold the simulated clock: the follower tells the twin it has consumed a step only when every
  such thread is blocked in a clock wait whose deadline lies ahead, and the twin steps no further until then
  (``cograsp.runtime.bus.sim_clock``). A loaded or paused host makes the simulation slower, never the runtime late.
- :class:`ManualClock`, the twin's own clock: its loop sets the time at every physics step.

Compute budgets (the planner's verify timeout) and the decision's timings are measured on the wall clock in every
mode: they bound and report computation, which takes no simulated time.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Protocol

NS = 1_000_000_000
_INF_NS = 2**63 - 1


class Event(Protocol):
    def is_set(self) -> bool: ...
    def set(self) -> None: ...
    def clear(self) -> None: ...
    def wait(self, timeout: float | None = None) -> bool: ...


class Clock:
    """What a component reads for time. ``simulated`` says whether it is the twin's simulated time."""

    simulated = False

    def now(self) -> float:
        """Seconds on a clock that never steps back (ages and deadlines)."""
        raise NotImplementedError

    def time_ns(self) -> int:
        """[ns] for message stamps (wall: since the epoch; simulated: since the twin went live)."""
        raise NotImplementedError

    def event(self) -> Event:
        """An event whose ``wait(timeout)`` counts the timeout on this clock."""
        raise NotImplementedError

    def wait(self, event: Event | None, timeout: float) -> bool:
        """Block until ``event`` is set (True) or ``timeout`` [s] of this clock passed (False; ``event`` None: a
        sleep)."""
        raise NotImplementedError

    def sleep(self, seconds: float) -> None:
        self.wait(None, seconds)

    def wait_until(self, predicate: Callable[[], bool], timeout: float, poll: float = 0.02) -> bool:
        """Poll ``predicate`` every ``poll`` [s] of this clock until it holds (True) or ``timeout`` [s] passed."""
        t_end = self.now() + timeout
        while True:
            if predicate():
                return True
            left = t_end - self.now()
            if left <= 0:
                return bool(predicate())
            self.sleep(min(poll, left))

    @contextlib.contextmanager
    def attach(self) -> Iterator[None]:
        """The calling thread takes part in lockstep while inside (a no-op on the wall clock)."""
        yield


class WallClock(Clock):
    """The robots' clock: monotonic time for ages and deadlines, wall time for stamps."""

    def now(self) -> float:
        return time.monotonic()

    def time_ns(self) -> int:
        return time.time_ns()

    def event(self) -> Event:
        return threading.Event()

    def wait(self, event: Event | None, timeout: float) -> bool:
        if event is None:
            time.sleep(max(0.0, timeout))
            return False
        return event.wait(max(0.0, timeout))


WALL = WallClock()


class ManualClock(Clock):
    """A clock set by its owner (the twin's loop: the time of the physics step it is at). Waits poll it."""

    simulated = True

    def __init__(self, t: float = 0.0):
        self._ns = int(round(t * NS))
        self._cv = threading.Condition()

    def set(self, t: float) -> None:
        with self._cv:
            self._ns = max(self._ns, int(round(t * NS)))
            self._cv.notify_all()

    def now(self) -> float:
        return self._ns / NS

    def time_ns(self) -> int:
        return self._ns

    def event(self) -> Event:
        return _ClockEvent(self)

    def wait(self, event: Event | None, timeout: float) -> bool:
        deadline = self._ns + max(0, int(round(timeout * NS)))
        with self._cv:
            while not (event is not None and event.is_set()) and self._ns < deadline:
                self._cv.wait()
            return event is not None and event.is_set()


class _ClockEvent:
    """``threading.Event`` for a simulated clock: ``set`` wakes the clock's waiters, ``wait`` counts its time."""

    def __init__(self, clock):
        self._clock = clock
        self._flag = False

    def is_set(self) -> bool:
        return self._flag

    def set(self) -> None:
        with self._clock._cv:
            self._flag = True
            self._clock._cv.notify_all()

    def clear(self) -> None:
        with self._clock._cv:
            self._flag = False

    def wait(self, timeout: float | None = None) -> bool:
        return self._clock.wait(self, math.inf if timeout is None else timeout)


class SimClock(Clock):
    """The twin's simulated time, as its clock messages bring it (:meth:`advance`, from
    ``cograsp.runtime.bus.sim_clock``).

    Threads inside :meth:`attach` take part: simulated time cannot pass while one of them runs. Whenever every
    taking part thread waits on this clock with its deadline ahead (or none takes part), the clock is *idle* at the
    present time and calls ``on_idle(now_ns, wake_ns)``, ``wake_ns`` being the earliest deadline (None: none); the
    bus side tells the twin, which steps on to ``wake_ns`` and then waits for the next idle report. A thread that
    does not take part (a test's observer) only reads the time and waits on it.

    Before the first clock message the time is 0 and :attr:`started` is False (:meth:`wait_started`). When the
    clock's source is gone (the twin stopped or died), :meth:`release` lets the time run on at the wall clock's rate
    from where it stood, so that every timeout and staleness check still ends (the runtime then sees its drivers
    gone and stops, as it would on the robots).
    """

    simulated = True

    def __init__(self):
        self._cv = threading.Condition()
        self._ns = 0
        self.started = False
        self._waits: dict[int, tuple[int, Event | None]] = {}
        self._members: dict[int, int] = {}  # thread ident -> attach depth
        self._reported: tuple[int, int | None] | None = None
        self.on_idle: Callable[[int, int | None], None] | None = None
        self.closed = False
        self._released: tuple[int, float] | None = None  # (ns, monotonic s) when the source went away

    # -- reading ----------------------------------------------------------------------------------------------------
    def now(self) -> float:
        return self.time_ns() / NS

    def time_ns(self) -> int:
        r = self._released
        if r is None:
            return self._ns
        return r[0] + int((time.monotonic() - r[1]) * NS)

    @property
    def released(self) -> bool:
        """Whether the clock's source is gone and the time runs at the wall clock's rate."""
        return self._released is not None

    def event(self) -> Event:
        return _ClockEvent(self)

    def wait_started(self, timeout: float) -> bool:
        """Block up to ``timeout`` [s] of wall time for the first clock message."""
        with self._cv:
            return self._cv.wait_for(lambda: self.started or self.closed, timeout) and self.started

    # -- the bus side -----------------------------------------------------------------------------------------------
    def advance(self, ns: int) -> None:
        """Simulated time is ``ns`` now (a clock message). An older time is ignored; the same time again asks for
        the idle report again (the twin repeats its clock while it waits)."""
        with self._cv:
            if (ns < self._ns and self.started) or self._released is not None:
                return
            repeat = self.started and ns == self._ns
            self._ns, self.started = ns, True
            self._cv.notify_all()
            if repeat:
                self._reported = None
            self._check_idle()

    def close(self) -> None:
        """End every wait (the process is shutting down)."""
        with self._cv:
            self.closed = True
            self._cv.notify_all()

    def release(self) -> None:
        """The source is gone: from now on the time runs at the wall clock's rate and waits are real waits."""
        with self._cv:
            if self._released is None:
                self._released = (self._ns, time.monotonic())
                self.on_idle = None
                self._cv.notify_all()

    def _check_idle(self) -> None:
        """Report idle if it is (with ``_cv`` held)."""
        if not self.started or self.on_idle is None:
            return
        wake: int | None = None
        for ident in self._members:
            w = self._waits.get(ident)
            if w is None:
                return  # running
            deadline, event = w
            if deadline <= self._ns or (event is not None and event.is_set()):
                return  # about to run
            wake = deadline if wake is None else min(wake, deadline)
        prev = self._reported
        if prev is not None and prev[1] == wake and (wake is None or wake > self._ns):
            return  # what the twin was told still holds
        self._reported = (self._ns, wake)
        self.on_idle(self._ns, wake)

    # -- waiting ----------------------------------------------------------------------------------------------------
    def wait(self, event: Event | None, timeout: float) -> bool:
        ident = threading.get_ident()
        with self._cv:
            step = _INF_NS if math.isinf(timeout) else max(0, int(round(timeout * NS)))
            deadline = min(_INF_NS, self.time_ns() + step)
            self._waits[ident] = (deadline, event)
            try:
                self._check_idle()
                while not (event is not None and event.is_set()) and not self.closed:
                    now = self.time_ns()
                    if now >= deadline:
                        break
                    # simulated: woken by the next clock message; released: a real wait for what is left
                    self._cv.wait(None if self._released is None else (deadline - now) / NS)
            finally:
                del self._waits[ident]
            return event is not None and event.is_set()

    @contextlib.contextmanager
    def attach(self) -> Iterator[None]:
        ident = threading.get_ident()
        with self._cv:
            self._members[ident] = self._members.get(ident, 0) + 1
        try:
            yield
        finally:
            with self._cv:
                depth = self._members.pop(ident) - 1
                if depth:
                    self._members[ident] = depth
                self._check_idle()
