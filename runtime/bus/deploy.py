"""Deployment configs (``configs/deploy/*.yaml``): how the processes reach each other and drive the hardware.

Two types:

- ``loopback``: every process on one machine, Zenoh peer mode. Each named process listens on its own
  ``tcp/127.0.0.1`` endpoint and connects to every other one (a full mesh: scouting is off, so nobody is found
  any other way). Any non-loopback endpoint is refused.
- ``lab``: Zenoh client mode to the lab's router(s) over mutual TLS, each process shows a certificate of the lab's
  CA whose common name is its identity (:func:`identity`), and the router's access control lets each identity
  publish only its own keys (:func:`cograsp.runtime.bus.session.access_control`). A lab config without ``zenoh.tls`` and
  ``zenoh.access``, or with a router endpoint that is not ``tls/``, is refused.

Multicast and gossip scouting are always off and the Zenoh admin space is closed (see
:mod:`cograsp.runtime.bus.session`).
"""

from __future__ import annotations

import ipaddress
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from cograsp.runtime.config.reader import Fields, Where, load_yaml
from cograsp.runtime.config.resolve import resolve_name
from cograsp.runtime.config.robots import RobotsConfig, load_robots

TYPES = ("loopback", "lab")
MOCAP_SYSTEMS = ("mock", "vicon", "optitrack", "optitrack_closed_source", "qualisys", "vrpn", "nokov",
                 "motionanalysis", "fzmotion")
TRANSPORTS = ("tcp", "tls", "quic", "udp")

# -- what parse_deploy refuses, and why (docs/deploy.md, "What the deploy loader refuses") ----------------------------
#: [s] the longest setpoint_timeout: a driver keeps acting on its newest setpoint this long after setpoints stop, and
#: a Dingo at 1.3 m/s covers 0.65 m in 0.5 s
MAX_SETPOINT_TIMEOUT = 0.5
#: [s] the longest mocap_timeout: the pose loop drives on a pose this old (a frozen capture system)
MAX_MOCAP_TIMEOUT = 0.5
#: [s] the shortest watchdog period: a watchdog looking faster than every millisecond only burns the CPU
MIN_WATCHDOG_PERIOD = 0.001
#: [Hz] driver status rate: below 1 Hz a stopped driver goes unnoticed for seconds; above 200 Hz it floods the bus
STATUS_RATE = (1.0, 200.0)
#: [Hz] the Dingo pose loop and ``cmd_vel`` rate: the Dingo controller runs at 50 Hz and drops commands older than
#: its own timeout; below 10 Hz the base runs on stale commands, above 200 Hz the bridge is flooded
BASE_RATE = (10.0, 200.0)
#: [1/s] the pose-loop gains: above 20 the loop saturates at every step and oscillates
MAX_GAIN = 20.0
MAX_YAW_RATE = 6.2832     # [rad/s] one turn a second; the Dingo-O's own limit is 4 rad/s
MAX_YAW_ACCEL = 20.0      # [rad/s^2]
MAX_ARM_SPEED = 0.5       # [m/s] end-effector speed: the Gen3-lite's own limit is 0.25-0.3 m/s
MAX_ARM_ANGULAR = 3.2     # [rad/s]
#: [s] the Zenoh lease (a hung peer is declared gone after it) and the first reconnection period
MAX_LEASE = 10.0
MAX_RETRY = 10.0
#: multiplies the capture system's positions to give metres: 1 (metres) down to 1e-4 (a tenth of a millimetre)
UNIT_SCALE = (1e-4, 1.0)
MAX_ROBOTS = 8
MAX_BODIES = 64
MAX_OPTIONS = 32
MAX_OPTION_CHARS = 16_384
#: the mocap body the mission reads the carried object from (``cograsp run --object-body``): no base may steer on it
OBJECT_BODY = "object"
#: key segments of the bus a robot may not be named after: its keys would fall among the fleet's own
RESERVED_NAMES = ("mocap", "estop", "mission", "twin", "alive", "owner")
#: robot names, ROS namespaces, mocap body names and process roles: letters, digits, '_' and '-', starting with a
#: letter; a '/' or a wildcard would make them match other keys on the bus (``robot1/x``, ``*``)
NAME_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,63}")
ROLE_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,63}(/[A-Za-z][A-Za-z0-9_-]{0,63})?")
ENV_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,127}")


