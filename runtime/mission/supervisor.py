"""The safety supervisor: the reasons to stop both robots, checked at every setpoint tick.

Stops on: an e-stop on the bus; a driver's liveliness token gone; a driver whose status stopped arriving
(``STATUS_MISSES`` status periods without one, counted in the time this process ran: a stopped process, SIGSTOP
say, keeps its token for a whole Zenoh lease); a mocap body's pose older than ``mocap_timeout`` (counted in the
time this process ran: see ``LATE_LOOK``), marked invalid, or holding a non-finite number (every comparison with a
NaN is false, so a NaN pose would pass every other check); a base farther than ``base_tracking`` from its
commanded position; during transport, the object farther than ``object_tracking`` from its planned position.
(Exceptions are caught by the streamer and the executive, which stop too.) ``blocking`` says what still keeps a
stopped fleet from resuming. Every age is read on the live system's clock (``cograsp.runtime.clock``).
"""

from __future__ import annotations

import logging
import math
import threading
from collections import deque
from typing import NamedTuple, Protocol

import numpy as np

from cograsp.runtime.mission.config import SupervisorLimits
from cograsp.runtime.mission.live import LiveSystem

log = logging.getLogger(__name__)

#: [s] a look this long after the previous one means this process was not running meanwhile (its CPU or GIL taken,
#: its VM paused): nothing could be received and timestamped in that gap, and whoever sends to it may have been
#: paused with it. Mocap ages are counted in the time this process ran: such pauses (past the look's due time) are
#: left out, so a real loss is stopped at most the pause's length later, never a pause mistaken for one.
LATE_LOOK = 0.03
PAUSES_KEPT = 2.0  # [s] of pause history (a pose older than that is stale whatever the pauses)
STALE_MOCAP = " ms old (limit "  # in a stop reason: a mocap pose older than its limit (and in no other reason)
#: a driver whose status has not arrived for this many status periods (``status_rate`` of the deploy config: 0.5 s
#: at 10 Hz) has stopped publishing: five periods ride through a status or two lost by DROP congestion control
STATUS_MISSES = 5


class TrackingSample(NamedTuple):
    """One tick: time ([s] on the clock), program name, base tracking errors per robot [m], object error [m] (NaN
    outside transport), and where mocap saw the bases (per robot (x, y) [m]) and the object (x, y, yaw)."""

    t: float
    program: str
    base: tuple[float, ...]
    object: float
    base_xy: tuple[tuple[float, float], ...]
    object_pose: tuple[float, float, float]


class Commanded(Protocol):
    """What the supervisor compares the mocap poses with (the setpoint streamer)."""

    program: object  # the running program (with a ``name``), or None

    def setpoint_positions(self) -> dict[str, np.ndarray]:
        """Each robot's commanded base position (x, y), world frame [m]."""

    def planned_object(self) -> np.ndarray | None:
        """The planned object position (x, y), world frame [m], during transport, else None."""


def _finite_pose(pose) -> bool:
    return bool(np.all(np.isfinite(pose.position))) and math.isfinite(pose.yaw)


