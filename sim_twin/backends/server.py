"""``TwinServer``: the twin world in real time on the bus, standing in for the drivers of both robots and the
motion capture (``cograsp twin serve``; docs/twin.md, "Serve").

One process, one Zenoh session (role ``twin`` of the deploy config). It holds the liveliness tokens of every device
it replaces (``<robot>/base``, ``<robot>/arm``, ``mocap``), takes the same setpoint keys with the same rules, and
publishes the same status and mocap keys, so that a runtime cannot tell it from the lab. Everything PyBullet
does happens on the loop's thread; Zenoh's threads and the watchdogs only change the devices' commands under their
locks.

The loop steps the physics at ``physics_hz`` against the monotonic clock; the mocap frames (``mocap_rate``), the
bases' pose loops (their ``rate``), the arms' control ticks (``arm_rate``) and the status messages
(``status_rate``) fall on the physics steps nearest their own periods. A stall longer than ``RESYNC_STEPS``
steps is not caught up in a burst: the clock moves on and the stall is counted.

With ``ServeOptions.sim_time`` (``--sim-time``) the twin runs on simulated time instead, in lockstep with the
processes that follow its clock (``cograsp.runtime.bus.sim_clock``): each step publishes its mocap frames and status,
then its time on ``clock``, and waits until every follower has consumed it before the devices act and the physics
steps; the devices' watchdogs are checked by the loop at every ``safety.watchdog_period`` of simulated time. No
step is ever late, and none is taken while no follower is there.

Contacts: after every physics step the solver's contact points are classified as the replay classifies them
(``cograsp.sim_twin.contacts``), and at every arm control tick the grippers are checked against the object by closest
points (the solver ignores those pairs). Allowed, never reported: a gripper touching the object within
``GRASP_ALLOWANCE`` of the grasp element it holds (or, holding none, of any element: it is closing on one); the
object touching a table or the floor while no gripper holds it (resting before the grasp, dropped after a
release) or while held but not yet lifted clear of its support since the grasp (clear: touching nothing, and
``LIFT_CLEAR`` above where it was when the first gripper closed on it, so a bar that tilts as the first arm starts
to lift is not yet clear). Everything else is a collision:
the first occurrence of each kind and pair of bodies is published on ``twin/contacts``
(``cograsp_msgs/TwinContact``) and kept for :meth:`TwinServer.contacts`, with a count of the checks that saw it.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import zenoh

from cograsp.runtime.arm.poses import HOME_TOOL
from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import DeployConfig
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import declare_owner, declare_token
from cograsp.runtime.bus.pubsub import SAMPLE, STATUS, Publisher, QoS
from cograsp.runtime.bus.session import open_session
from cograsp.runtime.bus.sim_clock import ClockServer
from cograsp.runtime.bus.stamps import Stamper
from cograsp.runtime.clock import NS, WALL, Clock, ManualClock
from cograsp.runtime.errors import CograspError
from cograsp.runtime.geometry.rotations import quaternion_yaw, yaw_quaternion
from cograsp.runtime.scene.situation import Situation
from cograsp.runtime.slack_gc import SlackCollector
from cograsp.sim_twin.arm_ik import ArmIk
from cograsp.sim_twin.backends.arm import TwinArm
from cograsp.sim_twin.backends.base import TwinBase
from cograsp.sim_twin.backends.faults import TwinFaults
from cograsp.sim_twin.backends.mocap_model import MocapModel, MocapNoise
from cograsp.sim_twin.contacts import Contact, ContactLog, gripper_object_contacts, step_contacts
from cograsp.sim_twin.world import BASE_FORCE, LIVE_SOLVER_ITERATIONS, PHYSICS_HZ, TwinWorld

log = logging.getLogger(__name__)

ARM_RATE = 60.0                # [Hz] arm control ticks (IK), as the replay
RESYNC_STEPS = 5               # a loop this many physics steps late moves its clock on instead of bursting
START_CONTACT_TOL = 1e-4       # [m] penetration of a robot at the start that counts as a collision
LIFT_CLEAR = 0.01             # [m] the object counts as lifted clear of its support this far above where it was held
STATS_WINDOW = 60.0            # [s] of step times kept for the percentiles
SLOW_STEP = 0.025              # [s] a physics step that took this long is logged with where its time went
#: contact reports are rare and must not be dropped under load
CONTACT = QoS(zenoh.Priority.DATA_HIGH, zenoh.CongestionControl.BLOCK, True)
SUPPORTS = ("object_table", "object_floor")  # the object on a surface: allowed while it rests there


class TwinServeError(CograspError, ValueError):
    """The twin cannot serve this task and deploy config (with the reason and the option to change)."""


class ServeOptions(NamedTuple):
    """Attributes:
        mocap_rate: simulated motion-capture frame rate [Hz].
        noise: the mocap noise and dropout model.
        seed: seed of the mocap noise.
        physics_hz: physics step rate [Hz].
        arm_rate: arm control (IK) rate [Hz].
        object_body: the mocap rigid-body name of the object.
        bases: start positions ((x1, y1), (x2, y2)) [m] of the bases, or None: the two grasp candidates (paper
            App. A) farthest apart.
        role: the Zenoh role in the deploy config (its listen endpoint in loopback).
        settle: physics time [s] run before going live, so the object comes to rest on its table.
        solver_iterations: PyBullet solver iterations per step (``cograsp.sim_twin.world.LIVE_SOLVER_ITERATIONS``: fewer
            than a replay's, for real time; the held object droops more).
        sim_time: run on simulated time in lockstep with the clock's followers instead of in real time (module
            docstring); loopback deploy configs only.
    """

    mocap_rate: float = 120.0
    noise: MocapNoise = MocapNoise()
    seed: int = 0
    physics_hz: float = PHYSICS_HZ
    arm_rate: float = ARM_RATE
    object_body: str = "object"
    bases: tuple[tuple[float, float], tuple[float, float]] | None = None
    role: str = "twin"
    settle: float = 0.5
    solver_iterations: int = LIVE_SOLVER_ITERATIONS
    sim_time: bool = False


class LoopStats(NamedTuple):
    """What the real-time loop achieved (rates over the wall time, step times over the last minute).

    Attributes:
        duration: wall time served [s].
        physics_rate, mocap_rate, base_rate, arm_rate: achieved rates [Hz] (bases and arms: per device).
        step_p50, step_p99, step_max: work per physics step, bus I/O and control included [s].
        period: the physics period [s]; headroom = 1 - step_p99 / period.
        stalls: times the loop fell more than ``RESYNC_STEPS`` behind and moved its clock on.
        late_p99: how late the steps started after their due time, 99th percentile [s].
        contact_p50, contact_p99: the contact monitor's share of the step work [s] (every step, arm-tick gripper
            checks included).
        simulated: whether the loop ran on simulated time (``duration`` and the rates are then simulated
            seconds, ``wall`` the wall time it took, ``waited`` the steps at which it waited for a follower).
    """

    duration: float
    physics_rate: float
    mocap_rate: float
    base_rate: float
    arm_rate: float
    step_p50: float
    step_p99: float
    step_max: float
    period: float
    stalls: int
    late_p99: float
    contact_p50: float = 0.0
    contact_p99: float = 0.0
    simulated: bool = False
    wall: float = math.nan
    waited: int = 0

    @property
    def headroom(self) -> float:
        return 1.0 - self.step_p99 / self.period

    def describe(self) -> str:
        if self.simulated:  # no step is late on simulated time: no headroom, lateness or stalls to tell
            return (f"{self.duration:.1f} s of simulated time in {self.wall:.1f} s of wall time, waiting for the "
                    f"clock's followers at {self.waited} steps: physics {self.physics_rate:.1f} Hz, mocap "
                    f"{self.mocap_rate:.1f} Hz, base loops {self.base_rate:.1f} Hz, arm ticks {self.arm_rate:.1f} Hz;"
                    f" step work p50 {1e3 * self.step_p50:.3f} ms, p99 {1e3 * self.step_p99:.3f} ms, max "
                    f"{1e3 * self.step_max:.2f} ms; contact monitor p50 {1e3 * self.contact_p50:.3f} ms, p99 "
                    f"{1e3 * self.contact_p99:.3f} ms per step")
        return (f"{self.duration:.1f} s: physics {self.physics_rate:.1f} Hz, mocap {self.mocap_rate:.1f} Hz, "
                f"base loops {self.base_rate:.1f} Hz, arm ticks {self.arm_rate:.1f} Hz; step p50 "
                f"{1e3 * self.step_p50:.3f} ms, p99 {1e3 * self.step_p99:.3f} ms, max {1e3 * self.step_max:.2f} ms "
                f"of {1e3 * self.period:.3f} ms (headroom {100 * self.headroom:.0f} %); start late p99 "
                f"{1e3 * self.late_p99:.3f} ms; {self.stalls} stalls; contact monitor p50 "
                f"{1e3 * self.contact_p50:.3f} ms, p99 {1e3 * self.contact_p99:.3f} ms per step")


def default_bases(situation: Situation) -> tuple[tuple[float, float], tuple[float, float]]:
    """The base positions of the two grasp candidates farthest apart (a formation on opposite sides)."""
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates

    P = sample_grasp_candidates(situation).p_world_base
    if len(P) < 2:
        raise TwinServeError(f"{situation.name}: fewer than two grasp candidates: give the start with --bases")
    d = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=2)
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    return (float(P[i, 0]), float(P[i, 1])), (float(P[j, 0]), float(P[j, 1]))


@dataclass
class _Steps:
    """What the serving loop carries from one physics step to the next: the step [s], per task (mocap, base, arm,
    status) its period [s], when it is next due [s] and how often it ran, the recent steps' work, lateness and
    contact-monitor times [s] (for ``LoopStats``), the garbage collector run in the slack, and the raw pybullet
    module with the world's client id (the hot loop calls it directly)."""

    dt: float
    periods: dict[str, float]
    collector: SlackCollector
    pb: object
    client_id: int
    window: int
    due: dict[str, float] = field(init=False)
    counts: dict[str, int] = field(init=False)
    work: deque[float] = field(init=False)
    late: deque[float] = field(init=False)
    monitor: deque[float] = field(init=False)

    def __post_init__(self):
        self.due = dict.fromkeys(self.periods, 0.0)
        self.counts = dict.fromkeys(self.periods, 0)
        self.work, self.late, self.monitor = (deque(maxlen=self.window) for _ in range(3))


