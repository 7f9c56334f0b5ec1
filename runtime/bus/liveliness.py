"""Liveliness tokens and watches: who is up on the bus.

A token disappears a few milliseconds after its process is killed (the TCP link closes) and one lease
(``zenoh.lease``) after it hangs.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import zenoh

log = logging.getLogger(__name__)


class AliveWatch:
    """Tracks whether the token at ``key`` is alive; calls ``on_change(alive)`` from Zenoh's thread on changes.

    Attributes:
        alive: whether the token is there now.
        appeared: how many times it appeared (a restarted runtime counts again).
        since: monotonic time [s] of the last change.
    """

    def __init__(self, session: zenoh.Session, key: str, on_change: Callable[[bool], None] | None = None):
        self.key = key
        self.alive = False
        self.appeared = 0
        self.since = time.monotonic()
        self._on_change = on_change
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        # history=True: a token declared before this watch is reported too
        self._sub = session.liveliness().declare_subscriber(key, self._sample, history=True)

    def _sample(self, sample: zenoh.Sample) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            if alive == self.alive:
                return
            self.alive = alive
            self.since = time.monotonic()
            if alive:
                self.appeared += 1
            self._changed.notify_all()
        log.info("%s %s", self.key, "appeared" if alive else "disappeared")
        if self._on_change is not None:
            try:
                self._on_change(alive)
            except Exception:  # a watcher's bug must not take Zenoh's callback thread down
                log.exception("liveliness callback for %s failed", self.key)

    def wait(self, alive: bool = True, timeout: float = 5.0) -> bool:
        """Block until the token is (or is not) alive; False on timeout."""
        with self._lock:
            return self._changed.wait_for(lambda: self.alive == alive, timeout)

    def close(self) -> None:
        self._sub.undeclare()


def declare_token(session: zenoh.Session, key: str) -> zenoh.LivelinessToken:
    """Declare that this process is alive at ``key``; ``token.undeclare()`` (or closing the session) ends it."""
    return session.liveliness().declare_token(key)
