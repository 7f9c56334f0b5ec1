"""The end-to-end demo: the twin and the runtime as separate processes on loopback, the whole mission, a report.

``run_demo`` starts ``cograsp twin serve`` (the twin standing in for both robots' drivers and the motion capture)
and ``cograsp run`` (the onboard runtime, unchanged), and listens itself as a third process: the twin's true poses
(``twin/truth/<body>``), its contact reports (``twin/contacts``) and the mission's state changes
(``mission/state``). When the mission ends it writes, under ``out``:

- ``report.json``: the mission report (phase timings, chosen pair and rank, tracking errors, stops) with the
  twin's view (contacts, where the object ended, the goal check on the true pose);
- ``paths.png``: the executed paths from above, on the map;
- ``run.gif``: the run from above (``gif_fps`` frames per second of mission time, sped up ``gif_speed`` times);
- ``twin.log`` and ``runtime.log``: the two processes' output.

With ``sim_time`` the twin and the runtime run on the twin's simulated clock in lockstep (``--sim-time``:
``cograsp.runtime.bus.sim_clock``), and the demo's own times are simulated seconds too (its session observes the clock).
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import DeployConfig, load_deploy
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import AliveWatch
from cograsp.runtime.bus.pubsub import Subscriber
from cograsp.runtime.bus.session import open_session
from cograsp.runtime.bus.sim_clock import ClockFollower
from cograsp.runtime.clock import WALL, Clock, SimClock
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.errors import CograspError
from cograsp.runtime.mission.errors import BudgetExceeded, Stage, StageError
from cograsp.runtime.mission.executive import GOAL_TOLERANCE
from cograsp.runtime.scene.tasks import load_task

log = logging.getLogger(__name__)



class DemoError(CograspError, RuntimeError):
    """The demo could not run (a process failed to start or exited); ``stage`` says where."""

    def __init__(self, message: str, stage: Stage | None = None):
        super().__init__(message)
        self.stage = stage


class DemoTimeout(DemoError):
    """The demo's ``timeout`` passed in ``stage``."""


class DemoResult(NamedTuple):
    """Attributes:
        ok: the mission ended ``done``, the object's true pose is within the goal tolerance and the twin reported
            no contact.
        mission: the runtime's report (``report.json``'s ``mission``), or {} if it wrote none.
        contacts: the twin's contact reports (dicts).
        object_final: (x, y, yaw) true pose at the end; goal_distance [m].
        files: what was written.
        outcome: ``done`` (the mission ran to its end), ``failed``, ``timeout`` or ``interrupted`` (``OUTCOMES``).
        stage: where it stopped (a ``cograsp.runtime.mission.errors.Stage`` value; "" when done); reason: why.
        decision: the decision's summary as the mission published it ({} before one).
    """

    ok: bool
    mission: dict[str, Any]
    contacts: list[dict[str, Any]]
    object_final: tuple[float, float, float]
    goal_distance: float
    files: dict[str, Path]
    outcome: str = "done"
    stage: str = ""
    reason: str = ""
    decision: dict[str, Any] = {}


class _Recorder:
    """Collects the twin's true poses, its contacts and the mission's states (Zenoh's threads)."""

    def __init__(self, session, keys: Keys, bodies: tuple[str, ...], every: float = 0.05, clock: Clock = WALL):
        self.lock = threading.Lock()
        self.every = every
        self.t0 = clock.now()
        self.poses: dict[str, list[tuple[float, float, float, float]]] = {b: [] for b in bodies}
        self.states: list[tuple[float, dict]] = []
        self.contacts: list[dict] = []
        self._last: dict[str, float] = {}
        self._subs = [Subscriber(session, keys.twin_truth(b), m.MOCAP_BODY, self._pose(b), clock=clock)
                      for b in bodies]
        self._subs.append(Subscriber(session, keys.mission_state, m.STRING, self._state, clock=clock))
        self._subs.append(Subscriber(session, keys.twin_contacts, m.TWIN_CONTACT, self._contact, clock=clock))

    def _pose(self, body: str):
        def handle(msg, _key, t_rx):
            if t_rx - self._last.get(body, -1.0) < self.every:
                return
            self._last[body] = t_rx
            p = msg.pose.pose
            with self.lock:
                self.poses[body].append((t_rx - self.t0, p.position.x, p.position.y, m.quaternion_yaw(p.orientation)))
        return handle

    def _state(self, msg, _key, t_rx):
        try:
            body = json.loads(msg.data)
        except json.JSONDecodeError:
            return
        with self.lock:
            self.states.append((t_rx - self.t0, body))

    def _contact(self, msg, _key, t_rx):
        with self.lock:
            self.contacts.append({"kind": msg.kind, "body_a": msg.body_a, "body_b": msg.body_b,
                                  "sim_time": msg.sim_time, "depth": msg.depth, "t": t_rx - self.t0})

    def close(self) -> None:
        for s in self._subs:
            s.close()


