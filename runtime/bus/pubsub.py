"""Typed publishers and subscribers: CDR payloads, the right priority and congestion control, bad input counted.

QoS per kind of stream (Zenoh priorities, highest first: REAL_TIME, INTERACTIVE_HIGH, ..., DATA, ..., BACKGROUND):

- setpoints: REAL_TIME, DROP, express. A late setpoint is worthless; the watchdog covers the gap.
- e-stop: REAL_TIME, BLOCK, express. Never dropped.
- mocap samples: INTERACTIVE_HIGH, DROP, express.
- status: DATA, DROP, batched.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any, NamedTuple

import zenoh

from runtime.bus.messages import BadPayload, decode, encode, warm_up

log = logging.getLogger(__name__)


class QoS(NamedTuple):
    priority: zenoh.Priority
    congestion: zenoh.CongestionControl
    express: bool


SETPOINT = QoS(zenoh.Priority.REAL_TIME, zenoh.CongestionControl.DROP, True)
ESTOP = QoS(zenoh.Priority.REAL_TIME, zenoh.CongestionControl.BLOCK, True)
SAMPLE = QoS(zenoh.Priority.INTERACTIVE_HIGH, zenoh.CongestionControl.DROP, True)
STATUS = QoS(zenoh.Priority.DATA, zenoh.CongestionControl.DROP, False)

CDR_ENCODING = "application/cdr"


def cdr_encoding(msgtype: str) -> zenoh.Encoding:
    return zenoh.Encoding.APPLICATION_CDR.with_schema(msgtype)


class Publisher:
    """Publishes messages of ``msgtype`` on ``key``; ``put`` returns the bytes sent."""

    def __init__(self, session: zenoh.Session, key: str, msgtype: str, qos: QoS):
        self.key = key
        self.msgtype = msgtype
        self.sent = 0
        warm_up(msgtype)
        self._pub = session.declare_publisher(key, encoding=cdr_encoding(msgtype), priority=qos.priority,
                                              congestion_control=qos.congestion, express=qos.express)

    def put(self, msg: Any) -> bytes:
        payload = encode(msg, self.msgtype)
        self._pub.put(payload)
        self.sent += 1
        return payload

    def close(self) -> None:
        self._pub.undeclare()


class Subscriber:
    """Decodes samples on ``key`` as ``msgtype`` and hands good ones to ``callback(msg, key, t_rx)``.

    ``t_rx`` is the monotonic time [s] of arrival. A payload that does not decode, names another type in its
    encoding, or fails ``validate(msg)`` (which returns a reason or None) is rejected and counted in
    ``rejected`` / ``reasons``; nothing a sender does raises out of here.
    """

    def __init__(self, session: zenoh.Session, key: str, msgtype: str,
                 callback: Callable[[Any, str, float], None],
                 validate: Callable[[Any], str | None] | None = None):
        self.key = key
        self.msgtype = msgtype
        self.accepted = 0
        self.rejected = 0
        self.reasons: Counter[str] = Counter()
        self._callback = callback
        self._validate = validate
        self._lock = threading.Lock()
        warm_up(msgtype)
        self._sub = session.declare_subscriber(key, self._sample)

    def _reject(self, reason: str, detail: str) -> None:
        with self._lock:
            self.rejected += 1
            self.reasons[reason] += 1
            n = self.rejected
        if n <= 5 or n % 100 == 0:  # a flood of junk must not flood the log too
            log.warning("%s: rejected payload #%d (%s): %s", self.key, n, reason, detail)

    def _sample(self, sample: zenoh.Sample) -> None:
        t_rx = time.monotonic()
        try:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            enc = str(sample.encoding)
            if enc.startswith(CDR_ENCODING + ";") and enc[len(CDR_ENCODING) + 1:] != self.msgtype:
                self._reject("wrong type", f"encoding says {enc[len(CDR_ENCODING) + 1:]}, expected {self.msgtype}")
                return
            try:
                msg = decode(sample.payload.to_bytes(), self.msgtype)
            except BadPayload as exc:
                self._reject("malformed", str(exc))
                return
            if self._validate is not None:
                reason = self._validate(msg)
                if reason is not None:
                    self._reject(reason, reason)
                    return
            with self._lock:
                self.accepted += 1
            self._callback(msg, str(sample.key_expr), t_rx)
        except Exception as exc:  # a bug downstream is logged and counted, never kills Zenoh's callback thread
            self._reject("handler error", repr(exc))

    def close(self) -> None:
        self._sub.undeclare()
