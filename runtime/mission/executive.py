"""The mission executive: an explicit state machine from live poses to a placed object.

States, in order (each logged on entry with its outcome, each with a timeout from the mission config):

    wait_for_system  the mocap and every driver alive, every mocap body tracked
    situation        the situation from live poses: the object on the table under it, the robots where they are
    candidates       grasp candidates (paper App. A)
    ranking          every pair scored by the ONNX CE model, the top k kept
    verify           the planner (App. B) on the ranked pairs, best first, until one is feasible; the transport
                     path timed (Ruckig)
    approach         each base to its grasp base position, one at a time, around everything else
    reach            both tools from home to above their grasp points
    grasp            down to the grasp points, grippers closed
    lift             both tools up to the carry height
    transport        both bases along the verified path, the tools on their grasp points
    place            both tools down to the rest height
    release          grippers open
    retreat          tools up and home, each base backs away from the object
    done             the object's final pose checked against the goal

Terminal outcomes: ``done``, ``failed`` (with the state and reason: nothing moves after a failure) and ``stopped``
(the supervisor stopped the fleet and the mission was aborted instead of resumed). A safe exit from any state is
the hold: the program clock freezes, bases stand at their setpoints, arms hold their tool targets. After a stop
the executive reports why on ``mission/state`` and waits for ``resume`` or ``abort`` on ``mission/command`` (or
aborts at once with ``on_stop="abort"``; with ``on_stop="resume-stale"``, the twin demo's, a stop on a stale mocap
pose resumes by itself once every pose is fresh again, at most ``AUTO_RESUMES`` times, and any other stop aborts).

Timeouts, waits and the transitions' times are read on the live system's clock (``cograsp.runtime.clock``), and the
thread that runs the mission takes part in lockstep on the twin's simulated clock; the planner's verify budget and the
decision's timings are wall-clock compute times in every mode.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import threading
import time
from typing import Any, NamedTuple

import numpy as np

from cograsp.runtime.arm import poses as arm_poses
from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import DeployConfig
from cograsp.runtime.bus.pubsub import STATUS, Publisher, Subscriber
from cograsp.runtime.clock import WALL, Clock
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.mission import motions
from cograsp.runtime.mission.config import MissionConfig
from cograsp.runtime.mission.errors import BudgetExceeded, MissionError, Stage, StageError
from cograsp.runtime.mission.live import LiveSystem
from cograsp.runtime.mission.streamer import Streamer
from cograsp.runtime.mission.supervisor import STALE_MOCAP, Supervisor
from cograsp.runtime.scene.situation import Situation

log = logging.getLogger(__name__)

STATES = ("wait_for_system", "situation", "candidates", "ranking", "verify", "approach", "reach", "grasp", "lift",
          "transport", "place", "release", "retreat", "done")
ON_STOP = ("wait", "abort", "resume-stale")
AUTO_RESUMES = 3        # stale-mocap stops ``resume-stale`` resumes by itself in one mission; the next one aborts
RESUME_CLEAR_S = 0.5    # [s] the supervisor must see nothing wrong this long before ``resume-stale`` resumes
GOAL_TOLERANCE = 0.25  # [m] the object's final position from the goal that counts as delivered
GRASP_FEEDBACK_WAIT = 2.0  # [s] after the close, for every gripper to report holding or empty (status at 10 Hz)


class Transition(NamedTuple):
    """One state visited: name, entry ([s] on the clock), duration [s], outcome (``ok`` or the reason it ended)."""

    state: str
    t_enter: float
    duration: float
    outcome: str


class MissionReport(NamedTuple):
    """What the mission did. ``decision`` holds the pair search: m, ranked pairs, pairs tried, the chosen pair and
    its rank, and the seconds of ranking, planning and timing; ``tracking`` the error statistics per phase."""

    outcome: str
    reason: str
    transitions: list[Transition]
    decision: dict[str, Any]
    tracking: dict[str, Any]
    stops: list[dict[str, Any]]
    goal: dict[str, Any]
    stage: str = ""     # where a mission that did not end ``done`` stopped (a ``Stage`` value), else ""

    def to_json(self) -> dict[str, Any]:
        d = self._asdict()
        d["transitions"] = [t._asdict() for t in self.transitions]
        return d


def grasp_failure(feedback: dict[str, Any]) -> str | None:
    """Why the grasp failed, from each robot's newest arm status (``DriverReport`` or None) after the close: every
    gripper must report ``GraspState.HOLDING`` by its own feedback; None when all do."""
    for r, st in feedback.items():
        grasp = st.grasp if st is not None else m.GraspState.UNKNOWN
        if grasp == m.GraspState.HOLDING:
            continue
        if grasp == m.GraspState.EMPTY:
            return f"{r}: grasp failed: the gripper closed on nothing ({st.detail})"
        return (f"{r}: grasp failed: no gripper feedback of a grasp within {GRASP_FEEDBACK_WAIT:g} s (grasp "
                f"{m.enum_name(m.GraspState, grasp)})")
    return None


class _Failed(Exception):
    def __init__(self, why: str, stage: Stage | None = None):
        super().__init__(why)
        self.stage = stage


class _Aborted(Exception):
    pass


class MissionExecutive:
    """Runs ``situation``'s mission (its scene, object and goal; the start comes from live poses) on ``deploy``.

    Args:
        on_stop: ``wait`` for a command after a supervisor stop, ``abort`` the mission at once, or
            ``resume-stale``: resume by itself after a stale-mocap stop once the poses are fresh (a host pausing the
            twin's process; at most ``AUTO_RESUMES`` times), abort on any other.
        live: an open LiveSystem to use (the executive opens its own by default, on ``clock``).
        clock: what the mission's timeouts and waits read (``cograsp.runtime.clock``; the wall clock by default, a
            :class:`~cograsp.runtime.clock.SimClock` against the twin's simulated clock).
        planner_options: the planner's ``PlannerOptions`` in ``verify`` (its per-pair, region and NLP budgets;
            default ``PlannerOptions()``); approach_budget: each approach and retreat path's ``ApproachBudget``.
    """

    def __init__(self, situation: Situation, deploy: DeployConfig, cfg: MissionConfig, on_stop: str = "wait",
                 object_body: str = "object", live: LiveSystem | None = None, clock: Clock = WALL,
                 planner_options=None, approach_budget=None):
        if on_stop not in ON_STOP:
            raise MissionError(f"on_stop: {on_stop!r} is not allowed (allowed: {', '.join(ON_STOP)})")
        if len(deploy.robots) != 2:
            raise MissionError(f"{deploy.source}: robots: the mission drives two robots, the deploy config names "
                               f"{len(deploy.robots)}")
        if object_body not in deploy.mocap.bodies:
            raise MissionError(f"object body {object_body!r} is not a mocap body of {deploy.source} (bodies: "
                               f"{', '.join(deploy.mocap.bodies)})")
        self.task_situation = situation
        self.deploy = deploy
        self.cfg = cfg
        self.on_stop = on_stop
        self.auto_resumes = 0
        self.object_body = object_body
        self.robots = tuple(r.name for r in deploy.robots)
        self.base_body = {r.name: r.base.mocap_body for r in deploy.robots}
        self.base_yaw = situation.robots.base.yaw
        self.transitions: list[Transition] = []
        self.decision: dict[str, Any] = {}
        self.state = "init"
        self._commands: list[str] = []
        self._command_lock = threading.Lock()
        self._own_live = live is None
        self.live = live or LiveSystem(deploy, clock=clock)
        self.clock = self.live.clock
        self._command_event = self.clock.event()  # set while a command waits in ``_commands``
        self.supervisor = Supervisor(self.live, cfg.supervisor, object_body)
        self.streamer: Streamer | None = None
        self._state_pub = Publisher(self.live.session, self.live.keys.mission_state, m.STRING, STATUS)
        # ``resume`` and ``abort`` only from a session holding a ``command`` owner token (``cograsp mission``)
        self._cmd_sub = Subscriber(self.live.session, self.live.keys.mission_command, m.STRING, self._on_command,
                                   owner=self.live.command_owner, clock=self.clock)
        self.situation: Situation | None = None
        self.timed = None
        self.planner_options = planner_options
        self.approach_budget = approach_budget

    # -- commands ---------------------------------------------------------------------------------------------------
    def _on_command(self, msg: Any, _key: str, _t: float) -> None:
        self.command(msg.data.strip())

    def command(self, what: str) -> None:
        """``resume`` or ``abort`` (from the bus or in-process)."""
        if what not in ("resume", "abort"):
            log.warning("mission command %r ignored (allowed: resume, abort)", what)
            return
        with self._command_lock:
            self._commands.append(what)
            self._command_event.set()

    def _publish_state(self, **extra) -> None:
        body = {"state": self.state, **extra}
        try:
            self._state_pub.put(m.string_msg(json.dumps(body, default=float)))
        except Exception:  # the report must not stop the mission
            log.exception("mission state not published")

    # -- states -----------------------------------------------------------------------------------------------------
    def _enter(self, state: str) -> float:
        self.state = state
        log.info("state -> %s", state)
        self._publish_state()
        return self.clock.now()

    def _leave(self, state: str, t0: float, outcome: str = "ok") -> None:
        self.transitions.append(Transition(state, t0, self.clock.now() - t0, outcome))

    def _timeout(self, state: str) -> float:
        return self.cfg.timeouts.get(state, self.cfg.timeouts.get("decide", 120.0))

    def run(self) -> MissionReport:
        with self.clock.attach():  # simulated time passes only while this thread waits
            return self._run()

    def _run(self) -> MissionReport:
        outcome, reason, stage = "done", "", ""
        t0 = self.clock.now()
        state = "init"
        try:
            for state in STATES:
                t0 = self._enter(state)
                getattr(self, f"_{state}")()
                self._leave(state, t0)
        except _Failed as exc:
            outcome, reason = "failed", f"{state}: {exc}"
            stage = exc.stage if exc.stage is not None else Stage.of_state(state)
            self._leave(state, t0, str(exc))
        except StageError as exc:  # a bounded stage failed or spent its budget: the robots hold
            log.error("mission failed in %s (stage %s): %s", state, exc.stage, exc)
            if self.streamer is not None:
                self.streamer.stop(f"{exc.stage} failed in {state}")
            outcome, reason, stage = "failed", f"{state}: {exc}", exc.stage
            self._leave(state, t0, str(exc))
        except _Aborted as exc:
            outcome, reason, stage = "stopped", f"{state}: {exc}", Stage.of_state(state)
            self._leave(state, t0, str(exc))
        except Exception as exc:  # an exception anywhere stops both robots
            log.exception("mission failed in %s", state)
            if self.streamer is not None:
                self.streamer.stop(f"exception in {state}: {exc!r}")
            outcome, reason, stage = "failed", f"{state}: exception {exc!r}", Stage.of_state(state)
            self._leave(state, t0, repr(exc))
        self.state = outcome
        report = self._report(outcome, reason, str(stage))
        self.report = report
        self._publish_state(reason=reason, stage=str(stage), decision=self.decision_summary())
        log.info("mission %s%s", outcome, f": {reason}" if reason else "")
        return report

    def _fail(self, why: str, stage: Stage | None = None):
        raise _Failed(why, stage)

    def decision_summary(self) -> dict[str, Any]:
        """The decision in a few numbers (what ``mission/state`` carries after ``verify`` and at the end)."""
        keys = ("m", "planner_calls", "planned", "untimed", "chosen_rank", "chosen_pair", "robots", "ranking_s",
                "planning_s", "timing_s", "decision_latency_s", "transport_s", "approach", "reach")
        return {k: self.decision[k] for k in keys if k in self.decision}

    def _wait_for_system(self) -> None:
        from cograsp.runtime.planning.planner import prepare_scene

        # what depends on the scene and the object's shape only is built before the poses come
        self.decision["prepare_s"] = prepare_scene(self.task_situation)
        missing = self.live.wait_ready(self._timeout("wait_for_system"), self.cfg.supervisor.mocap_timeout)
        if missing:
            self._fail(f"not ready after {self._timeout('wait_for_system'):g} s: {'; '.join(missing)}")

    def _situation(self) -> None:
        obj = self.live.pose(self.object_body)
        # the decision's latency, on the wall clock, from the object pose's arrival
        self.t_poses = time.perf_counter() - max(0.0, self.clock.now() - obj.t_rx)
        T = Pose2(float(obj.position[0]), float(obj.position[1]), float(obj.yaw))
        p = np.array([[T.x, T.y]])
        table = next((o.name for o in self.task_situation.scene.obstacles
                      if o.kind == "table" and bool(o.polygon.contains(p)[0])), None)
        if table is None:
            self._fail(f"the object at ({T.x:.2f}, {T.y:.2f}) stands on no table of scene "
                       f"{self.task_situation.scene.name}")
        self.situation = dataclasses.replace(self.task_situation, T_world_object_start=T, start_table=table)
        self.T_object = T  # where the arms find the object: its start pose, then the transport's end pose
        self.p_bases_start = {r: self.live.pose(b).position[:2].copy() for r, b in self.base_body.items()}
        h = arm_poses.grasp_heights(self.situation)
        # the grasp points are where the capture system sees the object, not where the table config says
        z = float(obj.position[2])
        # lifted at least ``arm.lift`` clear of the table: the planner's grasp height may be just above it (the
        # object then clears every obstacle the planner let it pass over, and the table by more)
        # with no table at the goal the object is released at the height it was picked from (where the arms were
        # clear of everything at the grasp) and drops to the floor: lower, an arm's elbow can reach the floor
        place = h.place if h.place_surface != "floor" else z
        self.heights = h._replace(rest=z, pre_grasp=z + self.cfg.arm.pre_grasp,
                                  carry=max(h.carry, z + self.cfg.arm.lift), place=place)
        self.decision["object_start"] = [T.x, T.y, T.yaw, float(obj.position[2])]
        self.decision["table"] = table

    def _candidates(self) -> None:
        from cograsp.runtime.grasping.candidates import sample_grasp_candidates

        self.cands = sample_grasp_candidates(self.situation)
        self.decision["m"] = int(self.cands.m)
        if self.cands.m < 2:
            self._fail(f"{self.cands.m} grasp candidates: no pair to rank")

    def _ranking(self) -> None:
        from cograsp.runtime.mission.decide import pair_order
        from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker

        t = time.perf_counter()
        ranker = OnnxGraspRanker(self.cfg.model)
        t_load = time.perf_counter() - t
        self.ranked, ranking_s = pair_order(self.situation, self.cands, self.cfg.max_screened, "ranked", ranker,
                                            per_grasp_pair=self.cfg.per_grasp_pair)
        self.decision.update(ranking_s=ranking_s, model_load_s=t_load, model=str(self.cfg.model),
                             ranked=self.ranked.tolist())

    def _verify(self) -> None:
        from cograsp.runtime.mission.decide import UNTIMED, accept_seconds, planned_count, verify_in_order
        from cograsp.runtime.planning.planner import CooperativePlanner, PlannerOptions

        self.planner_options = self.planner_options or PlannerOptions()
        # the planner's own budgets (``PlannerOptions``: per pair, its region growth and each NLP solve, bounded in
        # work with wall-clock caps) inside the decision's time limit
        planner = CooperativePlanner(self.situation, self.cands, self.planner_options)
        self.arm_check = planner.arm  # its cold starts serve the reach and the way home too
        budget = self._timeout("verify")
        t_verify = time.monotonic()
        res, rank, tried, planning_s = verify_in_order(self.situation, self.cands, self.ranked, planner=planner,
                                                       deadline=t_verify + budget,
                                                       max_planned=self.cfg.top_k, accept=self._time_transport,
                                                       fast_first=self.cfg.fast_first)
        planned = planned_count(tried)
        untimed = sum(1 for t in tried if t["verdict"] == UNTIMED)
        self.decision.update(planning_s=planning_s, timing_s=accept_seconds(tried), tried=tried,
                             planner_calls=len(tried), planned=planned, untimed=untimed)
        if res is None and time.monotonic() - t_verify > budget and planned < self.cfg.top_k:
            raise BudgetExceeded(f"{Stage.DECISION}: over its time limit of {budget:g} s after {planned} of the top "
                                 f"{self.cfg.top_k} pairs searched: nothing moved", Stage.DECISION, "s",
                                 time.monotonic() - t_verify, budget)
        if res is None:
            why = f", {untimed} of them feasible but not timed inside their corridor" if untimed else ""
            self._fail(f"no feasible pair among the top {self.cfg.top_k} ranked pairs the prefilters leave possible"
                       f" ({planned} searched{why}, {len(tried) - planned} proved infeasible at once): nothing moved")
        self.decision.update(chosen_rank=rank, chosen_pair=[res.i, res.j], grasp_points=list(self.who.grasp_indices),
                             robots=list(self.who.robots), transport_s=self.transport.duration,
                             decision_latency_s=time.perf_counter() - self.t_poses,
                             usage=self.timed.figures.usage._asdict(),
                             deviation=self.timed.figures.deviation._asdict())
        self._publish_state(decision=self.decision_summary())

    def _time_transport(self, res) -> str | None:
        """``verify_in_order``'s accept: the feasible pair's robots assigned and its transport timed (kept on
        self), or why no timing passes the dense re-check (the next ranked pair is then planned)."""
        from cograsp.runtime.errors import TimingError

        p = self.cands.p_world_base[[res.i, res.j]]
        # the robot nearer to candidate i takes it (the planner's robots are interchangeable)
        r1, r2 = self.robots
        straight = np.linalg.norm(self.p_bases_start[r1] - p[0]) + np.linalg.norm(self.p_bases_start[r2] - p[1])
        swapped = np.linalg.norm(self.p_bases_start[r2] - p[0]) + np.linalg.norm(self.p_bases_start[r1] - p[1])
        order = (r1, r2) if straight <= swapped else (r2, r1)
        g = (int(self.cands.grasp_index[res.i]), int(self.cands.grasp_index[res.j]))
        who = motions.Assignment(order, p.copy(), g, self.base_yaw)
        try:
            transport, timed = motions.transport_program(self.situation, res.chain, who, self.cfg,
                                                         formation=res.formation, carry=self.heights.carry)
        except TimingError as exc:
            return str(exc)
        self.who, self.transport, self.timed, self.plan = who, transport, timed, res
        return None

    # -- moving -----------------------------------------------------------------------------------------------------
    def _stream(self, program, state: str) -> None:
        """Run ``program``; a supervisor stop waits for a command (or aborts); a timeout fails the state."""
        s = self.streamer
        deadline = self._timeout(state)
        s.load(program)
        while not s.wait_done(deadline):
            if s.stopped is not None:
                self._handle_stop()
                continue
            s.stop(f"{state} timed out after {deadline:g} s")
            self._fail(f"timed out after {deadline:g} s (program {program.name}, {program.duration:.1f} s)")

    def _handle_stop(self) -> None:
        ev = self.streamer.stopped
        self._publish_state(stopped=ev.reason, program=ev.program, at=ev.tau)
        if self.on_stop == "resume-stale" and STALE_MOCAP in ev.reason and self.auto_resumes < AUTO_RESUMES:
            self._resume_when_clear(ev)
            return
        if self.on_stop != "wait":
            raise _Aborted(ev.reason)
        log.warning("stopped: %s. Send 'resume' or 'abort' on %s (cograsp mission resume|abort)", ev.reason,
                    self.live.keys.mission_command)
        while True:
            self._command_event.wait(0.5)
            with self._command_lock:
                cmd = self._commands.pop(0) if self._commands else None
                if not self._commands:
                    self._command_event.clear()
            if cmd == "abort":
                raise _Aborted(ev.reason)
            if cmd == "resume":
                why = self.streamer.resume()
                if why is None:
                    self._publish_state(resumed=ev.reason)
                    return
                log.warning("cannot resume yet: %s", why)
                self._publish_state(stopped=ev.reason, blocked=why)

    def _resume_when_clear(self, ev) -> None:
        """``resume-stale``: resume once the supervisor has seen nothing wrong for ``RESUME_CLEAR_S``; abort if that
        does not happen within the mocap wait's timeout or an ``abort`` command comes."""
        self.auto_resumes += 1
        log.warning("stopped: %s. Resuming by itself once every pose is fresh (%d of %d)", ev.reason,
                    self.auto_resumes, AUTO_RESUMES)
        clock = self.clock
        deadline = clock.now() + self._timeout("wait_for_system")
        clear_since = None
        while clock.now() < deadline:
            with self._command_lock:
                if "abort" in self._commands:
                    raise _Aborted(ev.reason)
            now = clock.now()
            if self.supervisor.blocking(self.streamer) is None:
                clear_since = now if clear_since is None else clear_since
                if now - clear_since >= RESUME_CLEAR_S and self.streamer.resume() is None:
                    self._publish_state(resumed=ev.reason, auto=True)
                    return
            else:
                clear_since = None
            clock.sleep(0.05)
        raise _Aborted(f"{ev.reason}; the poses were not fresh again within {self._timeout('wait_for_system'):g} s")

    def _ensure_streamer(self) -> None:
        if self.streamer is None:
            self.streamer = Streamer(self.live, self.supervisor, self.cfg.rate, self.base_yaw)
            self.streamer.start(self.p_bases_start)

    def _approach(self) -> None:
        self._ensure_streamer()
        who = self.who
        order = sorted(range(2), key=lambda k: -np.linalg.norm(self.p_bases_start[who.robots[k]] - who.p_world_base[k]))
        here = {r: self.p_bases_start[r].copy() for r in who.robots}
        plans = []
        for k in order:
            r, other = who.robots[k], who.robots[1 - k]
            prog, plan = motions.approach_program(self.situation, r, here[r], who.p_world_base[k], self.cfg,
                                                  other=(other, here[other]),
                                                  T_world_object=self.situation.T_world_object_start,
                                                  budget=self.approach_budget)
            plans.append({"robot": r, "method": plan.method, "length_m": plan.length, "duration_s": plan.duration,
                          "compute_s": plan.compute_time, "work": plan.work})
            self.decision["approach"] = plans
            self._stream(prog, "approach")
            here[r] = who.p_world_base[k].copy()
        self.decision["approach"] = plans

    def _normals(self) -> dict[str, np.ndarray]:
        return {r: motions.normal_at(self.situation, self.who, k, self.T_object) for k, r in
                enumerate(self.who.robots)}

    def _tools(self, z: float) -> dict[str, np.ndarray]:
        return {r: motions.tool_at(self.situation, self.who, k, self.T_object, z) for k, r in
                enumerate(self.who.robots)}

    def _home(self) -> dict[str, np.ndarray]:
        return {r: np.array(arm_poses.HOME_TOOL, dtype=float) for r in self.who.robots}

    def _reach(self) -> None:
        h = self.heights
        goals, why = motions.reach_postures(self.arm_check, self.plan, self.who, self._tools(h.pre_grasp),
                                            self._normals())
        if goals is not None:
            prog = motions.joint_reach_program("reach", {r: arm_poses.home_posture() for r in goals}, goals,
                                               self.cfg, gripper=0.0)
        else:
            log.warning("reach: along arcs about each arm's axis, not into the planner's postures (%s); the arms"
                        " may end on other IK branches than the planner verified", why)
            prog = motions.arm_program("reach", self._home(), self._tools(h.pre_grasp), self.cfg,
                                       gripper=0.0, cylindrical=True, normals=self._normals())
        self.decision["reach"] = "joint_path" if goals is not None else f"arcs ({why})"
        self._stream(prog, "reach")

    def _grasp(self) -> None:
        h = self.heights
        n = self._normals()
        self._stream(motions.arm_program("descend", self._tools(h.pre_grasp), self._tools(h.rest), self.cfg,
                                         gripper=0.0, normals=n), "grasp")
        self._stream(motions.grip_program("close", self._tools(h.rest), 1.0, self.cfg, normals=n), "grasp")
        why = grasp_failure(self._grasp_feedback(self.clock.now()))
        if why is not None:
            self.streamer.stop(why.split(":")[0] + ": grasp failed")
            self._fail(why)

    def _grasp_feedback(self, t_closed: float) -> dict[str, Any]:
        """Each arm's newest status that arrived after ``t_closed`` ([s] on the clock) and reports a settled gripper
        (holding or empty), waiting up to ``GRASP_FEEDBACK_WAIT``; an arm without one by then gets its newest."""
        settled = (m.GraspState.HOLDING, m.GraspState.EMPTY)
        t_end = t_closed + GRASP_FEEDBACK_WAIT
        while True:
            out = {r: self.live.status(f"{r}/arm") for r in self.who.robots}
            if all(st is not None and st.t_rx > t_closed and st.grasp in settled for st in out.values()) \
                    or self.clock.now() >= t_end:
                return out
            self.clock.sleep(0.02)

    def _lift(self) -> None:
        h = self.heights
        self._stream(motions.arm_program("lift", self._tools(h.rest), self._tools(h.carry), self.cfg, gripper=1.0,
                                         normals=self._normals()), "lift")

    def _transport(self) -> None:
        self._stream(self.transport, "transport")
        q_end = self.timed.q[-1]
        self.T_object = Pose2(float(q_end[4]), float(q_end[5]), float(q_end[6]))
        self.who = self.who._replace(p_world_base=q_end[:4].reshape(2, 2).copy())

    def _place(self) -> None:
        h = self.heights
        self._stream(motions.arm_program("place", self._tools(h.carry), self._tools(h.place), self.cfg, gripper=1.0,
                                         normals=self._normals()), "place")

    def _release(self) -> None:
        h = self.heights
        self._stream(motions.grip_program("release", self._tools(h.place), 0.0, self.cfg, normals=self._normals()),
                     "release")

    def _retreat(self) -> None:
        h = self.heights
        n = self._normals()
        self._stream(motions.arm_program("clear", self._tools(h.place), self._tools(h.pre_grasp), self.cfg,
                                         gripper=0.0, normals=n), "retreat")
        # back home on the joint path from the branch the arms carried on (arcs from there may need another)
        starts, why = motions.reach_postures(self.arm_check, self.plan, self.who, self._tools(h.pre_grasp), n,
                                             at="end")
        if starts is not None:
            home = motions.joint_reach_program("home", starts, {r: arm_poses.home_posture() for r in starts},
                                               self.cfg, gripper=0.0)
        else:
            log.warning("home: along arcs about each arm's axis (%s)", why)
            home = motions.arm_program("home", self._tools(h.pre_grasp), self._home(), self.cfg, gripper=0.0,
                                       cylindrical=True, normals=n)
        self._stream(home, "retreat")
        here = {r: self.who.p_world_base[k].copy() for k, r in enumerate(self.who.robots)}
        for k, r in enumerate(self.who.robots):
            other = self.who.robots[1 - k]
            prog, _ = motions.retreat_program(self.situation, r, here[r], self.T_object, self.cfg, (other, here[other]),
                                              budget=self.approach_budget)
            self._stream(prog, "retreat")
            here[r] = prog.bases[r].p[-1].copy()

    def _done(self) -> None:
        obj = self.live.pose(self.object_body)
        goal = np.array(self.situation.p_world_goal)
        d = float(np.linalg.norm(obj.position[:2] - goal))
        self.goal = {"object_final": [float(v) for v in obj.position], "object_final_yaw": obj.yaw,
                     "goal": goal.tolist(), "goal_room": self.situation.goal_room, "distance": d,
                     "reached": d <= GOAL_TOLERANCE}
        if d > GOAL_TOLERANCE:
            self._fail(f"the object ended {d:.2f} m from the goal (tolerance {GOAL_TOLERANCE} m)")

    # -- the report -------------------------------------------------------------------------------------------------
    def _report(self, outcome: str, reason: str, stage: str = "") -> MissionReport:
        tracking: dict[str, Any] = {}
        stops = []
        if self.streamer is not None:
            by_phase: dict[str, list] = {}
            for smp in self.streamer.tracking:
                by_phase.setdefault(smp.program, []).append(smp)
            for phase, samples in by_phase.items():
                b = np.array([s.base for s in samples], dtype=float)
                o = np.array([s.object for s in samples], dtype=float)
                entry = {"ticks": len(samples), "base_max_m": float(np.nanmax(b)) if np.isfinite(b).any() else None,
                         "base_p95_m": float(np.nanpercentile(b, 95)) if np.isfinite(b).any() else None}
                if np.isfinite(o).any():
                    entry.update(object_max_m=float(np.nanmax(o)), object_p95_m=float(np.nanpercentile(o, 95)))
                tracking[phase] = entry
            tracking["late_ticks"] = self.streamer.late_ticks
            stops = [ev._asdict() for ev in self.streamer.stops]
        return MissionReport(outcome, reason, list(self.transitions), dict(self.decision), tracking, stops,
                             getattr(self, "goal", {}), stage)

    def close(self) -> None:
        if self.streamer is not None:
            self.streamer.close()
        for h in (self._cmd_sub, self._state_pub):
            try:
                h.close()
            except Exception:
                pass
        if self._own_live:
            self.live.close()