def _cograsp(*args: str) -> list[str]:
    return [sys.executable, "-m", "cograsp.runtime.cli.main", *args]


def _stop(proc: subprocess.Popen, timeout: float = 10.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5.0)


OUTCOMES = ("done", "failed", "timeout", "interrupted")   # how a demo ended (``DemoResult.outcome``)


def run_demo(task: str | Path, out: str | Path, *, deploy: str = "loopback", mission: str = "default",
             model: str | None = None, bases: tuple[float, float, float, float] | None = None,
             timeout: float = 600.0, gif: bool = True, gif_fps: float = 4.0, gif_speed: float = 4.0,
             twin_args: tuple[str, ...] = (), run_args: tuple[str, ...] = (), sim_time: bool = False,
             clock: Callable[[], float] = time.monotonic) -> DemoResult:
    """Run the whole mission of ``task`` in the twin; see the module docstring. ``timeout`` [s] on ``clock`` (wall
    time) covers everything the demo does: choosing the start places, starting the twin, the mission. However it
    ends (done, a failure, the timeout, Ctrl-C: ``KeyboardInterrupt`` is raised again after) it writes the report
    (outcome, the stage it stopped in and why, the decision summary if there was one), the logs and the pictures
    it has poses for."""
    t_end = clock() + timeout
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    situation = load_task(task).situation
    dep: DeployConfig = load_deploy(deploy)
    keys = Keys(dep.fleet)
    files = {"report": out / "report.json", "twin_log": out / "twin.log", "runtime_log": out / "runtime.log"}
    mission_report = out / "mission.json"
    mission_report.unlink(missing_ok=True)
    outcome, stage, reason = "done", "", ""
    session = observer = rec = None
    procs: list[subprocess.Popen] = []
    interrupted: BaseException | None = None

    def left(what: str, stage_now: Stage) -> float:
        remaining = t_end - clock()
        if remaining <= 0:
            raise DemoTimeout(f"the demo did not end within {timeout:g} s ({what})", stage_now)
        return remaining

    try:
        if bases is None:
            stage = Stage.START_PLACES
            log.info("demo: choosing the robots' start places")
            bases = demo_bases(situation, time_limit=left("choosing the start places", stage))
        stage = Stage.TWIN_START
        sim = ("--sim-time",) if sim_time else ()
        twin_cmd = _cograsp("twin", "serve", str(task), "--deploy", deploy, "--bases", *map(str, bases), *sim,
                            *twin_args)
        run_cmd = _cograsp("-v", "run", str(task), "--deploy", deploy, "--mission", mission, "--on-stop",
                           "resume-stale", "--report", str(mission_report), *(("--model", model) if model else ()),
                           *sim, *run_args)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        session = open_session(dep)  # a tool on the bus: connects only
        bus_clock = SimClock() if sim_time else WALL
        observer = ClockFollower(session, keys, bus_clock, take_part=False) if sim_time else None
        rec = _Recorder(session, keys, dep.mocap.bodies, clock=bus_clock)
        with open(files["twin_log"], "w") as twin_log:
            twin = subprocess.Popen(twin_cmd, stdout=twin_log, stderr=subprocess.STDOUT, env=env)
            procs.append(twin)
            log.info("demo: the twin starts (%s)", files["twin_log"])
            wait = min(60.0, left("starting the twin", stage))
            if sim_time:  # the twin holds its first step until the runtime follows its clock: its tokens say it is up
                up = AliveWatch(session, keys.alive_driver("mocap"))
                _wait_for(lambda: up.alive, wait, twin, "the twin's tokens", files["twin_log"], clock, t_end, stage)
                up.close()
            else:
                _wait_for(lambda: rec.poses[dep.mocap.bodies[0]], wait, twin, "the twin to publish poses",
                          files["twin_log"], clock, t_end, stage)
            stage = Stage.MISSION
            with open(files["runtime_log"], "w") as run_log:
                runtime = subprocess.Popen(run_cmd, stdout=run_log, stderr=subprocess.STDOUT, env=env)
            procs.append(runtime)
            log.info("demo: the mission runs (%s)", files["runtime_log"])
            last_note = clock()
            while runtime.poll() is None:
                if twin.poll() is not None:
                    raise DemoError(f"the twin exited ({twin.returncode}) during the mission: see {files['twin_log']}",
                                    stage)
                left(f"the mission was in {_last_state(rec) or 'its start'}; see {files['runtime_log']}", stage)
                if clock() - last_note >= 10.0:
                    last_note = clock()
                    log.info("demo: the mission is in %s", _last_state(rec) or "its start")
                time.sleep(0.1)
            time.sleep(0.5)  # the last poses and contacts
    except DemoTimeout as exc:
        outcome, stage, reason = "timeout", exc.stage, str(exc)
    except StageError as exc:   # a bounded stage of the demo's own (the start places)
        outcome, stage, reason = ("timeout" if isinstance(exc, BudgetExceeded) and exc.unit == "s" else "failed",
                                  exc.stage, str(exc))
    except DemoError as exc:
        outcome, stage, reason = "failed", exc.stage or stage, str(exc)
    except KeyboardInterrupt as exc:
        outcome, reason, interrupted = "interrupted", "interrupted (Ctrl-C)", exc
    finally:
        for p in reversed(procs):
            _stop(p)
        if rec is not None:
            rec.close()
        if observer is not None:
            observer.close()
        if session is not None:
            session.close()
    mission_json = json.loads(mission_report.read_text()) if mission_report.exists() else {}
    states = list(rec.states) if rec is not None else []
    poses = rec.poses if rec is not None else {b: [] for b in dep.mocap.bodies}
    contacts = rec.contacts if rec is not None else []
    if stage == Stage.MISSION:  # where the mission stopped: its report, else the last state it published
        stage = (mission_json.get("stage") or _published(states, "stage")
                 or str(Stage.of_state(_last_state(rec) or "init")))
        if outcome == "done" and mission_json.get("outcome") != "done":
            outcome = "failed"
            reason = mission_json.get("reason") or f"the runtime exited without a report: see {files['runtime_log']}"
        if outcome == "done":
            stage = ""
    obj = poses.get("object") or [(0.0, math.nan, math.nan, math.nan)]
    final = tuple(float(v) for v in obj[-1][1:])
    d = float(np.hypot(final[0] - situation.p_world_goal[0], final[1] - situation.p_world_goal[1]))
    ok = outcome == "done" and mission_json.get("outcome") == "done" and d <= GOAL_TOLERANCE and not contacts
    decision = _published(states, "decision") or {}
    body = {"ok": ok, "outcome": outcome, "stage": str(stage), "reason": reason, "decision": decision,
            "task": str(task), "timeout_s": timeout, "mission": mission_json, "twin": {
                "contacts": contacts, "object_final": final, "goal": list(situation.p_world_goal),
                "goal_distance": d, "goal_tolerance": GOAL_TOLERANCE, "bases_start": list(bases or ())},
            "states": [{"t": t, **st} for t, st in states]}
    atomic_write_bytes(files["report"], json.dumps(body, indent=1, default=lambda v: np.asarray(v).tolist()).encode())
    files = {k: v for k, v in files.items() if v.exists()}
    _pictures(situation, poses, dep, states, out, files, gif and outcome == "done", gif_fps, gif_speed)
    if interrupted is not None:
        raise interrupted
    return DemoResult(ok, mission_json, contacts, final, d, files, outcome, str(stage), reason, decision)