#: the identity (certificate common name) of the lab router itself
ROUTER_IDENTITY = "router"


@dataclass(frozen=True)
class TlsConfig:
    """Mutual TLS (Zenoh ``transport/link/tls``); relative paths are relative to the deploy file.

    Attributes:
        root_ca_certificate: the lab CA's certificate (PEM): every peer's certificate must be signed by it.
        certificates: folder of each process's certificate and key, ``<identity>.pem`` and ``<identity>.key``
            (:func:`identity`); the router's are ``router.pem`` and ``router.key``.
    """

    root_ca_certificate: Path
    certificates: Path

    def certificate(self, name: str) -> Path:
        return self.certificates / f"{name}.pem"

    def private_key(self, name: str) -> Path:
        return self.certificates / f"{name}.key"


@dataclass(frozen=True)
class AccessConfig:
    """Who may publish what beyond its own keys (the router's access control, by certificate common name).

    Attributes:
        operators: identities of people's tools (``cograsp bus ...``, ``cograsp run command``); a tool opens its
            session as the first of them.
        estop: identities that may publish ``cograsp/<fleet>/estop`` (engage and release): ``runtime`` or
            operators, at least one.
        command: identities that may publish ``cograsp/<fleet>/mission/command`` (``resume``, ``abort``).
    """

    operators: tuple[str, ...]
    estop: tuple[str, ...]
    command: tuple[str, ...]


@dataclass(frozen=True)
class ZenohConfig:
    """Attributes:
        mode: ``peer`` (loopback) or ``client`` (lab).
        endpoints: peer mode: process role -> the endpoint it listens on (``tcp/127.0.0.1:PORT``).
        routers: client mode: router endpoints to connect to.
        lease: Zenoh link lease [s]: a hung (not killed) peer is declared gone after it.
        retry: first reconnection period [s] to an endpoint that is not up yet.
        tls: mutual TLS files (lab), or None.
        access: the router's access control (lab), or None.
    """

    mode: str
    endpoints: dict[str, str] = field(default_factory=dict)
    routers: tuple[str, ...] = ()
    lease: float = 10.0
    retry: float = 0.1
    tls: TlsConfig | None = None
    access: AccessConfig | None = None


@dataclass(frozen=True)
class SafetyConfig:
    """Attributes:
        setpoint_timeout: a driver stops its hardware when its newest setpoint is older than this [s].
        watchdog_period: how often the watchdog looks [s].
        mocap_timeout: the Dingo pose loop stops when its base's mocap pose is older than this [s].
    """

    setpoint_timeout: float = 0.1
    watchdog_period: float = 0.01
    mocap_timeout: float = 0.1


@dataclass(frozen=True)
class BaseDriverConfig:
    """Dingo-O adapter of one robot.

    Attributes:
        namespace: the robot's ROS namespace (``dingo1``): the bridge keys are ``<namespace>/cmd_vel`` etc.
        mocap_body: rigid-body name of this base in the motion-capture system.
        rate: pose-loop and ``cmd_vel`` rate [Hz] (the Dingo controller runs at 50 Hz).
        position_gain: proportional gain of the pose loop [1/s].
        yaw_gain: proportional gain on yaw [1/s].
        max_speed: per-axis speed limit in x and y [m/s] (from the robots config).
        max_accel: per-axis acceleration limit [m/s^2] (from the robots config).
        max_yaw_rate: [rad/s].
        max_yaw_accel: [rad/s^2].
    """

    namespace: str
    mocap_body: str
    rate: float
    position_gain: float
    yaw_gain: float
    max_speed: float
    max_accel: float
    max_yaw_rate: float
    max_yaw_accel: float


