"""The twin's simulated clock on the bus, and lockstep with the processes that follow it.

``cograsp twin serve --sim-time`` is the clock's only source (:class:`ClockServer`): at every physics step it
publishes that step's data first (mocap frames, status) and then its simulated time on ``cograsp/<fleet>/clock``
(``rosgraph_msgs/Clock``, as ROS's ``/clock``). A process that follows it (``cograsp run --sim-time``, a test) holds
a :class:`~cograsp.runtime.clock.SimClock` and a :class:`ClockFollower`: every message it hears is timed on that clock,
and its supervisor, streamer, executive and watchdogs wait on it.

Lockstep: a follower that takes part declares the token ``clock/follower/<zid>``. Whenever every one of its threads
that takes part (``SimClock.attach``: the runtime's executive, streamer and supervisor) waits on the clock with its
deadline ahead, it reports ``cograsp_msgs/ClockAck`` on ``clock/ack/<zid>``: the time it has consumed and its
earliest deadline. The twin steps past a time only when every live follower has consumed it or wakes later, and not
at all while no follower is there. What a follower sends while it runs (setpoints) goes out before its report;
the clock and the reports travel below every data stream's priority, reliably (``pubsub.CLOCK``), so on each link a
step's data arrives before the clock or report that follows it. Simulated time therefore passes only while every
follower waits: a loaded or paused host slows the simulation down and changes nothing the runtime sees. What comes
from outside the lockstep (a command typed by a person, a fault a test injects, a process killed) lands at whatever
step the twin has reached.

Ages: a sample is timed on arrival at the follower's last clock. While the follower waits, the twin steps on up to
its next deadline, and those steps' data can overtake their (lower-priority) clock messages, so a follower reads a
mocap sample's age too long by at most one step plus the shortest period its threads wait for (the runtime: 1/240 s
+ 10 ms), never too short: a staleness stop comes early, never late.
"""

from __future__ import annotations

import logging
import threading
from typing import Any

import zenoh

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import OwnerWatch, declare_owner, declare_token, session_id
from cograsp.runtime.bus.pubsub import CLOCK, Publisher, Subscriber
from cograsp.runtime.bus.stamps import join_ns
from cograsp.runtime.clock import SimClock
from cograsp.runtime.errors import CograspError

log = logging.getLogger(__name__)

RESEND = 0.1        # [s] of wall time: the twin repeats its clock while it waits (a follower that joined late)
START_WAIT = 60.0   # [s] of wall time a follower waits for the first clock message


class NoSimClock(CograspError, RuntimeError):
    """No simulated clock on the bus (the twin is not serving with ``--sim-time``)."""


class ClockServer:
    """The twin's side: publishes the simulated time and waits for every follower to consume it."""

    def __init__(self, session: zenoh.Session, keys: Keys):
        self.keys = keys
        self._pub = Publisher(session, keys.clock, m.CLOCK, CLOCK)
        self._owner = declare_owner(session, keys, "clock")  # followers take the clock from this session only
        self._cv = threading.Condition()
        self._followers: set[str] = set()
        self._reports: dict[str, tuple[int, int | None]] = {}  # zid -> (consumed ns, earliest deadline ns)
        self.waited = 0  # steps at which the twin waited for a follower
        self._tokens = session.liveliness().declare_subscriber(keys.clock_followers, self._on_token, history=True)
        self._acks = Subscriber(session, keys.clock_acks, m.CLOCK_ACK, self._on_ack)

    def _on_token(self, sample: zenoh.Sample) -> None:
        zid = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._cv:
            if sample.kind == zenoh.SampleKind.PUT:
                self._followers.add(zid)
                log.info("clock follower %s joined", zid)
            else:
                self._followers.discard(zid)
                self._reports.pop(zid, None)
                log.info("clock follower %s left", zid)
            self._cv.notify_all()

    def _on_ack(self, msg: Any, key: str, _t: float) -> None:
        zid = key.rsplit("/", 1)[-1]
        wake = join_ns(msg.wake.sec, msg.wake.nanosec) if msg.waking else None
        with self._cv:
            self._reports[zid] = (join_ns(msg.time.sec, msg.time.nanosec), wake)
            self._cv.notify_all()

    @property
    def followers(self) -> frozenset[str]:
        with self._cv:
            return frozenset(self._followers)

    def _free(self, ns: int) -> bool:
        if not self._followers:
            return False
        for zid in self._followers:
            r = self._reports.get(zid)
            if r is None:
                return False
            done, wake = r
            if done < ns and wake is not None and wake <= ns:
                return False
        return True

    def sync(self, ns: int, closing: threading.Event) -> bool:
        """Publish simulated time ``ns`` and block until every follower has consumed it (at least one must be
        there); False when ``closing`` is set first."""
        self._pub.put(m.clock_msg(ns))
        with self._cv:
            if self._free(ns):
                return True
            self.waited += 1
            while not closing.is_set():
                if self._cv.wait_for(lambda: self._free(ns) or closing.is_set(), RESEND):
                    return not closing.is_set()
                self._pub.put(m.clock_msg(ns))
        return False

    def close(self) -> None:
        self._acks.close()
        self._tokens.undeclare()
        self._owner.undeclare()
        self._pub.close()


class ClockFollower:
    """A process's side: ``clock`` follows the twin's clock; with ``take_part`` the twin waits for this process's
    threads that take part (``clock.attach()``), else the process only observes the time."""

    def __init__(self, session: zenoh.Session, keys: Keys, clock: SimClock, take_part: bool = True):
        self.clock = clock
        self.keys = keys
        zid = session_id(session)
        self._ack: Publisher | None = None
        self._token = None
        self._owner = OwnerWatch(session, keys, "clock")
        self._sources: set[str] = set()
        self._sources_lock = threading.Lock()
        # the twin gone (its clock owner token): the time runs on at the wall clock's rate (SimClock.release)
        self._source_watch = session.liveliness().declare_subscriber(keys.owners("clock"), self._on_source,
                                                                     history=True)
        self._sub = Subscriber(session, keys.clock, m.CLOCK, self._on_clock, owner=self._owner)
        if take_part:
            self._ack = Publisher(session, keys.clock_ack(zid), m.CLOCK_ACK, CLOCK)
            clock.on_idle = self._idle
            self._token = declare_token(session, keys.clock_follower(zid))

    def _on_source(self, sample: zenoh.Sample) -> None:
        zid = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._sources_lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._sources.add(zid)
                return
            self._sources.discard(zid)
            gone = not self._sources
        if gone and self.clock.started and not self.clock.closed:
            log.warning("the twin's clock is gone (%s): simulated time runs on at the wall clock's rate from %.3f s",
                        self.keys.clock, self.clock.now())
            self.clock.release()

    def _on_clock(self, msg: Any, _key: str, _t: float) -> None:
        self.clock.advance(join_ns(msg.clock.sec, msg.clock.nanosec))

    def _idle(self, ns: int, wake: int | None) -> None:
        if self._ack is not None:
            self._ack.put(m.clock_ack(ns, wake))

    def wait_started(self, timeout: float = START_WAIT) -> None:
        """Block until the first clock message; :class:`NoSimClock` after ``timeout`` [s] of wall time."""
        if not self.clock.wait_started(timeout):
            raise NoSimClock(f"no simulated clock on {self.keys.clock} within {timeout:g} s: is the twin serving "
                             "with --sim-time on this deploy config?")

    def close(self) -> None:
        self.clock.on_idle = None
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        self._source_watch.undeclare()
        self._sub.close()
        self._owner.close()
        if self._ack is not None:
            self._ack.close()
        self.clock.close()