class TwinServer:
    """Serve ``situation`` on the bus of ``deploy``; ``run()`` blocks, ``close()`` ends everything."""

    def __init__(self, situation: Situation, deploy: DeployConfig, options: ServeOptions = ServeOptions()):
        self.situation = situation
        self.deploy = deploy
        self.options = options
        self.keys = Keys(deploy.fleet)
        if len(deploy.robots) != 2:
            raise TwinServeError(f"{deploy.source}: robots: the twin has two robots, the deploy config names "
                                 f"{len(deploy.robots)}")
        base_bodies = {r.base.mocap_body: k for k, r in enumerate(deploy.robots)}
        bodies = deploy.mocap.bodies
        if options.object_body not in bodies:
            raise TwinServeError(f"--object-body {options.object_body!r} is not a mocap body of {deploy.source} "
                                 f"(bodies: {', '.join(bodies)})")
        unknown = [b for b in bodies if b not in base_bodies and b != options.object_body]
        if unknown:
            raise TwinServeError(f"{deploy.source}: mocap.bodies: the twin simulates the bases "
                                 f"({', '.join(base_bodies)}) and the object ({options.object_body}), not "
                                 f"{', '.join(unknown)}")
        for name, rate in (("--mocap-rate", options.mocap_rate), ("--physics-hz", options.physics_hz),
                           ("--arm-rate", options.arm_rate)):
            if not rate > 0:
                raise TwinServeError(f"{name} must be > 0, got {rate}")
        self._base_of_body = base_bodies
        self.bodies = bodies
        self.session = None
        self._tokens = []
        self.bases: list[TwinBase] = []
        self.arms: list[TwinArm] = []
        self._pubs: list[Publisher] = []
        self._closing = threading.Event()
        if options.sim_time and deploy.type != "loopback":
            raise TwinServeError(f"--sim-time: {deploy.source} is a {deploy.type} deploy config; the simulated "
                                 "clock is for loopback configs only")
        #: the twin's clock: the wall clock, or the simulated time of the step the loop is at
        self.clock: Clock = ManualClock() if options.sim_time else WALL
        self.clock_server: ClockServer | None = None
        self.world = TwinWorld(situation, physics_hz=options.physics_hz,
                               solver_iterations=options.solver_iterations)
        self.ik = ArmIk(random_restarts=0)  # real time first (see ArmIk)
        try:
            self._build()
            self._open_bus()
        except BaseException:
            self.close()
            raise

    # -- setting up -----------------------------------------------------------------------------------------------
    def _build(self) -> None:
        w, p, pb = self.world, self.world.p, self.world.pb
        # nothing collides with the drawn floor of the replay world; here a placed object must land somewhere
        self.ground = p.createMultiBody(0.0, p.createCollisionShape(pb.GEOM_PLANE), -1, [0, 0, 0])
        w.obstacle_kind[self.ground] = "floor"
        w.names[(self.ground, -1)] = "floor"
        starts = self.options.bases or default_bases(self.situation)
        lo, hi = self.situation.scene.lower, self.situation.scene.upper
        res = self.ik.solve_grasp(np.array(HOME_TOOL))
        if not res.ok:  # pragma: no cover - a model change would show here first
            raise TwinServeError(f"the arm model does not reach its home pose {HOME_TOOL}")
        self.q_home = res.q
        for k, (robot, xy) in enumerate(zip(w.robots, starts)):
            if not (lo[0] <= xy[0] <= hi[0] and lo[1] <= xy[1] <= hi[1]):
                raise TwinServeError(f"--bases: robot {k + 1} at ({xy[0]:.2f}, {xy[1]:.2f}) is outside the map "
                                     f"[{lo[0]:g}, {hi[0]:g}] x [{lo[1]:g}, {hi[1]:g}]")
            w.set_robot(robot, np.asarray(xy, dtype=float), self.q_home, finger_gap=0.05)
            p.setJointMotorControlArray(robot.body, [robot.base_x, robot.base_y], pb.VELOCITY_CONTROL,
                                        targetVelocities=[0.0, 0.0], forces=[BASE_FORCE] * 2)
            p.setJointMotorControlArray(robot.body, list(robot.arm), pb.POSITION_CONTROL,
                                        targetPositions=list(self.q_home), forces=[40.0] * 6)
        p.performCollisionDetection()
        for robot in w.robots:
            for c in p.getContactPoints(bodyA=robot.body):
                if c[2] != robot.body and c[2] != self.ground and c[8] < -START_CONTACT_TOL:
                    raise TwinServeError(f"--bases: {w.name(c[1], c[3])} starts in contact with "
                                         f"{w.name(c[2], c[4])} ({1000 * -c[8]:.0f} mm deep): choose other starts")
        self.starts = starts
        for _ in range(int(round(self.options.settle * self.options.physics_hz))):
            p.stepSimulation()

    def _open_bus(self) -> None:
        d, o, keys = self.deploy, self.options, self.keys
        self.session = s = open_session(d, o.role)
        for r, handles in zip(d.robots, self.world.robots):
            base = TwinBase(s, keys, d, r.name, handles, self.situation.robots.base.yaw, self.clock)
            base.bind(self.world.pb, self.world.p._client)
            self.bases.append(base)
            self.arms.append(TwinArm(s, keys, d, r.name, handles, self.world, self.q_home, self.ik, self.clock))
        self.mocap = MocapModel(self.bodies, o.noise, o.seed)
        self._mocap_pubs = {b: self._publisher(keys.mocap_body(b), m.MOCAP_BODY, SAMPLE) for b in self.bodies}
        self._truth_pubs = {b: self._publisher(keys.twin_truth(b), m.MOCAP_BODY, SAMPLE) for b in self.bodies}
        self._mocap_status = self._publisher(keys.mocap_status, m.DRIVER_STATUS, STATUS)
        self._contact_pub = self._publisher(keys.twin_contacts, m.TWIN_CONTACT, CONTACT)
        self._contact_stamps = Stamper(clock=self.clock)
        self._contact_log = ContactLog()
        self._contact_lock = threading.Lock()
        self._robot_of = {r.body: r for r in self.world.robots}
        self._lifted = False
        self._z_held: float | None = None  # the object's height when a gripper first held it
        self._mocap_stamps = {b: Stamper(clock=self.clock) for b in self.bodies}
        self._status_stamps = Stamper(clock=self.clock)
        self.frames = 0
        self.device_tokens = {dev.name: declare_token(s, keys.alive_driver(dev.name))
                              for dev in (*self.bases, *self.arms)}
        self._tokens.append(declare_owner(s, keys, "mocap"))  # the mocap driver's part: it owns the body keys
        self._tokens.append(declare_token(s, keys.alive_driver("mocap")))
        self.faults = TwinFaults(self)
        if o.sim_time:
            self.clock_server = ClockServer(s, keys)

    def _publisher(self, key: str, msgtype: str, qos) -> Publisher:
        pub = Publisher(self.session, key, msgtype, qos)
        self._pubs.append(pub)
        return pub

    # -- what the capture system sees -----------------------------------------------------------------------------
    def true_pose(self, body: str) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,) [m], quaternion (x, y, z, w)) of mocap body ``body`` in the simulation."""
        p = self.world.p
        k = self._base_of_body.get(body)
        if k is None:
            pos, quat = p.getBasePositionAndOrientation(self.world.object)
            return np.array(pos), np.array(quat)
        r = self.world.robots[k]
        x = p.getJointState(r.body, r.base_x)[0]
        y = p.getJointState(r.body, r.base_y)[0]
        robots = self.situation.robots
        return np.array([x, y, robots.arm_mount[2]]), np.array(yaw_quaternion(robots.base.yaw))

    def mocap_frame(self) -> None:
        clock = self.clock
        t_frame = clock.now()
        self.frames += 1
        for body in self.bodies:
            pos, quat = self.true_pose(body)
            po, qo, valid = self.mocap.observe(body, pos, quat)
            st = self._mocap_stamps[body].next()
            now = clock.now()
            if not self.faults.publishes(body):
                valid = False  # the base's own loop loses it too; nothing goes on the bus
            else:
                self._mocap_pubs[body].put(m.mocap_body(st.seq, self.frames, st.ns, po, qo, now - t_frame, valid))
            self._truth_pubs[body].put(m.mocap_body(st.seq, self.frames, st.ns, pos, quat, 0.0, True))
            k = self._base_of_body.get(body)
            if k is not None:
                yaw = quaternion_yaw(qo)
                self.bases[k].on_mocap(valid, float(po[0]), float(po[1]), yaw, now)

    def publish_status(self) -> None:
        for dev in (*self.bases, *self.arms):
            if self.faults.publishes(dev.name):
                dev.publish_status()
        st = self._status_stamps.next()
        self._mocap_status.put(m.driver_status(
            st.seq, st.ns, "mocap", m.STATE_ACTIVE,
            detail=f"{self.frames} frames, {self.mocap.invalid} invalid samples (twin)"))

    # -- the loop -------------------------------------------------------------------------------------------------
    def run(self, duration: float | None = None) -> LoopStats:
        """Serve for ``duration`` [s] (simulated with ``sim_time``; None: until :meth:`request_exit`)."""
        o, w = self.options, self.world
        periods = {"mocap": 1.0 / o.mocap_rate, "base": 1.0 / self.deploy.robots[0].base.rate,
                   "arm": 1.0 / o.arm_rate, "status": 1.0 / self.deploy.status_rate}
        # the collector's sweeps stall the loop past the 100 ms a runtime allows mocap: they run in its slack
        steps = _Steps(w.dt, periods, SlackCollector(), w.pb, w.client_id, int(STATS_WINDOW * o.physics_hz))
        collector = steps.collector
        collector.start(0.0)
        # the clock starts after the collector's first full sweep (up to half a second in a large process), so
        # that sweep is neither a stall of the first step nor part of ``duration``
        t_start = time.monotonic()
        t_end = math.inf if duration is None else t_start + duration
        try:
            if self.clock_server is not None:
                return self._sim_loop(steps, duration)
            return self._loop(steps, t_start, t_end)
        finally:
            collector.stop()

    def _loop(self, s: _Steps, t_start: float, t_end: float) -> LoopStats:
        """Real time: each step waits for its due time (``t_start`` [s], monotonic) until ``t_end``."""
        dt, collector, late = s.dt, s.collector, s.late
        t0 = t_start
        step_max = 0.0
        stalls = 0
        k = 0
        self._arm_tick_t = 0.0
        while not self._closing.is_set():
            t_sim = k * dt
            g0 = time.perf_counter()
            delay = t0 + t_sim - time.monotonic()
            if collector.collect(t_sim, delay):
                delay = t0 + t_sim - time.monotonic()
            g1 = time.perf_counter()
            if delay > 0:
                if self._closing.wait(delay):
                    break
                g2 = time.perf_counter()
                delay = t0 + t_sim - time.monotonic()
            else:
                g2 = g1
            if delay < -RESYNC_STEPS * dt:
                t0 -= delay
                stalls += 1
                log.warning("loop stall at t %.2f s: the step started %.0f ms late (collector %.1f ms, wait %.1f ms)",
                            t_sim, -1e3 * delay, 1e3 * (g1 - g0), 1e3 * (g2 - g1))
            now = time.monotonic()
            if now >= t_end:
                break
            late.append(max(0.0, now - (t0 + t_sim)))
            w0 = time.perf_counter()
            marks = [("start", w0)]  # (what ended, when): a slow step is logged with where its time went
            self._frame(s, t_sim, marks)
            self._act_and_step(s, t_sim, now, marks)
            self._status(s, t_sim)
            spent = self._account(s, t_sim, w0, marks)
            step_max = max(step_max, spent)
            k += 1
        wall = max(time.monotonic() - t_start, 1e-9)
        counts = s.counts
        wk = np.array(s.work) if s.work else np.zeros(1)
        lt = np.array(late) if late else np.zeros(1)
        mo = np.array(s.monitor) if s.monitor else np.zeros(1)
        return LoopStats(wall, k / wall, counts["mocap"] / wall, counts["base"] / wall, counts["arm"] / wall,
                         float(np.percentile(wk, 50)), float(np.percentile(wk, 99)), step_max, dt, stalls,
                         float(np.percentile(lt, 99)), float(np.percentile(mo, 50)), float(np.percentile(mo, 99)))

    def _sim_loop(self, s: _Steps, duration: float | None) -> LoopStats:
        """Lockstep on simulated time: each step's frames and status, then its clock and the followers' reports,
        then the watchdogs, the devices and the physics."""
        dt, collector = s.dt, s.collector
        clock, server = self.clock, self.clock_server
        devices = (*self.bases, *self.arms)
        wd_period = self.deploy.safety.watchdog_period
        wd_due = 0.0
        step_max = 0.0
        k = 0
        self._arm_tick_t = 0.0
        t_wall = time.monotonic()
        n_end = math.inf if duration is None else int(round(duration / dt))
        while not self._closing.is_set() and k < n_end:
            t_sim = k * dt
            clock.set(t_sim)
            collector.collect(t_sim, 1.0)  # simulated time stands still while it collects
            w0 = time.perf_counter()
            marks = [("start", w0)]
            self._frame(s, t_sim, marks)
            self._status(s, t_sim)
            if not server.sync(int(round(t_sim * NS)), self._closing):
                break
            w0 = time.perf_counter()  # the wait for the followers is not the step's work
            marks = [("clock", w0)]
            if t_sim >= wd_due:
                for dev in devices:
                    dev.watchdog.check(t_sim)
                wd_due += wd_period
            self._act_and_step(s, t_sim, t_sim, marks)
            step_max = max(step_max, self._account(s, t_sim, w0, marks))
            k += 1
        span = max(k * dt, 1e-9)
        counts = s.counts
        wk = np.array(s.work) if s.work else np.zeros(1)
        mo = np.array(s.monitor) if s.monitor else np.zeros(1)
        return LoopStats(span, k / span, counts["mocap"] / span, counts["base"] / span, counts["arm"] / span,
                         float(np.percentile(wk, 50)), float(np.percentile(wk, 99)), step_max, dt, 0, 0.0,
                         float(np.percentile(mo, 50)), float(np.percentile(mo, 99)), simulated=True,
                         wall=time.monotonic() - t_wall, waited=server.waited)

    def _frame(self, s: _Steps, t_sim, marks) -> None:
        if t_sim >= s.due["mocap"]:
            self.mocap_frame()
            s.due["mocap"] += s.periods["mocap"]
            s.counts["mocap"] += 1
        marks.append(("mocap", time.perf_counter()))

    def _status(self, s: _Steps, t_sim) -> None:
        if t_sim >= s.due["status"]:
            self.publish_status()
            s.due["status"] += s.periods["status"]
            s.counts["status"] += 1

    def _act_and_step(self, s: _Steps, t_sim, now, marks) -> None:
        """The bases' pose loops and the arms' ticks when due, the controllers, one physics step, its contacts."""
        dt, periods, due, counts = s.dt, s.periods, s.due, s.counts
        if t_sim >= due["base"]:
            for b in self.bases:
                b.step(now)
            due["base"] += periods["base"]
            counts["base"] += 1
        marks.append(("bases", time.perf_counter()))
        if t_sim >= due["arm"]:
            for a in self.arms:
                a.control(periods["arm"])
                marks.append((a.name, time.perf_counter()))
            self._arm_tick_t = t_sim
            due["arm"] += periods["arm"]
            counts["arm"] += 1
        fraction = min(1.0, (t_sim + dt - self._arm_tick_t) / periods["arm"])
        for b in self.bases:
            b.drive(now, dt)
        for a in self.arms:
            a.drive(fraction)
        marks.append(("drive", time.perf_counter()))
        s.pb.stepSimulation(physicsClientId=s.client_id)
        c0 = time.perf_counter()
        marks.append(("physics", c0))
        self.check_contacts(t_sim + dt, grippers=self._arm_tick_t == t_sim)
        s.monitor.append(time.perf_counter() - c0)

    def _account(self, s: _Steps, t_sim, w0, marks) -> float:
        """The step's work [s], kept for the percentiles; a slow step is logged with where its time went."""
        t_done = time.perf_counter()
        spent = t_done - w0
        if spent > SLOW_STEP:
            marks.append(("contacts, status", t_done))
            log.warning("slow step at t %.2f s: %.0f ms (%s)", t_sim, 1e3 * spent,
                        ", ".join(f"{name} {1e3 * (t - t_prev):.1f}" for (_, t_prev), (name, t)
                                  in zip(marks, marks[1:]) if t - t_prev > 0.001))
        s.work.append(spent)
        return spent

    # -- contacts -------------------------------------------------------------------------------------------------
    def check_contacts(self, t: float, grippers: bool = True) -> None:
        """Classify the contacts of the last physics step at simulated time ``t`` [s] (the grippers against the
        object too when ``grippers``) and report the new ones; see the module docstring."""
        w = self.world
        held = [a.grasped for a in self.arms]
        holding = any(g is not None for g in held)
        supported = False
        for kind, na, nb, pos, depth, _, _ in step_contacts(w, self._robot_of):
            if kind in SUPPORTS:
                supported = True
                if not (holding and self._lifted):
                    continue
            self._report(t, kind, na, nb, pos, depth)
        # lifted: held, clear of every surface and LIFT_CLEAR up once since the grasp; a release ends it
        z = w.p.getBasePositionAndOrientation(w.object)[0][2]
        if not holding:
            self._z_held = None
        elif self._z_held is None:
            self._z_held = z
        self._lifted = holding and (self._lifted or (not supported and z > self._z_held + LIFT_CLEAR))
        if not grippers:
            return
        p = w.p
        elements = [np.array(p.getLinkState(w.object, link)[4]) for link in w.grasp_links]
        for robot, g in zip(w.robots, held):
            allowed = elements if g is None else [elements[g]]
            for na, nb, pos, depth in gripper_object_contacts(w, robot, allowed):
                self._report(t, "arm_object", na, nb, pos, depth)

    def _report(self, t, kind, na, nb, pos, depth) -> None:
        with self._contact_lock:
            new = self._contact_log.add(t, kind, na, nb, pos, depth)
            index = len(self._contact_log.first)
        if new is None:
            return
        log.warning("contact %d: %s", index, new.describe())
        st = self._contact_stamps.next()
        self._contact_pub.put(m.twin_contact(st.seq, st.ns, index, new.time, new.kind, new.body_a, new.body_b,
                                             new.position, new.amount))

    def contacts(self) -> list[Contact]:
        """The collisions reported so far: the first of each (kind, body_a, body_b), in time order."""
        with self._contact_lock:
            return self._contact_log.events()

    def contact_counts(self) -> dict[tuple[str, str, str], int]:
        """How many checks saw each (kind, body_a, body_b) reported so far."""
        with self._contact_lock:
            return dict(self._contact_log.count)

    def request_exit(self, *_args) -> None:
        self._closing.set()

    def close(self) -> None:
        """Stop every device (as a driver shutting down does), drop the tokens, close the bus and the world."""
        self._closing.set()
        for dev in (*self.bases, *self.arms):
            try:
                dev.watchdog.stop("twin shutting down")
            except Exception:  # keep closing the rest
                log.exception("%s: stop on close failed", dev.name)
        if getattr(self, "faults", None) is not None:
            self.faults.close()
        if self.clock_server is not None:
            self.clock_server.close()
            self.clock_server = None
        for t in (*self._tokens, *getattr(self, "device_tokens", {}).values()):
            t.undeclare()
        self._tokens.clear()
        getattr(self, "device_tokens", {}).clear()
        for dev in (*self.bases, *self.arms):
            dev.close()
        for pub in self._pubs:
            pub.close()
        self._pubs.clear()
        if self.session is not None:
            self.session.close()
            self.session = None
        if self.ik is not None:
            self.ik.close()
            self.ik = None
        if self.world is not None:
            self.world.close()
            self.world = None