@dataclass(frozen=True)
class ArmDriverConfig:
    """Gen3-lite adapter of one robot.

    Attributes:
        address: the arm's IP address or host name; port: Kortex TCP port (10000).
        credentials_env: environment variable holding ``user:password`` (never stored in a config).
        max_linear_speed: end-effector speed limit [m/s] (Gen3-lite: 0.3).
        max_angular_speed: [rad/s].
    """

    address: str
    port: int
    credentials_env: str
    max_linear_speed: float
    max_angular_speed: float


@dataclass(frozen=True)
class RobotDeploy:
    name: str
    base: BaseDriverConfig
    arm: ArmDriverConfig


@dataclass(frozen=True)
class MocapConfig:
    """Attributes:
        system: a ``motioncapture`` backend (:data:`MOCAP_SYSTEMS`).
        hostname: the capture server (not used by ``mock``).
        bodies: the rigid bodies to publish; a body absent from a frame is published as invalid.
        unit_scale: multiplies reported positions to get metres (Vicon SDKs report mm: 0.001).
        options: further string options passed to ``motioncapture.connect``.
    """

    system: str
    hostname: str
    bodies: tuple[str, ...]
    unit_scale: float = 1.0
    options: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class DeployConfig:
    type: str
    fleet: str
    zenoh: ZenohConfig
    safety: SafetyConfig
    status_rate: float
    robots: tuple[RobotDeploy, ...]
    mocap: MocapConfig
    robots_config: RobotsConfig
    source: Path | None = None

    def robot(self, name: str) -> RobotDeploy:
        for r in self.robots:
            if r.name == name:
                return r
        raise Where(self.source).error(
            f"no robot {name!r} (available: {', '.join(r.name for r in self.robots)})", "robots")


def _check_endpoint(value: str, at: Where, key: str | int, loopback: bool) -> str:
    proto, sep, rest = value.partition("/")
    if not sep or proto not in TRANSPORTS or ":" not in rest:
        raise at.error(f"{value!r} is not a Zenoh endpoint like tcp/127.0.0.1:7447 (transports: "
                       f"{', '.join(TRANSPORTS)})", key)
    host, port = rest.rsplit(":", 1)
    host = host.strip("[]")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise at.error(f"{value!r}: port {port!r} is not a TCP/UDP port (1 to 65535)", key)
    if loopback:
        try:
            ok = ipaddress.ip_address(host).is_loopback
        except ValueError:
            ok = host == "localhost"
        if not ok:
            raise at.error(f"{value!r} is not a loopback address (a loopback config allows 127.0.0.0/8, ::1)", key)
    return value


