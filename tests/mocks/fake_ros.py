"""The ROS side of zenoh-bridge-ros2dds, faked: subscribes to a Dingo's bridge keys and decodes the CDR with
rosbags' own Jazzy typestore (not cograsp's), recording each message with its arrival time."""

from __future__ import annotations

import threading
import time
from typing import Any, NamedTuple

from rosbags.typesys import Stores, get_typestore

_store = get_typestore(Stores.ROS2_JAZZY)


class Received(NamedTuple):
    t: float  # monotonic arrival [s]
    msg: Any


class FakeRosSide:
    """What a Dingo with ROS namespace ``namespace`` receives on ``cmd_vel`` and ``platform/emergency_stop``."""

    def __init__(self, session, namespace: str):
        self.cmd_vel: list[Received] = []
        self.estop: list[Received] = []
        self.undecodable = 0
        self._lock = threading.Lock()
        self._subs = [
            session.declare_subscriber(f"{namespace}/cmd_vel",
                                       lambda s: self._on(s, "geometry_msgs/msg/TwistStamped", self.cmd_vel)),
            session.declare_subscriber(f"{namespace}/platform/emergency_stop",
                                       lambda s: self._on(s, "std_msgs/msg/Bool", self.estop)),
        ]

    def _on(self, sample, msgtype: str, into: list) -> None:
        t = time.monotonic()
        payload = sample.payload.to_bytes()
        try:
            assert payload[:4] == b"\x00\x01\x00\x00", "CDR little-endian encapsulation header"
            msg = _store.deserialize_cdr(payload, msgtype)
        except Exception:
            with self._lock:
                self.undecodable += 1
            return
        with self._lock:
            into.append(Received(t, msg))

    def twists(self) -> list[tuple[float, float, float, float]]:
        """(t, vx, vy, wz) of every cmd_vel so far."""
        with self._lock:
            return [(r.t, r.msg.twist.linear.x, r.msg.twist.linear.y, r.msg.twist.angular.z) for r in self.cmd_vel]

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
