"""The setpoint streamer and its supervisor: one thread publishes at the setpoint rate, one watches.

The supervisor looks at its own rate (``supervisor.check``, 100 Hz by default, in a second thread); a reason to
stop freezes the program clock at once and sends the holds without waiting for the next tick:
every base is then commanded to its current setpoint with zero feed-forward velocity and every arm holds its tool
target, so both robots stop together and the setpoints stay continuous (the bases were tracking those targets).
Setpoints keep flowing while stopped, so the drivers hold actively instead of timing out. ``resume()`` ramps the
program clock back to full speed over ``RESUME_RAMP`` seconds, so the velocity is continuous too.

Devices the running program leaves out keep their last setpoint; before any program a base holds where motion
capture saw it and an arm gets a zero twist (Kortex holds the arm where it is).

Both threads run on the live system's clock (``cograsp.runtime.clock``) and take part in lockstep on the twin's
simulated clock: a tick and a look each happen at their own simulated time, however loaded the host.
"""

from __future__ import annotations

import logging
import math
import threading
from typing import NamedTuple

import numpy as np

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.pubsub import SETPOINT, Publisher
from cograsp.runtime.bus.stamps import Stamper
from cograsp.runtime.mission.live import LiveSystem
from cograsp.runtime.mission.program import Program, index_at
from cograsp.runtime.mission.supervisor import Supervisor, TrackingSample
from cograsp.runtime.slack_gc import SlackCollector

log = logging.getLogger(__name__)

RESUME_RAMP = 1.0  # [s] from a stop back to the program's full speed


class StopEvent(NamedTuple):
    """Why and when ([s] on the clock) the supervisor stopped the fleet, and in which program at what time [s]."""

    reason: str
    t: float
    program: str
    tau: float