def _parse_zenoh(z: Fields, kind: str, source, robots: list[RobotDeploy]) -> ZenohConfig:
    if kind == "loopback":
        z.check_keys(["mode", "endpoints"], ["lease", "retry"])
        z.string("mode", choices=["peer"])
        e = z.mapping("endpoints")
        if not e.data:
            raise e.error("needs at least one process endpoint")
        for role in e.data:
            if not isinstance(role, str) or not ROLE_PATTERN.fullmatch(role):
                raise e.error(f"{role!r} is not a process role like runtime or robot1/base (letters, digits, '_',"
                              " '-', one '/')", str(role))
        endpoints = {str(role): _check_endpoint(e.string(role), e, role, True) for role in e.data}
        ports = [ep.rsplit(":", 1)[1] for ep in endpoints.values()]
        if len(set(ports)) != len(ports):
            raise e.error("two processes listen on the same port")
        return ZenohConfig("peer", endpoints=endpoints, lease=_lease(z), retry=_retry(z, 0.1))
    z.check_keys(["mode", "routers"], ["lease", "retry", "tls", "access"])
    z.string("mode", choices=["client"])
    for key, why in (("tls", "mutual TLS (root_ca_certificate, certificates): without it any host on the lab network "
                      "joins the bus"),
                     ("access", "the router's access control (operators, estop, command): without it any process "
                      "could publish setpoints or release the e-stop")):
        if not z.has(key):
            raise z.error(f"a lab config needs {why}", key)
    routers = z.raw("routers")
    if not isinstance(routers, list) or not routers:
        raise z.error("expected a non-empty list of router endpoints", "routers")
    r_at = z.child("routers")
    checked = []
    for i, r in enumerate(routers):
        if not isinstance(r, str):
            raise r_at.error("expected a string endpoint", i)
        checked.append(_check_endpoint(r, r_at, i, False))
        if not r.startswith("tls/"):
            raise r_at.error(f"{r!r} is not a tls/ endpoint: the lab bus runs over mutual TLS (zenoh.tls), and a "
                             "router reached in clear text would let any host on the network join it", i)
    t = z.mapping("tls")
    t.check_keys(["root_ca_certificate", "certificates"])
    base = Path(source).resolve().parent if source else Path.cwd()
    tls = TlsConfig((base / t.string("root_ca_certificate")).resolve(), (base / t.string("certificates")).resolve())
    a = z.mapping("access")
    a.check_keys(["operators", "estop", "command"])
    operators = _names(a, "operators", "operator identity", min_count=1)
    taken = set(process_identities(r.name for r in robots)) | {ROUTER_IDENTITY} | \
        {bridge_identity(r.base.namespace) for r in robots}
    for i, op in enumerate(operators):
        if op in taken:
            raise a.child("operators").error(f"{op!r} is the identity of a process of the fleet (taken: "
                                             f"{', '.join(sorted(taken))}): an operator needs its own certificate", i)
    allowed = ("runtime", *operators)
    estop = _names(a, "estop", "identity", min_count=1, choices=allowed,
                   why="nobody could latch or release the e-stop from the bus")
    command = _names(a, "command", "identity", choices=allowed)
    access = AccessConfig(operators, estop, command)
    return ZenohConfig("client", routers=tuple(checked), lease=_lease(z), retry=_retry(z, 0.5), tls=tls,
                       access=access)


def _names(at: Fields, key: str, what: str, *, min_count: int = 0, choices: tuple[str, ...] | None = None,
           why: str = "") -> tuple[str, ...]:
    """A list of distinct identity names at ``at[key]`` (each from ``choices`` when given)."""
    values = at.raw(key)
    if not isinstance(values, list) or len(values) < min_count:
        raise at.error("expected a list of names" + (f" (at least {min_count}" + (f": {why}" if why else "") + ")"
                                                     if min_count else ""), key)
    where = at.child(key)
    for i, v in enumerate(values):
        if not isinstance(v, str) or not NAME_PATTERN.fullmatch(v):
            raise where.error(f"{v!r} is not a {what} (letters, digits, '_' and '-', starting with a letter)", i)
        if choices is not None and v not in choices:
            raise where.error(f"{v!r} is not allowed (allowed: {', '.join(choices)})", i)
        if v in values[:i]:
            raise where.error(f"{v!r} is listed twice", i)
    return tuple(values)


def identity(role: str) -> str:
    """The certificate common name of process ``role`` on the lab bus: the role with '/' as '-' (``robot1/base`` ->
    ``robot1-base``), also the stem of its files in ``zenoh.tls.certificates``."""
    return role.replace("/", "-")


def process_roles(robots: Iterable[str]) -> tuple[str, ...]:
    """The Zenoh roles of a fleet's processes: the runtime, the motion capture, each robot's base and arm."""
    return ("runtime", "mocap", *(f"{r}/{part}" for r in robots for part in ("base", "arm")))


def process_identities(robots: Iterable[str]) -> tuple[str, ...]:
    return tuple(identity(r) for r in process_roles(robots))


def bridge_identity(namespace: str) -> str:
    """The certificate common name of the zenoh-bridge-ros2dds on the robot with ROS namespace ``namespace``."""
    return f"bridge-{namespace}"


