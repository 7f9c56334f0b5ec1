"""Mission config (``configs/mission/*.yaml``): model, how many ranked pairs to verify, motion limits, supervisor
bounds and the timeout of every state."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

from cograsp.runtime.arm.poses import CARRY_LIFT
from cograsp.runtime.config.reader import Fields, Where, load_yaml
from cograsp.runtime.config.resolve import resolve_name

REPO_ROOT = Path(__file__).resolve().parents[2]

# every state that moves or waits has a timeout [s]; see runtime/mission/executive.py for the states
STATES_WITH_TIMEOUT = ("wait_for_system", "decide", "approach", "reach", "grasp", "lift", "transport", "place",
                       "release", "retreat")

# -- what parse_mission refuses, and why (each as (minimum, maximum, reason); units in the dataclasses' docs) --------
#: the bounds of every number of a sub-mapping; a value outside one would switch a safety check off (a supervisor
#: that never looks, a tracking bound no robot reaches) or is a unit mistake (cm for m, degrees, ms for s)
BOUNDS: dict[str, dict[str, tuple[float, float, str]]] = {
    "motion": {
        "max_speed": (0.0, 3.0, "m/s: the robots config caps it again"),
        "max_accel": (0.0, 5.0, "m/s^2"),
        "max_jerk": (0.0, 50.0, "m/s^3"),
    },
    "arm": {
        "pre_grasp": (0.0, 0.3, "m above the grasp point"),
        "lift": (0.0, 0.5, "m above where the object rested"),
        "max_speed": (0.0, 0.5, "m/s: the Gen3-lite's own limit is 0.25-0.3"),
        "max_accel": (0.0, 2.0, "m/s^2"),
        "max_jerk": (0.0, 20.0, "m/s^3"),
        "close_time": (0.0, 10.0, "s"),
    },
    "supervisor": {
        "mocap_timeout": (0.0, 0.5, "s: both robots keep moving on a pose this old"),
        "base_tracking": (0.0, 0.5, "m: a base this far off its setpoint is not stopped"),
        "object_tracking": (0.0, 0.5, "m: the object this far off its planned position is not stopped"),
        "check_rate": (10.0, 1000.0, "Hz: below 10 Hz a fault goes unseen for more than 0.1 s"),
    },
}
#: [s] the longest timeout of a state: a longer one lets a stuck state hold the robots for hours
MAX_STATE_TIMEOUT = 3600.0
MAX_RETREAT = 2.0          # [m]
MAX_TOP_K = 10_000         # ranked pairs planned: each may take seconds
MAX_SCREENED = 1_000_000   # ranked pairs looked at


@dataclass(frozen=True)
class MotionLimits:
    """Per-axis limits of the base motion of one phase: speed [m/s], acceleration [m/s^2], jerk [m/s^3]."""

    max_speed: float
    max_accel: float
    max_jerk: float


@dataclass(frozen=True)
class ArmMotion:
    """Attributes:
        pre_grasp: the tool waits this far above the grasp point before it descends [m].
        lift: the object is carried at least this far above where it rested [m]: one handle length, so that a
            panel drooping a few degrees in its grasps (the twin's two-arm loop settles 2-4 deg) keeps its unheld
            handles off the table it started on (at 5 cm, 1 of 12 decided novel-object transports touched it).
        max_speed: tool speed of the mission's arm moves [m/s] (the driver clamps to its own limit too).
        max_accel: tool acceleration [m/s^2]; max_jerk: [m/s^3].
        close_time: how long the gripper is given to close or open [s].
    """

    pre_grasp: float = 0.08
    lift: float = CARRY_LIFT
    max_speed: float = 0.2
    max_accel: float = 0.4
    max_jerk: float = 2.0
    close_time: float = 1.0


@dataclass(frozen=True)
class SupervisorLimits:
    """Attributes:
        mocap_timeout: a body's pose older than this stops both robots [s].
        base_tracking: a base farther than this from its setpoint stops both robots [m].
        object_tracking: during transport, the object farther than this from its planned position [m].
        check_rate: how often the supervisor looks [Hz].
    """

    mocap_timeout: float = 0.1
    base_tracking: float = 0.15
    object_tracking: float = 0.2
    check_rate: float = 100.0


@dataclass(frozen=True)
class MissionConfig:
    """Attributes:
        model: the ONNX ranking model (a path; relative paths from the working directory, else the repository).
        top_k: ranked pairs searched by the planner past its start checks and sound prefilters before the
            mission gives up (pairs those prove infeasible, in milliseconds, do not count).
        max_screened: ranked pairs looked at, at most (those proved infeasible included).
        per_grasp_pair: at most this many ranked pairs on the same two grasp points before every other two have
            had their turn (``cograsp.runtime.mission.decide.pair_order``).
        fast_first: each of the top pairs first by the fast judge (no regions, no NLP), the full planner only on
            the pairs it leaves unproved (``cograsp.runtime.mission.decide.verify_in_order``).
        rate: setpoint rate [Hz].
        usage: share of every limit the timed motions may use.
        approach, transport: base limits of those phases (the robots config caps them).
        arm: arm motion settings.
        supervisor: the stop conditions.
        retreat: how far each base backs away from the placed object [m].
        timeouts: state -> timeout [s] (``STATES_WITH_TIMEOUT``).
    """

    model: Path = REPO_ROOT / "models" / "ce_planner.onnx"
    top_k: int = 60
    max_screened: int = 2000
    per_grasp_pair: int = 2
    fast_first: bool = True
    rate: float = 50.0
    usage: float = 0.9
    approach: MotionLimits = MotionLimits(0.4, 0.5, 2.0)
    transport: MotionLimits = MotionLimits(0.25, 0.25, 1.0)
    arm: ArmMotion = ArmMotion()
    supervisor: SupervisorLimits = SupervisorLimits()
    retreat: float = 0.5
    timeouts: dict[str, float] = field(default_factory=lambda: {
        "wait_for_system": 20.0, "decide": 120.0, "approach": 60.0, "reach": 30.0, "grasp": 10.0, "lift": 15.0,
        "transport": 180.0, "place": 15.0, "release": 10.0, "retreat": 30.0})
    source: Path | None = None


def _dataclass_from(cls, f: Fields, defaults, bounds: dict[str, tuple[float, float, str]]):
    names = [x.name for x in fields(cls)]
    f.check_keys([], names)
    values = {}
    for name in names:
        default = getattr(defaults, name)
        lo, hi, why = bounds[name]
        unit = why.split(":")[0]
        values[name] = f.number(name, default, positive=True, minimum=lo or None, maximum=hi, unit=unit,
                                why=why.partition(": ")[2]) if f.has(name) else default
    return cls(**values)


def parse_mission(data: dict, source: str | Path | None = None) -> MissionConfig:
    f = Fields(data, source)
    d = MissionConfig()
    f.check_keys([], ["type", "model", "top_k", "max_screened", "per_grasp_pair", "fast_first", "rate", "usage",
                      "approach", "transport", "arm", "supervisor", "retreat", "timeouts"])
    if f.has("type"):
        f.string("type", choices=["mission"])
    model = d.model
    if f.has("model"):
        p = Path(f.string("model"))
        model = p.resolve() if p.is_absolute() or p.exists() else REPO_ROOT / p
        if not model.is_file():
            raise f.error(f"model file {f.string('model')!r} not found (looked in the working directory and in "
                          f"{REPO_ROOT})", "model")
    usage = f.number("usage", d.usage, positive=True)
    if usage > 1.0:
        raise f.error(f"must be in (0, 1], got {usage:g}", "usage")
    rate = f.number("rate", d.rate, positive=True, unit="Hz")
    if not 10.0 <= rate <= 500.0:
        raise f.error(f"must be within [10, 500] Hz, got {rate:g}", "rate")
    timeouts = dict(d.timeouts)
    if f.has("timeouts"):
        t = f.mapping("timeouts")
        t.check_keys([], STATES_WITH_TIMEOUT)
        for name in STATES_WITH_TIMEOUT:
            if t.has(name):
                timeouts[name] = t.number(name, positive=True, unit="s", maximum=MAX_STATE_TIMEOUT,
                                          why="a stuck state holds the robots this long")
    sub = {}
    for name, cls, bounds in (("approach", MotionLimits, BOUNDS["motion"]),
                              ("transport", MotionLimits, BOUNDS["motion"]), ("arm", ArmMotion, BOUNDS["arm"]),
                              ("supervisor", SupervisorLimits, BOUNDS["supervisor"])):
        sub[name] = _dataclass_from(cls, f.mapping(name), getattr(d, name), bounds) if f.has(name) \
            else getattr(d, name)
    top_k = f.integer("top_k", d.top_k, minimum=1, maximum=MAX_TOP_K, why="each pair may take seconds to plan")
    max_screened = f.integer("max_screened", max(d.max_screened, top_k), minimum=top_k, maximum=MAX_SCREENED)
    per_grasp_pair = f.integer("per_grasp_pair", d.per_grasp_pair, minimum=1, maximum=MAX_TOP_K)
    return MissionConfig(model=model, top_k=top_k, max_screened=max_screened, per_grasp_pair=per_grasp_pair,
                         fast_first=f.boolean("fast_first", d.fast_first), rate=rate, usage=usage,
                         retreat=f.number("retreat", d.retreat, positive=True, unit="m", maximum=MAX_RETREAT,
                                          why="metres each base backs away"), timeouts=timeouts,
                         source=Path(source) if source else None, **sub)


def load_mission(name_or_path: str | Path = "default") -> MissionConfig:
    """A mission config by name (``configs/mission/NAME.yaml``) or path."""
    path = resolve_name("mission", str(name_or_path), Where(None, ""), "mission")
    return parse_mission(load_yaml(path), path)
