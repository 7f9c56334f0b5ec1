"""Liveliness tokens and watches: who is up on the bus.

A token disappears a few milliseconds after its process is killed (the TCP link closes) and one lease
(``zenoh.lease``) after it hangs.

Owner tokens (``cograsp/<fleet>/owner/<role>/<zid>``) say which Zenoh session owns a role's keys: every
:class:`cograsp.runtime.bus.pubsub.Publisher` stamps its samples with its session's id (Zenoh ``source_info``), and a
subscriber given an :class:`OwnerWatch` refuses samples from any session that holds no owner token of the role.
This keeps a tool, a test peer or a stray process that merely publishes on a key from moving a robot; it is not
authentication (a peer can declare a token too): that is the router's access control on the lab network.

Roles (:data:`OWNER_ROLES`): ``runtime`` (the setpoints), ``mocap`` (the mocap bodies), ``estop`` (the e-stop: the
tools and processes that may latch or release it, ``cograsp bus estop``), ``command`` (the mission's commands,
``cograsp mission resume|abort``), ``clock`` (the twin's simulated clock).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

import zenoh

from cograsp.runtime.clock import WALL, Clock

log = logging.getLogger(__name__)


class AliveWatch:
    """Tracks whether the token at ``key`` is alive; calls ``on_change(alive)`` from Zenoh's thread on changes.

    Attributes:
        alive: whether the token is there now.
        appeared: how many times it appeared (a restarted runtime counts again).
        since: time [s] of the last change on ``clock`` (monotonic by default).
    """

    def __init__(self, session: zenoh.Session, key: str, on_change: Callable[[bool], None] | None = None,
                 clock: Clock = WALL):
        self.key = key
        self.clock = clock
        self.alive = False
        self.appeared = 0
        self.since = clock.now()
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
            self.since = self.clock.now()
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


def session_id(session: zenoh.Session) -> str:
    """The Zenoh id of ``session`` (hex), as samples it publishes carry it in ``source_info``."""
    return str(session.info.zid())


def sender_id(sample: zenoh.Sample) -> str | None:
    """The Zenoh id (hex) of the session that published ``sample``, or None if the sample does not say."""
    info = sample.source_info
    return None if info is None else str(info.source_id.zid)


class OwnerWatch:
    """The sessions holding an owner token of ``role`` (``keys.owners(role)``), updated from Zenoh's thread."""

    def __init__(self, session: zenoh.Session, keys: Any, role: str):
        self.role = role
        self.key = keys.owners(role)
        self._owners: set[str] = set()
        self._lock = threading.Lock()
        self._sub = session.liveliness().declare_subscriber(self.key, self._sample, history=True)

    def _sample(self, sample: zenoh.Sample) -> None:
        zid = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._owners.add(zid)
            else:
                self._owners.discard(zid)

    def owns(self, zid: str | None) -> bool:
        """Whether the session ``zid`` holds an owner token of the role now."""
        with self._lock:
            return zid is not None and zid in self._owners

    @property
    def owners(self) -> frozenset[str]:
        with self._lock:
            return frozenset(self._owners)

    def close(self) -> None:
        self._sub.undeclare()


class Tokens:
    """Several tokens declared and undeclared together."""

    def __init__(self, *tokens: zenoh.LivelinessToken):
        self._tokens = list(tokens)

    def undeclare(self) -> None:
        while self._tokens:
            self._tokens.pop().undeclare()


OWNER_ROLES = ("runtime", "mocap", "estop", "command", "clock")


def declare_owner(session: zenoh.Session, keys: Any, role: str) -> zenoh.LivelinessToken:
    """Declare that ``session`` owns the keys of ``role`` (one of :data:`OWNER_ROLES`)."""
    if role not in OWNER_ROLES:
        raise ValueError(f"owner role {role!r} is not one of {', '.join(OWNER_ROLES)}")
    return session.liveliness().declare_token(keys.owner(role, session_id(session)))


def declare_runtime(session: zenoh.Session, keys: Any) -> Tokens:
    """The runtime's tokens: the owner token of its setpoints, then ``alive/runtime`` (so that a driver that sees the
    runtime appear knows its owner already); ``undeclare()`` ends both, ``alive/runtime`` first."""
    return Tokens(declare_owner(session, keys, "runtime"), declare_token(session, keys.alive_runtime))