class Streamer:
    """Streams programs to the drivers of ``live.deploy`` at ``rate`` [Hz]; ``start()``, ``run(program)``,
    ``close()``."""

    def __init__(self, live: LiveSystem, supervisor: Supervisor, rate: float = 50.0, base_yaw: float = 0.0):
        self.live = live
        self.clock = clock = live.clock
        self.supervisor = supervisor
        self.rate = rate
        self.dt = 1.0 / rate
        self.base_yaw = base_yaw
        self.robots = [r.name for r in live.deploy.robots]
        keys = live.keys
        self._base_pubs = {r: Publisher(live.session, keys.base_setpoint(r), m.BASE_SETPOINT, SETPOINT)
                           for r in self.robots}
        self._arm_pubs = {r: Publisher(live.session, keys.arm_setpoint(r), m.ARM_SETPOINT, SETPOINT)
                          for r in self.robots}
        self._stamps = {(r, d): Stamper(clock=clock) for r in self.robots for d in ("base", "arm")}
        self.lock = threading.Lock()
        self._publishing = threading.Lock()  # one sender at a time keeps the sequence numbers in order
        self.base_target: dict[str, np.ndarray] = {}        # last commanded position (2,) per robot
        self.arm_target: dict[str, tuple | None] = dict.fromkeys(self.robots)  # (p, quat, gripper) or None
        self.program: Program | None = None
        self.tau = 0.0
        self.scale = 1.0
        self.target_scale = 1.0
        self.stopped: StopEvent | None = None
        self.stops: list[StopEvent] = []
        self.tracking: list[TrackingSample] = []
        self.ticks = 0
        self.late_ticks = 0
        self._done = clock.event()
        self._changed = threading.Condition(self.lock)
        self._closing = clock.event()
        self._thread: threading.Thread | None = None
        self._collector = SlackCollector(min_slack=0.004)

    # -- control from the executive ---------------------------------------------------------------------------------
    def start(self, base_positions: dict[str, np.ndarray]) -> None:
        """Begin streaming holds at ``base_positions`` (robot -> (2,) [m], e.g. the mocap poses)."""
        with self.lock:
            self.base_target = {r: np.asarray(base_positions[r], dtype=float).copy() for r in self.robots}
        # the collector's first sweep of the whole process (Drake, onnxruntime, the plans) holds every thread,
        # Zenoh's callbacks too, for 0.1-0.3 s: it runs before anything is streamed or watched, and the watch
        # starts once the poses are fresh again (a first look at poses aged by it stopped the fleet, standing)
        clock = self.clock
        t0 = clock.now()
        self._collector.start(t0)
        t1 = clock.now()
        missing = self.live.wait_ready(timeout=1.0, max_age=0.5 * self.supervisor.limits.mocap_timeout)
        log.info("collected and froze the process's objects in %.0f ms; poses fresh %.0f ms later%s", 1e3 * (t1 - t0),
                 1e3 * (clock.now() - t1), f" (still missing: {', '.join(missing)})" if missing else "")
        self._thread = threading.Thread(target=self._loop, name="setpoint-streamer", daemon=True)
        self._thread.start()
        self._watcher = threading.Thread(target=self._watch, name="supervisor", daemon=True)
        self._watcher.start()

    def load(self, program: Program) -> None:
        """Make ``program`` the running one, from its start."""
        program.check()
        with self.lock:
            self.program, self.tau = program, 0.0
            self._done.clear()
        log.info("program %s: %.2f s", program.name, program.duration)

    def wait_done(self, timeout: float) -> bool:
        """Block until the program has run to its end (True), or ``timeout`` [s] of running time passed (stopped
        time does not count), or the fleet is stopped, or the streamer closes (False)."""
        budget = timeout
        while budget > 0 and not self._closing.is_set():
            t0 = self.clock.now()
            if self._done.wait(min(0.05, budget)):
                return True
            if self.stopped is not None:
                return False
            budget -= self.clock.now() - t0
        return self._done.is_set()

    def stop(self, reason: str) -> None:
        """Freeze the fleet now (the supervisor calls this; so may anyone)."""
        with self._changed:
            if self.stopped is not None:
                return
            name = self.program.name if self.program else "-"
            ev = StopEvent(reason, self.clock.now(), name, self.tau)
            self.stopped = ev
            self.stops.append(ev)
            self.scale = self.target_scale = 0.0
            self._changed.notify_all()
        log.warning("STOP (%s at %.2f s): %s", ev.program, ev.tau, reason)
        self._publish()  # the hold goes out now, not at the next tick

    def resume(self) -> str | None:
        """Resume after a stop if the supervisor sees nothing wrong; returns what still blocks it, or None."""
        why = self.supervisor.blocking(self)
        if why:
            return why
        with self._changed:
            self.stopped = None
            self.target_scale = 1.0
            self._changed.notify_all()
        log.warning("resumed")
        return None

    # -- the loop ---------------------------------------------------------------------------------------------------
    def _loop(self) -> None:
        with self.clock.attach():
            self._run_loop()

    def _run_loop(self) -> None:
        # the collector's sweeps pause every thread for tens of ms (a driver stops on setpoints 100 ms old)
        clock = self.clock
        t_next = clock.now()
        while not self._closing.is_set():
            delay = t_next - clock.now()
            if self._collector.collect(clock.now(), delay):
                delay = t_next - clock.now()
            if delay > 0:
                if self._closing.wait(delay):
                    break
            elif delay < -self.dt:
                self.late_ticks += 1
                t_next = clock.now()
            t_next += self.dt
            try:
                self._tick()
            except Exception as exc:  # an exception anywhere stops the fleet
                log.exception("streamer tick failed")
                self.stop(f"exception in the setpoint streamer: {exc!r}")

    def _watch(self) -> None:
        """The supervisor's own loop, at its check rate (faster than the setpoints: a stop goes out at once)."""
        clock = self.clock
        period = 1.0 / self.supervisor.limits.check_rate
        with clock.attach():
            t_next = clock.now()
            while not self._closing.wait(max(0.0, t_next - clock.now())):
                t_next = max(t_next + period, clock.now())
                try:
                    reason, sample = self.supervisor.check(self)
                    self.tracking.append(sample)
                except Exception as exc:  # an exception anywhere stops the fleet
                    log.exception("supervisor check failed")
                    reason = f"exception in the supervisor: {exc!r}"
                if reason is not None and self.stopped is None:
                    self.stop(reason)

    def _tick(self) -> None:
        with self.lock:
            if self.scale < self.target_scale:
                self.scale = min(self.target_scale, self.scale + self.dt / RESUME_RAMP)
            p = self.program
            if p is not None and not self._done.is_set():
                self.tau += self.dt * self.scale
                if self.tau >= p.duration:
                    self.tau = p.duration
        self._publish()
        with self.lock:
            if p is not None and self.tau >= p.duration and not self._done.is_set():
                self._done.set()
        self.ticks += 1

    def setpoint_positions(self) -> dict[str, np.ndarray]:
        """The base positions commanded now (robot -> (2,))."""
        with self.lock:
            return {r: v.copy() for r, v in self.base_target.items()}

    def planned_object(self) -> np.ndarray | None:
        with self.lock:
            p = self.program
            if p is None or p.object_xy is None:
                return None
            k, k1, f = index_at(p, self.tau)
            return (1 - f) * p.object_xy[k] + f * p.object_xy[k1]

    def _publish(self) -> None:
        with self._publishing:
            self._publish_locked()

    def _publish_locked(self) -> None:
        ns = self.clock.time_ns()
        with self.lock:
            p, tau, scale = self.program, self.tau, self.scale
            out = []
            for r in self.robots:
                v = np.zeros(2)
                if p is not None and r in p.bases:
                    k, k1, f = index_at(p, tau)
                    tr = p.bases[r]
                    self.base_target[r] = (1 - f) * tr.p[k] + f * tr.p[k1]
                    v = ((1 - f) * tr.v[k] + f * tr.v[k1]) * scale
                if p is not None and r in p.arms:
                    k, k1, f = index_at(p, tau)
                    tr = p.arms[r]
                    q = tr.quat[k1] if f > 0.5 else tr.quat[k]
                    g = tr.gripper[k1] if f > 0.5 else tr.gripper[k]
                    prev = self.arm_target[r]
                    if math.isnan(g) and prev is not None:
                        g = prev[2]
                    self.arm_target[r] = ((1 - f) * tr.p[k] + f * tr.p[k1], q, g)
                out.append((r, self.base_target[r].copy(), v, self.arm_target[r]))
        for r, xy, v, arm in out:
            st = self._stamps[(r, "base")].next()
            self._base_pubs[r].put(m.base_setpoint(st.seq, ns, xy[0], xy[1], self.base_yaw, v[0], v[1], 0.0))
            st = self._stamps[(r, "arm")].next()
            if arm is None:
                self._arm_pubs[r].put(m.arm_setpoint(st.seq, ns, m.MODE_TWIST))
            else:
                pos, quat, g = arm
                self._arm_pubs[r].put(m.arm_setpoint(st.seq, ns, m.MODE_POSE, position=tuple(pos),
                                                     quaternion_xyzw=tuple(quat), gripper=g))

    def close(self) -> None:
        self._closing.set()
        with self._changed:
            self._changed.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._watcher.join(timeout=2.0)
            self._collector.stop()
        for pub in (*self._base_pubs.values(), *self._arm_pubs.values()):
            pub.close()