class Supervisor:
    """Checks ``live`` against ``limits``; ``bodies`` maps each robot to its mocap body and names the object's."""

    def __init__(self, live: LiveSystem, limits: SupervisorLimits, object_body: str = "object"):
        self.live = live
        self.limits = limits
        self.object_body = object_body
        self.base_body = {r.name: r.base.mocap_body for r in live.deploy.robots}
        self._last_look: float | None = None
        self._pauses: deque[tuple[float, float]] = deque()  # (from, to) [s] on the clock this process did not run
        self._pause_lock = threading.Lock()
        self.late_looks = 0  # looks that came late (see LATE_LOOK)

    def running_age(self, t_rx: float, now: float) -> float:
        """Age [s] at ``now`` of a message received at ``t_rx``, less the pauses of this process since then."""
        age = now - t_rx
        with self._pause_lock:
            for t_from, t_to in self._pauses:
                age -= max(0.0, min(t_to, now) - max(t_from, t_rx))
        return age

    def _age_text(self, t_rx: float, now: float) -> str:
        run, raw = self.running_age(t_rx, now), now - t_rx
        paused = f", {1e3 * raw:.0f} ms with this process's pauses" if raw - run > 1e-3 else ""
        return f"{1e3 * run:.0f}{STALE_MOCAP}{1e3 * self.limits.mocap_timeout:.0f} ms{paused})"

    def check(self, streamer: Commanded, now: float | None = None) -> tuple[str | None, TrackingSample]:
        """(the first reason to stop or None, this tick's tracking errors)."""
        now = self.live.clock.now() if now is None else now
        live, lim = self.live, self.limits
        period = 1.0 / lim.check_rate
        with self._pause_lock:  # the watcher and a resume command both look
            last = self._last_look
            late = last is not None and now - last > max(LATE_LOOK, 3.0 * period)
            if late:
                self._pauses.append((last + period, now))
                self.late_looks += 1
            while self._pauses and self._pauses[0][1] < now - PAUSES_KEPT:
                self._pauses.popleft()
            self._last_look = now if last is None else max(now, last)
        if late:
            log.warning("supervisor looked %.0f ms after its last look: this process was paused; mocap ages leave "
                        "the pause out", 1e3 * (now - last))
        reason = None
        if live.estop:
            reason = "e-stop engaged on the bus"
        status_timeout = STATUS_MISSES / live.deploy.status_rate
        for name in live.driver_names:
            if reason is None and not live.alive(name):
                reason = f"driver {name} lost (liveliness token gone)"
            if reason is None:
                silent = self.running_age(live.status_since(name), now)
                if silent > status_timeout:
                    reason = (f"driver {name} silent: no status for {1e3 * silent:.0f} ms (limit "
                              f"{1e3 * status_timeout:.0f} ms)")
        targets = streamer.setpoint_positions()
        errors, seen = [], []
        nan2 = (math.nan, math.nan)
        for robot, body in self.base_body.items():
            pose = live.pose(body)
            if pose is None:
                reason = reason or f"no mocap pose of {body} ({robot})"
                errors.append(math.nan)
                seen.append(nan2)
                continue
            seen.append((float(pose.position[0]), float(pose.position[1])))
            if not _finite_pose(pose):
                reason = reason or f"mocap of {body} ({robot}) not finite"
                errors.append(math.nan)
                continue
            if not pose.valid:
                reason = reason or f"mocap of {body} ({robot}) invalid: the body is not tracked"
            elif self.running_age(pose.t_rx, now) > lim.mocap_timeout:
                reason = reason or f"mocap of {body} ({robot}) is {self._age_text(pose.t_rx, now)}"
            err = float(np.linalg.norm(pose.position[:2] - targets[robot])) if robot in targets else math.nan
            errors.append(err)
            if err > lim.base_tracking:
                reason = reason or (f"{robot} tracking error {100 * err:.1f} cm (limit "
                                    f"{100 * lim.base_tracking:.1f} cm)")
        obj = live.pose(self.object_body)
        obj_err = math.nan
        obj_pose = (math.nan,) * 3 if obj is None else (float(obj.position[0]), float(obj.position[1]), obj.yaw)
        if obj is None:
            reason = reason or f"no mocap pose of {self.object_body}"
        elif not _finite_pose(obj):
            reason = reason or f"mocap of {self.object_body} not finite"
        else:
            if not obj.valid:
                reason = reason or f"mocap of {self.object_body} invalid: the body is not tracked"
            elif self.running_age(obj.t_rx, now) > lim.mocap_timeout:
                reason = reason or f"mocap of {self.object_body} is {self._age_text(obj.t_rx, now)}"
            planned = streamer.planned_object()
            if planned is not None:
                obj_err = float(np.linalg.norm(obj.position[:2] - planned))
                if obj_err > lim.object_tracking:
                    reason = reason or (f"object tracking error {100 * obj_err:.1f} cm (limit "
                                        f"{100 * lim.object_tracking:.1f} cm)")
        program = streamer.program.name if streamer.program else "-"
        return reason, TrackingSample(now, program, tuple(errors), obj_err, tuple(seen), obj_pose)

    def blocking(self, streamer: Commanded) -> str | None:
        """What keeps the fleet from resuming now, or None."""
        reason, _ = self.check(streamer)
        return reason
