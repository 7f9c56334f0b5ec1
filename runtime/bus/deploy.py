"""Deployment configs (``configs/deploy/*.yaml``): how the processes reach each other and drive the hardware.

Two types:

- ``loopback``: every process on one machine, Zenoh peer mode. Each named process listens on its own
  ``tcp/127.0.0.1`` endpoint and connects to every other one (a full mesh: scouting is off, so nobody is found
  any other way). Any non-loopback endpoint is refused.
- ``lab``: Zenoh client mode to the lab's router(s), optionally over TLS.

Multicast and gossip scouting are always off (see :mod:`runtime.bus.session`).
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass, field
from pathlib import Path

from runtime.config.reader import Fields, Where, load_yaml
from runtime.config.resolve import resolve_name
from runtime.config.robots import RobotsConfig, load_robots

TYPES = ("loopback", "lab")
MOCAP_SYSTEMS = ("mock", "vicon", "optitrack", "optitrack_closed_source", "qualisys", "vrpn", "nokov",
                 "motionanalysis", "fzmotion")
TRANSPORTS = ("tcp", "tls", "quic", "udp")


@dataclass(frozen=True)
class TlsConfig:
    """Paths of the TLS files (Zenoh ``transport/link/tls``); relative paths are relative to the deploy file."""

    root_ca_certificate: Path
    connect_certificate: Path | None = None
    connect_private_key: Path | None = None


@dataclass(frozen=True)
class ZenohConfig:
    """Attributes:
        mode: ``peer`` (loopback) or ``client`` (lab).
        endpoints: peer mode: process role -> the endpoint it listens on (``tcp/127.0.0.1:PORT``).
        routers: client mode: router endpoints to connect to.
        lease: Zenoh link lease [s]: a hung (not killed) peer is declared gone after it.
        retry: first reconnection period [s] to an endpoint that is not up yet.
        tls: TLS files, or None.
    """

    mode: str
    endpoints: dict[str, str] = field(default_factory=dict)
    routers: tuple[str, ...] = ()
    lease: float = 10.0
    retry: float = 0.1
    tls: TlsConfig | None = None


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
    host = rest.rsplit(":", 1)[0].strip("[]")
    if loopback:
        try:
            ok = ipaddress.ip_address(host).is_loopback
        except ValueError:
            ok = host == "localhost"
        if not ok:
            raise at.error(f"{value!r} is not a loopback address (a loopback config allows 127.0.0.0/8, ::1)", key)
    return value


def _parse_zenoh(z: Fields, kind: str, source) -> ZenohConfig:
    if kind == "loopback":
        z.check_keys(["mode", "endpoints"], ["lease", "retry"])
        z.string("mode", choices=["peer"])
        e = z.mapping("endpoints")
        if not e.data:
            raise e.error("needs at least one process endpoint")
        endpoints = {str(role): _check_endpoint(e.string(role), e, role, True) for role in e.data}
        ports = [ep.rsplit(":", 1)[1] for ep in endpoints.values()]
        if len(set(ports)) != len(ports):
            raise e.error("two processes listen on the same port")
        return ZenohConfig("peer", endpoints=endpoints, lease=z.number("lease", 10.0, positive=True, unit="s"),
                           retry=z.number("retry", 0.1, positive=True, unit="s"))
    z.check_keys(["mode", "routers"], ["lease", "retry", "tls"])
    z.string("mode", choices=["client"])
    routers = z.raw("routers")
    if not isinstance(routers, list) or not routers:
        raise z.error("expected a non-empty list of router endpoints", "routers")
    r_at = z.child("routers")
    checked = []
    for i, r in enumerate(routers):
        if not isinstance(r, str):
            raise r_at.error("expected a string endpoint", i)
        checked.append(_check_endpoint(r, r_at, i, False))
    tls = None
    if z.has("tls"):
        t = z.mapping("tls")
        t.check_keys(["root_ca_certificate"], ["connect_certificate", "connect_private_key"])
        base = Path(source).resolve().parent if source else Path.cwd()
        opt = lambda k: base / t.string(k) if t.has(k) else None
        tls = TlsConfig(base / t.string("root_ca_certificate"), opt("connect_certificate"), opt("connect_private_key"))
    return ZenohConfig("client", routers=tuple(checked), lease=z.number("lease", 10.0, positive=True, unit="s"),
                       retry=z.number("retry", 0.5, positive=True, unit="s"), tls=tls)


def parse_deploy(data: dict, source: str | Path | None = None) -> DeployConfig:
    f = Fields(data, source)
    f.check_keys(["type", "fleet", "zenoh", "robots", "mocap"], ["robots_config", "safety", "status_rate"])
    kind = f.string("type", choices=TYPES)
    fleet = f.string("fleet")
    if any(c in fleet for c in "/*$?# "):
        raise f.error(f"{fleet!r} must be one key segment (no '/', '*', '$', '?', '#', spaces)", "fleet")
    zenoh_cfg = _parse_zenoh(f.mapping("zenoh"), kind, source)

    team = load_robots(resolve_name("robots", f.string("robots_config", "dingo_gen3lite"), f, "robots_config"))
    safety = SafetyConfig()
    if f.has("safety"):
        s = f.mapping("safety")
        s.check_keys([], ["setpoint_timeout", "watchdog_period", "mocap_timeout"])
        safety = SafetyConfig(
            setpoint_timeout=s.number("setpoint_timeout", 0.1, positive=True, unit="s"),
            watchdog_period=s.number("watchdog_period", 0.01, positive=True, unit="s"),
            mocap_timeout=s.number("mocap_timeout", 0.1, positive=True, unit="s"),
        )
        if safety.watchdog_period >= safety.setpoint_timeout:
            raise s.error(f"must be below setpoint_timeout ({safety.setpoint_timeout:g} s), got "
                          f"{safety.watchdog_period:g} s", "watchdog_period")

    robots = []
    for r in f.items("robots", min_count=1):
        r.check_keys(["name", "base", "arm"])
        name = r.string("name")
        b = r.mapping("base")
        b.check_keys(["namespace", "mocap_body"], ["rate", "position_gain", "yaw_gain", "max_yaw_rate",
                                                   "max_yaw_accel"])
        base = BaseDriverConfig(
            namespace=b.string("namespace"), mocap_body=b.string("mocap_body"),
            rate=b.number("rate", 50.0, positive=True, unit="Hz"),
            position_gain=b.number("position_gain", 2.0, positive=True, unit="1/s"),
            yaw_gain=b.number("yaw_gain", 2.0, positive=True, unit="1/s"),
            max_speed=team.base.max_speed, max_accel=team.base.max_accel,
            max_yaw_rate=b.number("max_yaw_rate", 4.0, positive=True, unit="rad/s"),
            max_yaw_accel=b.number("max_yaw_accel", 2.0, positive=True, unit="rad/s^2"),
        )
        a = r.mapping("arm")
        a.check_keys(["address"], ["port", "credentials_env", "max_linear_speed", "max_angular_speed"])
        arm = ArmDriverConfig(
            address=a.string("address"), port=a.integer("port", 10000, minimum=1),
            credentials_env=a.string("credentials_env", "KINOVA_CREDENTIALS"),
            max_linear_speed=a.number("max_linear_speed", 0.3, positive=True, unit="m/s"),
            max_angular_speed=a.number("max_angular_speed", 1.0, positive=True, unit="rad/s"),
        )
        robots.append(RobotDeploy(name, base, arm))
    names = [r.name for r in robots]
    if len(set(names)) != len(names):
        raise f.error(f"robot names must differ, got {', '.join(names)}", "robots")

    m = f.mapping("mocap")
    m.check_keys(["system", "bodies"], ["hostname", "unit_scale", "options"])
    bodies = m.raw("bodies")
    if not isinstance(bodies, list) or not bodies or not all(isinstance(x, str) and x for x in bodies):
        raise m.error("expected a non-empty list of rigid-body names", "bodies")
    options = {}
    if m.has("options"):
        o = m.mapping("options")
        options = {str(k): str(v) for k, v in o.data.items()}
    mocap = MocapConfig(system=m.string("system", choices=MOCAP_SYSTEMS), hostname=m.string("hostname", "localhost"),
                        bodies=tuple(bodies), unit_scale=m.number("unit_scale", 1.0, positive=True),
                        options=options)
    for r in robots:
        if r.base.mocap_body not in mocap.bodies:
            raise Where(source, f"robots[{names.index(r.name)}].base").error(
                f"{r.base.mocap_body!r} is not a mocap body (bodies: {', '.join(mocap.bodies)})", "mocap_body")

    return DeployConfig(type=kind, fleet=fleet, zenoh=zenoh_cfg, safety=safety,
                        status_rate=f.number("status_rate", 10.0, positive=True, unit="Hz"), robots=tuple(robots),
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

    from runtime.config.reader import atomic_write_bytes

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
