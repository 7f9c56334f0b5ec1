"""Faults injected into a serving twin, for fault tests and drills: commands on the twin-only key ``twin/fault``.

``mocap_off BODY`` / ``mocap_on BODY``: the capture system stops (resumes) publishing that body, as when its
markers are occluded for good. ``kill DEVICE`` (``robot1/base``, ``robot2/arm``, ...): the device behaves as its
driver process killed: its liveliness token disappears, it publishes no status and takes no setpoints, and the
hardware stops (a Dingo without ``cmd_vel`` stops; a Kortex arm holds). A killed device stays dead until the twin
restarts. On simulated time the log line of each fault carried out names the simulated time it took effect
(``twin fault: robot2/base killed at 12.3456 s``).
"""

from __future__ import annotations

import logging
import threading
from typing import Any

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.pubsub import Subscriber

log = logging.getLogger(__name__)

COMMANDS = ("mocap_off", "mocap_on", "kill")


class TwinFaults:
    """Listens on ``twin/fault`` for ``server`` (a TwinServer); ``mocap_off`` and ``killed`` are read by it."""

    def __init__(self, server):
        self.server = server
        self.lock = threading.Lock()
        self.mocap_off: set[str] = set()
        self.killed: set[str] = set()
        self.rejected: list[str] = []
        self._sub = Subscriber(server.session, server.keys.twin_fault, m.STRING, self._on_command)

    def _on_command(self, msg: Any, _key: str, _t: float) -> None:
        self.apply(msg.data)

    def apply(self, text: str) -> str | None:
        """Carry out one command; returns why it was refused, or None."""
        parts = text.split()
        if len(parts) != 2 or parts[0] not in COMMANDS:
            why = f"twin fault {text!r} ignored (commands: {', '.join(c + ' NAME' for c in COMMANDS)})"
            log.warning(why)
            self.rejected.append(why)
            return why
        what, name = parts
        if what in ("mocap_off", "mocap_on"):
            if name not in self.server.bodies:
                why = f"twin fault {text!r}: unknown body (bodies: {', '.join(self.server.bodies)})"
                self.rejected.append(why)
                return why
            with self.lock:
                (self.mocap_off.add if what == "mocap_off" else self.mocap_off.discard)(name)
            log.warning("twin fault: mocap of %s %s%s", name, "off" if what == "mocap_off" else "on", self._when())
            return None
        devices = {d.name: d for d in (*self.server.bases, *self.server.arms)}
        if name not in devices:
            why = f"twin fault {text!r}: unknown device (devices: {', '.join(devices)})"
            self.rejected.append(why)
            return why
        with self.lock:
            if name in self.killed:
                return None
            self.killed.add(name)
        dev = devices[name]
        log.warning("twin fault: %s killed%s", name, self._when())
        token = self.server.device_tokens.pop(name, None)
        if token is not None:
            token.undeclare()
        for s in dev.subs:
            s.close()
        dev.subs.clear()
        dev.watchdog.stop("driver process killed (twin fault)")
        return None

    def _when(self) -> str:
        clock = self.server.clock
        return f" at {clock.now():.4f} s" if clock.simulated else ""

    def publishes(self, body_or_device: str) -> bool:
        with self.lock:
            return body_or_device not in self.mocap_off and body_or_device not in self.killed

    def close(self) -> None:
        self._sub.close()