def _lease(z: Fields) -> float:
    return z.number("lease", 10.0, positive=True, unit="s", maximum=MAX_LEASE,
                    why="a hung peer keeps its keys this long")


def _retry(z: Fields, default: float) -> float:
    return z.number("retry", default, positive=True, unit="s", maximum=MAX_RETRY,
                    why="the first reconnection period towards a peer not up yet")


def _name(at: Fields, key: str, what: str) -> str:
    value = at.string(key)
    if not NAME_PATTERN.fullmatch(value):
        raise at.error(f"{value!r} is not a {what} name (letters, digits, '_' and '-', starting with a letter, at most"
                       " 64): a '/' or a wildcard would match other keys on the bus", key)
    return value


def _check_mock_bodies(spec: str, at: Fields, key: str) -> None:
    """The mock backend's ``rigid_bodies`` option: ``name(x,y,z,qw,qx,qy,qz);...`` with finite numbers."""
    for k, part in enumerate(p for p in spec.split(";") if p.strip()):
        m = re.fullmatch(r"\s*([^(]+)\(([^)]*)\)\s*", part)
        values = m.group(2).split(",") if m else []
        try:
            numbers = [float(v) for v in values]
        except ValueError:
            numbers = []
        if len(numbers) != 7 or not all(math.isfinite(v) and abs(v) <= 1000.0 for v in numbers):
            raise at.error(f"body {k} {part.strip()!r} is not name(x,y,z,qw,qx,qy,qz) with finite numbers (|v| <= "
                           "1000)", key)


