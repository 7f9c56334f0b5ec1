"""Zenoh sessions from a deployment config.

Zenoh's defaults listen on every interface and scout by multicast; here both scouting modes are always off and
every endpoint is named. A loopback config is a full mesh of peers on ``tcp/127.0.0.1`` (peers do not relay for
each other, and with gossip off nobody learns of a third peer): a process listed under ``zenoh.endpoints``
listens on its own endpoint and connects to all the others; an unlisted process (a tool, a test) only connects.
"""

from __future__ import annotations

import json

import zenoh

from runtime.bus.deploy import DeployConfig
from runtime.errors import CograspError


class BusError(CograspError, RuntimeError):
    """The bus could not be opened or used."""


def session_config(deploy: DeployConfig, role: str | None = None) -> zenoh.Config:
    """The Zenoh config for process ``role`` (a key of ``zenoh.endpoints`` in loopback, anything in lab)."""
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
    }
    if z.mode == "peer":
        # peers come up in any order: keep retrying the ones not up yet, quickly at first
        retry_ms = max(int(z.retry * 1000), 10)
        settings["connect/timeout_ms"] = -1
        settings["connect/exit_on_failure"] = False
        settings["connect/retry"] = {"period_init_ms": retry_ms, "period_max_ms": 10 * retry_ms,
                                     "period_increase_factor": 1.5}
    if z.tls is not None:
        settings["transport/link/tls/root_ca_certificate"] = str(z.tls.root_ca_certificate)
        if z.tls.connect_certificate is not None:
            settings["transport/link/tls/connect_certificate"] = str(z.tls.connect_certificate)
            settings["transport/link/tls/connect_private_key"] = str(z.tls.connect_private_key)
            settings["transport/link/tls/enable_mtls"] = True
    conf = zenoh.Config()
    for key, value in settings.items():
        conf.insert_json5(key, json.dumps(value))
    return conf


def open_session(deploy: DeployConfig, role: str | None = None) -> zenoh.Session:
    """Open the session of ``role``; close it with ``session.close()`` (or use it as a context manager)."""
    try:
        return zenoh.open(session_config(deploy, role))
    except zenoh.ZError as exc:
        where = ", ".join(deploy.zenoh.routers) if deploy.zenoh.mode == "client" else deploy.zenoh.endpoints.get(
            role or "", "(connect only)")
        raise BusError(f"cannot open the Zenoh session of {role or 'this process'} ({deploy.zenoh.mode} mode, "
                       f"{where}): {exc}") from exc
