"""Typed publishers and subscribers: CDR payloads, the right priority and congestion control, bad input counted.

QoS per kind of stream (Zenoh priorities, highest first: REAL_TIME, INTERACTIVE_HIGH, ..., DATA, ..., BACKGROUND):

- setpoints: REAL_TIME, DROP, express. A late setpoint is worthless; the watchdog covers the gap.
- e-stop: REAL_TIME, BLOCK, express. Never dropped.
- mocap samples: INTERACTIVE_HIGH, DROP, express.
- status: DATA, DROP, batched.
- the twin's simulated clock and its followers' reports (``cograsp.runtime.bus.sim_clock``): DATA_LOW, BLOCK, express.
  Below every data stream, so that on one link a step's data goes out before the clock (or report) that follows
  it; never dropped.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from collections.abc import Callable
from typing import Any, NamedTuple

import zenoh

from cograsp.runtime.bus.liveliness import OwnerWatch, sender_id
from cograsp.runtime.bus.messages import BadPayload, Reject, Rejection, decode, encode, warm_up
from cograsp.runtime.clock import WALL, Clock

log = logging.getLogger(__name__)


class QoS(NamedTuple):
    priority: zenoh.Priority
    congestion: zenoh.CongestionControl
    express: bool


SETPOINT = QoS(zenoh.Priority.REAL_TIME, zenoh.CongestionControl.DROP, True)
ESTOP = QoS(zenoh.Priority.REAL_TIME, zenoh.CongestionControl.BLOCK, True)
SAMPLE = QoS(zenoh.Priority.INTERACTIVE_HIGH, zenoh.CongestionControl.DROP, True)
STATUS = QoS(zenoh.Priority.DATA, zenoh.CongestionControl.DROP, False)
CLOCK = QoS(zenoh.Priority.DATA_LOW, zenoh.CongestionControl.BLOCK, True)

CDR_ENCODING = "application/cdr"


def cdr_encoding(msgtype: str) -> zenoh.Encoding:
    return zenoh.Encoding.APPLICATION_CDR.with_schema(msgtype)


class Publisher:
    """Publishes messages of ``msgtype`` on ``key``; ``put`` returns the bytes sent.

    Every sample names its type in the encoding (``application/cdr;<msgtype>``) and carries the publisher's id in
    Zenoh's ``source_info``, which a subscriber with an :class:`OwnerWatch` checks.
    """

    def __init__(self, session: zenoh.Session, key: str, msgtype: str, qos: QoS):
        self.key = key
        self.msgtype = msgtype
        self.sent = 0
        warm_up(msgtype)
        self._pub = session.declare_publisher(key, encoding=cdr_encoding(msgtype), priority=qos.priority,
                                              congestion_control=qos.congestion, express=qos.express)
        self._id = self._pub.id

    def put(self, msg: Any) -> bytes:
        payload = encode(msg, self.msgtype)
        self.sent += 1
        self._pub.put(payload, source_info=zenoh.SourceInfo(self._id, self.sent % 2**32))
        return payload

    def close(self) -> None:
        self._pub.undeclare()


class Subscriber:
    """Decodes samples on ``key`` as ``msgtype`` and hands good ones to ``callback(msg, key, t_rx)``.

    ``t_rx`` is the time [s] of arrival on ``clock`` (the wall clock's monotonic time by default). A sample is rejected,
    counted in ``rejected`` and by kind in ``rejects`` (:class:`~cograsp.runtime.bus.messages.Reject`), and never
    reaches the callback when: ``owner`` is given and its sender holds no owner token of that role (``FOREIGN``, checked
    before anything is decoded, so a flood costs little); its encoding names another type, or names none while
    ``require_type`` (``WRONG_TYPE``: by default for the ``cograsp_msgs`` types, which only this project's publishers
    send; the standard ROS types may come through the bridge unnamed); it does not decode (``MALFORMED``); or
    ``validate(msg)`` returns a
    :class:`~cograsp.runtime.bus.messages.Rejection`. A callback may reject too (:meth:`reject`). Nothing a sender does
    raises out of here.
    """

    def __init__(self, session: zenoh.Session, key: str, msgtype: str,
                 callback: Callable[[Any, str, float], None],
                 validate: Callable[[Any], Rejection | None] | None = None, *,
                 owner: OwnerWatch | None = None, require_type: bool | None = None, clock: Clock = WALL):
        self.key = key
        self.clock = clock
        self.msgtype = msgtype
        self.accepted = 0
        self.rejected = 0
        self.rejects: Counter[Reject] = Counter()
        self.owner = owner
        self.require_type = msgtype.startswith("cograsp_msgs/") if require_type is None else require_type
        self._callback = callback
        self._validate = validate
        self._lock = threading.Lock()
        self._encoding = f"{CDR_ENCODING};{msgtype}"
        warm_up(msgtype)
        self._sub = session.declare_subscriber(key, self._sample)

    def reject(self, kind: Reject, detail: str) -> None:
        """Count one payload refused as ``kind`` (a callback that finds fault with a decoded message calls this)."""
        with self._lock:
            self.rejected += 1
            self.rejects[kind] += 1
            n = self.rejected
        if n <= 5 or n % 100 == 0:  # a flood of junk must not flood the log too
            log.warning("%s: rejected payload #%d (%s): %s", self.key, n, kind.name.lower(), detail)

    def _sample(self, sample: zenoh.Sample) -> None:
        t_rx = self.clock.now()
        try:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            if self.owner is not None and not self.owner.owns(sender_id(sample)):
                self.reject(Reject.FOREIGN, f"sent by session {sender_id(sample)}, which does not own the "
                            f"{self.owner.role} keys")
                return
            enc = str(sample.encoding)
            if enc != self._encoding:
                named = enc.startswith(CDR_ENCODING + ";")
                if named or self.require_type:
                    said = enc[len(CDR_ENCODING) + 1:] if named else f"{enc!r} (no type)"
                    self.reject(Reject.WRONG_TYPE, f"encoding says {said}, expected {self.msgtype}")
                    return
            try:
                msg = decode(sample.payload.to_bytes(), self.msgtype)
            except BadPayload as exc:
                self.reject(Reject.MALFORMED, str(exc))
                return
            if self._validate is not None:
                why = self._validate(msg)
                if why is not None:
                    self.reject(why.kind, why.detail)
                    return
            with self._lock:
                self.accepted += 1
            self._callback(msg, str(sample.key_expr), t_rx)
        except Exception as exc:  # a bug downstream is logged and counted, never kills Zenoh's callback thread
            self.reject(Reject.HANDLER_ERROR, repr(exc))

    def close(self) -> None:
        self._sub.undeclare()