def _pictures(situation, poses, dep, states, out: Path, files: dict, gif: bool, fps: float, speed: float) -> None:
    """paths.png (the map, with whatever paths were recorded) and, for a whole run, run.gif; a picture that cannot
    be drawn is logged, not raised (the report is written already)."""
    from cograsp.runtime.viz.scene_plot import save_figure
    from cograsp.sim_twin.demo_plots import paths_figure, save_gif

    try:
        files["paths"] = save_figure(paths_figure(situation, poses, dep, states), out / "paths.png")
        if gif and any(poses.values()):
            files["gif"] = save_gif(situation, poses, dep, states, out / "run.gif", fps=fps, speed=speed)
    except Exception:
        log.exception("demo: a picture could not be drawn")


def _last_state(rec) -> str:
    if rec is None:
        return ""
    with rec.lock:
        return next((st["state"] for _, st in reversed(rec.states) if "state" in st), "")


def _published(states: list[tuple[float, dict]], key: str):
    """The newest value of ``key`` in the mission's published states, or None."""
    return next((st[key] for _, st in reversed(states) if st.get(key)), None)


def _wait_for(cond, timeout: float, proc: subprocess.Popen, what: str, logfile: Path, clock=time.monotonic,
              t_demo_end: float = math.inf, stage: Stage = Stage.TWIN_START) -> None:
    t_end = clock() + timeout
    while not cond():
        if proc.poll() is not None:
            raise DemoError(f"waiting for {what}: the process exited ({proc.returncode}); see {logfile}:\n"
                            + logfile.read_text()[-2000:], stage)
        if clock() > t_demo_end:
            raise DemoTimeout(f"the demo did not end within its timeout (waiting for {what}; see {logfile})", stage)
        if clock() > t_end:
            raise DemoError(f"waiting for {what}: nothing after {timeout:g} s; see {logfile}", stage)
        time.sleep(0.05)


def demo_bases(situation, time_limit: float = math.inf) -> tuple[float, float, float, float]:
    """Where the robots start: free places near the start table
    (``cograsp.runtime.mission.approach.parking_places``: its approaches counted, within ``time_limit`` [s])."""
    from cograsp.runtime.mission.approach import parking_places

    P = parking_places(situation, 2, time_limit=time_limit)
    return (float(P[0, 0]), float(P[0, 1]), float(P[1, 0]), float(P[1, 1]))
