"""What every simulated device shares with a real driver: the setpoint watchdog, its subscribers, its status."""

from __future__ import annotations

import threading
from collections import Counter
from typing import Any

import zenoh

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import OwnerWatch
from cograsp.runtime.bus.pubsub import STATUS, Publisher, Subscriber
from cograsp.runtime.bus.stamps import Stamper
from cograsp.runtime.bus.watchdog import SetpointWatchdog
from cograsp.runtime.clock import WALL, Clock


class TwinDevice:
    """One simulated device named ``name`` (``robot1/base``) publishing its status on ``status_key``.

    Subclasses implement ``_stop_device`` (called by the watchdog with ``lock`` held) and, for a gripper,
    ``grasp_state``. ``last_sent`` and ``last_clamped`` are what the real driver would have sent to its hardware.
    Setpoint subscribers take ``owner=self.runtime_owner``, as the real drivers do. Everything is timed on
    ``clock`` (the twin's own: real time, or the step's simulated time).
    """

    def __init__(self, session: zenoh.Session, keys: Keys, name: str, status_key: str, timeout: float,
                 period: float, clock: Clock = WALL):
        self.name = name
        self.clock = clock
        self.lock = threading.RLock()
        self.last_sent: tuple[float, ...] = ()
        self.last_clamped = False
        self.note = ""  # what the twin adds to the status detail (a grasp held, a target out of reach)
        self.subs: list[Subscriber] = []
        self.pubs: list[Publisher] = []
        self.runtime_owner = OwnerWatch(session, keys, "runtime")
        self.watchdog = SetpointWatchdog(session, keys, name, timeout, period, self._stop_device, self.lock, clock)
        self._status_pub = self._publisher(session, status_key, m.DRIVER_STATUS, STATUS)
        self._stamps = Stamper(clock=clock)

    def _publisher(self, session, key: str, msgtype: str, qos) -> Publisher:
        pub = Publisher(session, key, msgtype, qos)
        self.pubs.append(pub)
        return pub

    def _subscribe(self, session, key: str, msgtype: str, callback, validate=None, owner=None) -> Subscriber:
        sub = Subscriber(session, key, msgtype, callback, validate, owner=owner, clock=self.clock)
        self.subs.append(sub)
        return sub

    def _stop_device(self) -> None:
        raise NotImplementedError

    def _record_sent(self, values, clamped: bool) -> None:
        self.last_sent = tuple(float(v) for v in values)
        self.last_clamped = bool(clamped)

    @property
    def rejects(self) -> Counter:
        """Payloads refused, by :class:`~cograsp.runtime.bus.messages.Reject` kind (subscribers and watchdog)."""
        out = Counter(self.watchdog.rejects)
        for s in self.subs:
            out.update(s.rejects)
        return out

    @property
    def rejected(self) -> int:
        return sum(self.rejects.values())

    def grasp_state(self) -> m.GraspState:
        """What the simulated gripper's feedback says (arms)."""
        return m.GraspState.UNKNOWN

    def status(self) -> Any:
        st = self._stamps.next()
        with self.lock:
            w = self.watchdog
            detail = "; ".join(d for d in (w.detail, self.note) if d)
            accepted = sum(s.accepted for s in self.subs) - w.rejected
            return m.driver_status(st.seq, st.ns, self.name, w.state, accepted=accepted, rejects=self.rejects,
                                   sent=self.last_sent, clamped=self.last_clamped, grasp=self.grasp_state(),
                                   detail=detail, **w.status_fields())

    def publish_status(self) -> None:
        self._status_pub.put(self.status())

    def close(self) -> None:
        self.watchdog.close()
        self.runtime_owner.close()
        for s in self.subs:
            s.close()
        for p in self.pubs:
            p.close()
