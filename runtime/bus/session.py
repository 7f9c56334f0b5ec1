"""Zenoh sessions from a deployment config.

Zenoh's defaults listen on every interface and scout by multicast; here both scouting modes are always off and
every endpoint is named. A loopback config is a full mesh of peers on ``tcp/127.0.0.1`` (peers do not relay for
each other, and with gossip off nobody learns of a third peer): a process listed under ``zenoh.endpoints``
listens on its own endpoint and connects to all the others; an unlisted process (a tool, a test) only connects.

The lab (``type: lab``) is a star: every process is a client of the router (:func:`router_config`,
``cograsp bus router``) over mutual TLS. Each process shows the certificate of its identity
(:func:`cograsp.runtime.bus.deploy.identity`; a tool, role None, the first of ``zenoh.access.operators``), and the
router's access control (:func:`access_control`) lets each identity publish only its own keys. The Zenoh admin space
(``@/...``, which answers queries about the session and its links) is closed in every session.
"""

from __future__ import annotations

import json
from pathlib import Path

import zenoh

from cograsp.runtime.bus.deploy import (
    ROUTER_IDENTITY,
    DeployConfig,
    bridge_identity,
    identity,
    process_roles,
)
from cograsp.runtime.bus.keys import Keys, ros_cmd_vel, ros_emergency_stop
from cograsp.runtime.errors import CograspError


class BusError(CograspError, RuntimeError):
    """The bus could not be opened or used."""


def session_config(deploy: DeployConfig, role: str | None = None) -> zenoh.Config:
    """The Zenoh config for process ``role`` (a key of ``zenoh.endpoints`` in loopback; in lab a process role or an
    operator, None for the first operator)."""
    z = deploy.zenoh
    if z.mode == "peer":
        listen = [z.endpoints[role]] if role in z.endpoints else []
        connect = [ep for r, ep in z.endpoints.items() if r != role]
    else:
        listen, connect = [], list(z.routers)
    settings: dict[str, object] = {
        "mode": z.mode,
        "scouting/multicast/enabled": False,
        "scouting/gossip/enabled": False,
        "listen/endpoints": listen,
        "connect/endpoints": connect,
        "transport/link/tx/lease": int(z.lease * 1000),
        "transport/link/tx/keep_alive": 4,
        # open() waits this long for links before returning; links to peers that come later are made anyway
        "scouting/delay": 50,
        # setpoints go express, one batch each: room for a burst of every stream at once, and a few ms of grace
        # for a stalled tx thread before a message is dropped (Zenoh's default: 2 batches, 1 ms)
        "transport/link/tx/queue/size/real_time": 8,
        "transport/link/tx/queue/size/interactive_high": 4,
        "transport/link/tx/queue/congestion_control/drop/wait_before_drop": 5000,
        "adminspace/enabled": False,
    }
    if z.mode == "peer":
        # peers come up in any order: keep retrying the ones not up yet, quickly at first
        retry_ms = max(int(z.retry * 1000), 10)
        settings["connect/timeout_ms"] = -1
        settings["connect/exit_on_failure"] = False
        settings["connect/retry"] = {"period_init_ms": retry_ms, "period_max_ms": 10 * retry_ms,
                                     "period_increase_factor": 1.5}
    if z.tls is not None:
        name = lab_identity(deploy, role)
        settings["transport/link/tls"] = {
            "root_ca_certificate": _file(deploy, z.tls.root_ca_certificate, "zenoh.tls.root_ca_certificate"),
            "connect_certificate": _file(deploy, z.tls.certificate(name), "zenoh.tls.certificates"),
            "connect_private_key": _file(deploy, z.tls.private_key(name), "zenoh.tls.certificates"),
            "enable_mtls": True,
        }
    return _config(settings)


def _config(settings: dict[str, object]) -> zenoh.Config:
    conf = zenoh.Config()
    for key, value in settings.items():
        conf.insert_json5(key, json.dumps(value))
    return conf