def parse_deploy(data: dict, source: str | Path | None = None) -> DeployConfig:
    f = Fields(data, source)
    f.check_keys(["type", "fleet", "zenoh", "robots", "mocap"], ["robots_config", "safety", "status_rate"])
    kind = f.string("type", choices=TYPES)
    fleet = f.string("fleet")
    if any(c in fleet for c in "/*$?# "):
        raise f.error(f"{fleet!r} must be one key segment (no '/', '*', '$', '?', '#', spaces)", "fleet")
    zenoh_at = f.mapping("zenoh")

    team = load_robots(resolve_name("robots", f.string("robots_config", "dingo_gen3lite"), f, "robots_config"))
    safety = SafetyConfig()
    if f.has("safety"):
        s = f.mapping("safety")
        s.check_keys([], ["setpoint_timeout", "watchdog_period", "mocap_timeout"])
        safety = SafetyConfig(
            setpoint_timeout=s.number("setpoint_timeout", 0.1, positive=True, unit="s", maximum=MAX_SETPOINT_TIMEOUT,
                                      why="a driver acts on its newest setpoint this long after setpoints stop"),
            watchdog_period=s.number("watchdog_period", 0.01, positive=True, unit="s", minimum=MIN_WATCHDOG_PERIOD,
                                     why="a faster watchdog only burns the CPU"),
            mocap_timeout=s.number("mocap_timeout", 0.1, positive=True, unit="s", maximum=MAX_MOCAP_TIMEOUT,
                                   why="the pose loop drives on a mocap pose this old"),
        )
        if safety.watchdog_period >= safety.setpoint_timeout:
            raise s.error(f"must be below setpoint_timeout ({safety.setpoint_timeout:g} s), got "
                          f"{safety.watchdog_period:g} s", "watchdog_period")

    robots = []
    gain = {"positive": True, "unit": "1/s", "maximum": MAX_GAIN, "why": "a higher gain saturates and oscillates"}
    for r in f.items("robots", min_count=1, max_count=MAX_ROBOTS, why="the robots of one fleet"):
        r.check_keys(["name", "base", "arm"])
        name = _name(r, "name", "robot")
        if name in RESERVED_NAMES:
            raise r.error(f"{name!r} is a key segment of the fleet itself (reserved: {', '.join(RESERVED_NAMES)})",
                          "name")
        b = r.mapping("base")
        b.check_keys(["namespace", "mocap_body"], ["rate", "position_gain", "yaw_gain", "max_yaw_rate",
                                                   "max_yaw_accel"])
        base = BaseDriverConfig(
            namespace=_name(b, "namespace", "ROS namespace"), mocap_body=_name(b, "mocap_body", "mocap body"),
            rate=b.number("rate", 50.0, positive=True, unit="Hz", minimum=BASE_RATE[0], maximum=BASE_RATE[1],
                          why="the Dingo controller runs at 50 Hz"),
            position_gain=b.number("position_gain", 2.0, **gain),
            yaw_gain=b.number("yaw_gain", 2.0, **gain),
            max_speed=team.base.max_speed, max_accel=team.base.max_accel,
            max_yaw_rate=b.number("max_yaw_rate", 4.0, positive=True, unit="rad/s", maximum=MAX_YAW_RATE,
                                  why="radians a second; the Dingo-O's own limit is 4"),
            max_yaw_accel=b.number("max_yaw_accel", 2.0, positive=True, unit="rad/s^2", maximum=MAX_YAW_ACCEL,
                                   why="radians a second squared"),
        )
        if base.mocap_body == OBJECT_BODY:
            raise b.error(f"{OBJECT_BODY!r} is the carried object's mocap body: a base steering on it would chase the"
                          " object", "mocap_body")
        a = r.mapping("arm")
        a.check_keys(["address"], ["port", "credentials_env", "max_linear_speed", "max_angular_speed"])
        credentials = a.string("credentials_env", "KINOVA_CREDENTIALS")
        if not ENV_PATTERN.fullmatch(credentials):
            raise a.error(f"{credentials!r} is not an environment variable name (letters, digits, '_')",
                          "credentials_env")
        arm = ArmDriverConfig(
            address=a.string("address"), port=a.integer("port", 10000, minimum=1, maximum=65535, why="a TCP port"),
            credentials_env=credentials,
            max_linear_speed=a.number("max_linear_speed", 0.3, positive=True, unit="m/s", maximum=MAX_ARM_SPEED,
                                      why="metres a second; the Gen3-lite's own limit is 0.25-0.3"),
            max_angular_speed=a.number("max_angular_speed", 1.0, positive=True, unit="rad/s",
                                       maximum=MAX_ARM_ANGULAR, why="radians a second"),
        )
        robots.append(RobotDeploy(name, base, arm))
    names = [r.name for r in robots]
    if len(set(names)) != len(names):
        raise f.error(f"robot names must differ, got {', '.join(names)}", "robots")
    for what, values in (("namespace", [r.base.namespace for r in robots]),
                         ("mocap_body", [r.base.mocap_body for r in robots])):
        for i, v in enumerate(values):
            if v in values[:i]:
                j = values.index(v)
                raise Where(source, f"robots[{i}].base").error(
                    f"{v!r} is also robots[{j}]'s {what}: two bases on one {what} would "
                    + ("both obey the same cmd_vel" if what == "namespace" else "both steer on one pose"), what)
    zenoh_cfg = _parse_zenoh(zenoh_at, kind, source, robots)

    m = f.mapping("mocap")
    m.check_keys(["system", "bodies"], ["hostname", "unit_scale", "options"])
    bodies = m.raw("bodies")
    if not isinstance(bodies, list) or not bodies or not all(isinstance(x, str) and x for x in bodies):
        raise m.error("expected a non-empty list of rigid-body names", "bodies")
    if len(bodies) > MAX_BODIES:
        raise m.error(f"at most {MAX_BODIES} bodies, got {len(bodies)}", "bodies")
    b_at = m.child("bodies")
    for i, body in enumerate(bodies):
        if not NAME_PATTERN.fullmatch(body):
            raise b_at.error(f"{body!r} is not a mocap body name (letters, digits, '_' and '-', starting with a "
                             "letter): a '/' or a wildcard would match other keys on the bus", i)
        if body in bodies[:i]:
            raise b_at.error(f"{body!r} is listed twice", i)
    system = m.string("system", choices=MOCAP_SYSTEMS)
    options = {}
    if m.has("options"):
        o = m.mapping("options")
        if len(o.data) > MAX_OPTIONS:
            raise o.error(f"at most {MAX_OPTIONS} options, got {len(o.data)}")
        for k, v in o.data.items():
            if not isinstance(k, str) or isinstance(v, (bool, list, dict)) or v is None or \
                    not isinstance(v, (str, int, float)):
                raise o.error("expected a string option (motioncapture takes strings), got "
                              f"{type(v).__name__}", str(k))
            if isinstance(v, float) and not math.isfinite(v):
                raise o.error(f"must be finite, got {v}", k)
            if len(str(v)) > MAX_OPTION_CHARS:
                raise o.error(f"is {len(str(v))} characters, more than {MAX_OPTION_CHARS}", k)
            options[k] = str(v)
        if system == "mock" and "rigid_bodies" in options:
            _check_mock_bodies(options["rigid_bodies"], o, "rigid_bodies")
    mocap = MocapConfig(system=system, hostname=m.string("hostname", "localhost"),
                        bodies=tuple(bodies),
                        unit_scale=m.number("unit_scale", 1.0, positive=True, minimum=UNIT_SCALE[0],
                                            maximum=UNIT_SCALE[1],
                                            why="metres per reported unit: 1 for metres, 0.001 for millimetres"),
                        options=options)
    for r in robots:
        if r.base.mocap_body not in mocap.bodies:
            raise Where(source, f"robots[{names.index(r.name)}].base").error(
                f"{r.base.mocap_body!r} is not a mocap body (bodies: {', '.join(mocap.bodies)})", "mocap_body")

    return DeployConfig(type=kind, fleet=fleet, zenoh=zenoh_cfg, safety=safety,
                        status_rate=f.number("status_rate", 10.0, positive=True, unit="Hz", minimum=STATUS_RATE[0],
                                             maximum=STATUS_RATE[1],
                                             why="a slower status hides a stopped driver, a faster one floods the bus"),
                        robots=tuple(robots),
                        mocap=mocap, robots_config=team, source=Path(source) if source else None)


def load_deploy(path: str | Path) -> DeployConfig:
    """Read a deployment config; a bare name (``loopback``) is looked up in ``configs/deploy/``."""
    p = Path(path)
    if not p.suffix and not p.exists():
        p = resolve_name("deploy", str(path), Where(None), "--deploy")
    return parse_deploy(load_yaml(p), p)


def free_loopback_ports(count: int) -> list[int]:
    """``count`` distinct TCP ports free on 127.0.0.1 right now (held open together so they differ)."""
    import socket

    socks = []
    try:
        for _ in range(count):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def write_free_port_copy(dst: str | Path, base: str | Path = "loopback", fleet: str | None = None) -> Path:
    """Write a copy of the loopback config ``base`` to ``dst`` with every endpoint on a free port.

    For tests, benchmarks and CI runs that must not clash with each other or with a running system.
    """
    import yaml

    from cograsp.runtime.config.reader import atomic_write_bytes

    src = Path(base)
    if not src.suffix and not src.exists():
        src = resolve_name("deploy", str(base), Where(None), "base")
    data = load_yaml(src)
    parse_deploy(data, src)  # only a valid loopback config is copied
    if data["type"] != "loopback":
        raise Where(src).error("only a loopback config can be moved to free ports", "type")
    roles = list(data["zenoh"]["endpoints"])
    ports = free_loopback_ports(len(roles))
    data["zenoh"]["endpoints"] = {r: f"tcp/127.0.0.1:{p}" for r, p in zip(roles, ports)}
    if fleet is not None:
        data["fleet"] = fleet
    data["robots_config"] = str(resolve_name("robots", data.get("robots_config", "dingo_gen3lite"), Where(src),
                                             "robots_config"))
    return atomic_write_bytes(dst, yaml.safe_dump(data, sort_keys=False).encode())