def _file(deploy: DeployConfig, path: Path, field: str) -> str:
    if not path.is_file():
        raise BusError(f"{deploy.source or 'deploy config'}: {field}: {path} does not exist (docs/deploy.md, \"Lab "
                       "certificates and access control\")")
    return str(path)


def lab_identity(deploy: DeployConfig, role: str | None) -> str:
    """The certificate common name a lab process with ``role`` shows (None: a tool, the first operator)."""
    a = deploy.zenoh.access
    if role is None:
        return a.operators[0]
    roles = process_roles(r.name for r in deploy.robots)
    if role in roles or role in a.operators:
        return identity(role)
    raise BusError(f"{deploy.source or 'deploy config'}: {role!r} has no identity on the lab bus (process roles: "
                   f"{', '.join(roles)}; operators, zenoh.access.operators: {', '.join(a.operators)})")


def access_control(deploy: DeployConfig) -> dict:
    """The router's Zenoh ``access_control`` for a lab config: default deny, subjects by certificate common name.

    Every process and operator may subscribe to the fleet's keys and liveliness tokens and is sent what is
    published there; each publishes (``put``) and declares liveliness tokens only on its own keys:

    - ``runtime``: ``<robot>/base/setpoint``, ``<robot>/arm/setpoint``, ``mission/state``; tokens ``alive/runtime``,
      ``owner/runtime/*``;
    - ``mocap``: ``mocap/body/*``, ``mocap/status``; tokens ``alive/mocap``, ``owner/mocap/*``;
    - ``<robot>-base``: ``<robot>/base/status`` and its Dingo's ``<ns>/cmd_vel`` and ``<ns>/platform/emergency_stop``;
      token ``alive/<robot>/base``; ``<robot>-arm``: ``<robot>/arm/status``; token ``alive/<robot>/arm``;
    - ``estop`` only from ``zenoh.access.estop``, ``mission/command`` only from ``zenoh.access.command``, and the
      owner tokens of those roles (``owner/estop/*``, ``owner/command/*``) only from them too;
    - ``bridge-<ns>`` (the robot's zenoh-bridge-ros2dds): subscribes to its Dingo's two keys, publishes nothing.

    Nothing may delete, declare a queryable or query: the admin space and any other queryable stay unreachable.
    """
    if deploy.zenoh.access is None:
        raise BusError(f"{deploy.source or 'deploy config'}: zenoh.access: a {deploy.type} config has no access "
                       "control")
    keys, a = Keys(deploy.fleet), deploy.zenoh.access
    fleet = keys.prefix + "/**"
    rules: list[dict] = [
        {"id": "read", "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
         "flows": ["ingress"], "permission": "allow", "key_exprs": [fleet]},
        {"id": "deliver", "messages": ["put", "liveliness_token", "reply", "declare_subscriber"],
         "flows": ["egress"], "permission": "allow", "key_exprs": [fleet]},
    ]
    subjects: list[dict] = []
    policies: list[dict] = []

    def grant(name: str, rule_ids: list[str]) -> None:
        subjects.append({"id": name, "cert_common_names": [name]})
        policies.append({"id": f"{name}-policy", "subjects": [name], "rules": rule_ids})

    def rule(rid: str, messages: list[str], flow: str, key_exprs: list[str]) -> str:
        rules.append({"id": rid, "messages": messages, "flows": [flow], "permission": "allow",
                      "key_exprs": key_exprs})
        return rid

    def own(name: str, puts: list[str], tokens: list[str]) -> list[str]:
        return [rule(f"{name}-put", ["put"], "ingress", puts), rule(f"{name}-tokens", ["liveliness_token"],
                                                                     "ingress", tokens)]

    estop = [rule("estop", ["put"], "ingress", [keys.estop]),
             rule("estop-owner", ["liveliness_token"], "ingress", [keys.owners("estop")])]
    command = [rule("command", ["put"], "ingress", [keys.mission_command]),
               rule("command-owner", ["liveliness_token"], "ingress", [keys.owners("command")])]
    extra = lambda name: (estop if name in a.estop else []) + (command if name in a.command else [])
    robots = [r.name for r in deploy.robots]
    grant("runtime", ["read", "deliver", *extra("runtime"), *own(
        "runtime", [k for r in robots for k in (keys.base_setpoint(r), keys.arm_setpoint(r))] + [keys.mission_state],
        [keys.alive_runtime, keys.owners("runtime")])])
    grant("mocap", ["read", "deliver", *own("mocap", [keys.mocap_bodies, keys.mocap_status],
                                            [keys.alive_driver("mocap"), keys.owners("mocap")])])
    for r in deploy.robots:
        ns = r.base.namespace
        ros = [ros_cmd_vel(ns), ros_emergency_stop(ns)]
        base, arm = identity(f"{r.name}/base"), identity(f"{r.name}/arm")
        grant(base, ["read", "deliver", rule(f"{base}-bridge", ["declare_subscriber"], "egress", ros),
                     *own(base, [keys.base_status(r.name), *ros], [keys.alive_driver(f"{r.name}/base")])])
        grant(arm, ["read", "deliver", *own(arm, [keys.arm_status(r.name)], [keys.alive_driver(f"{r.name}/arm")])])
        bridge = bridge_identity(ns)
        grant(bridge, [rule(f"{bridge}-subscribe", ["declare_subscriber"], "ingress", ros),
                       rule(f"{bridge}-deliver", ["put"], "egress", ros)])
    for op in a.operators:
        grant(op, ["read", "deliver", *extra(op)])
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def router_config(deploy: DeployConfig) -> zenoh.Config:
    """The Zenoh config of the lab router: listens on every ``zenoh.routers`` endpoint over mutual TLS with
    ``router.pem``/``router.key`` (whose certificate names the router's host), enforces :func:`access_control`,
    scouting off, admin space closed."""
    z = deploy.zenoh
    if z.mode != "client" or z.tls is None:
        raise BusError(f"{deploy.source or 'deploy config'}: zenoh: a router is for a lab config (client mode, "
                       "zenoh.tls), not a loopback one")
    return _config({
        "mode": "router",
        "scouting/multicast/enabled": False,
        "scouting/gossip/enabled": False,
        "listen/endpoints": list(z.routers),
        "connect/endpoints": [],
        "transport/link/tx/lease": int(z.lease * 1000),
        "transport/link/tx/keep_alive": 4,
        "transport/link/tls": {
            "root_ca_certificate": _file(deploy, z.tls.root_ca_certificate, "zenoh.tls.root_ca_certificate"),
            "listen_certificate": _file(deploy, z.tls.certificate(ROUTER_IDENTITY), "zenoh.tls.certificates"),
            "listen_private_key": _file(deploy, z.tls.private_key(ROUTER_IDENTITY), "zenoh.tls.certificates"),
            "enable_mtls": True,
        },
        "access_control": access_control(deploy),
        "adminspace/enabled": False,
    })


def open_router(deploy: DeployConfig) -> zenoh.Session:
    """Run the lab router in this process (:func:`router_config`) until the session is closed."""
    try:
        return zenoh.open(router_config(deploy))
    except zenoh.ZError as exc:
        raise BusError(f"cannot open the lab router on {', '.join(deploy.zenoh.routers)}: {exc}") from exc


def open_session(deploy: DeployConfig, role: str | None = None) -> zenoh.Session:
    """Open the session of ``role``; close it with ``session.close()`` (or use it as a context manager)."""
    try:
        return zenoh.open(session_config(deploy, role))
    except zenoh.ZError as exc:
        where = ", ".join(deploy.zenoh.routers) if deploy.zenoh.mode == "client" else deploy.zenoh.endpoints.get(
            role or "", "(connect only)")
        raise BusError(f"cannot open the Zenoh session of {role or 'this process'} ({deploy.zenoh.mode} mode, "
                       f"{where}): {exc}") from exc
