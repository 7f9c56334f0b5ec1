"""Deployment configs: both shipped files load, bad input names the field and what is allowed, sessions are
loopback-only and never scout."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from cograsp.runtime.bus.deploy import load_deploy, write_free_port_copy
from cograsp.runtime.bus.session import session_config
from cograsp.runtime.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
LOOPBACK = ROOT / "configs/deploy/loopback.yaml"
LAB = ROOT / "configs/deploy/lab.yaml"


def _edit(tmp_path, edit, src=LOOPBACK):
    data = yaml.safe_load(src.read_text())
    data["robots_config"] = str(ROOT / "configs/robots/dingo_gen3lite.yaml")
    edit(data)
    path = tmp_path / "deploy/lab.yaml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(yaml.safe_dump(data))
    return path


def test_shipped_configs_load():
    lo = load_deploy("loopback")
    assert lo.type == "loopback" and lo.zenoh.mode == "peer" and "runtime" in lo.zenoh.endpoints
    assert lo.robot("robot1").base.max_speed == 1.3 and lo.robot("robot1").base.max_accel == 1.0
    lab = load_deploy(ROOT / "configs/deploy/lab.yaml")
    assert lab.zenoh.mode == "client" and lab.zenoh.routers
    with pytest.raises(ConfigError, match=r"no robot 'robot3' \(available: robot1, robot2\)"):
        lab.robot("robot3")


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(type="cloud"), r"type: 'cloud' is not allowed \(allowed: loopback, lab\)"),
    (lambda d: d["zenoh"]["endpoints"].update(mocap="tcp/0.0.0.0:7448"),
     r"zenoh.endpoints.mocap: 'tcp/0.0.0.0:7448' is not a loopback address"),
    (lambda d: d["zenoh"]["endpoints"].update(mocap="tcp/192.168.1.5:7448"), r"is not a loopback address"),
    (lambda d: d["zenoh"]["endpoints"].update(mocap="127.0.0.1:7448"), r"is not a Zenoh endpoint"),
    (lambda d: d["zenoh"].update(mode="client"), r"zenoh.mode: 'client' is not allowed \(allowed: peer\)"),
    (lambda d: d["zenoh"].update(scouting=True),
     r"zenoh.scouting: unknown key 'scouting' \(allowed: mode, endpoints, lease, retry\)"),
    (lambda d: d["mocap"].update(system="kinect"), r"mocap.system: 'kinect' is not allowed \(allowed: mock, vicon"),
    (lambda d: d["robots"][0]["base"].update(mocap_body="nobody"),
     r"robots\[0\].base.mocap_body: 'nobody' is not a mocap body \(bodies: dingo1, dingo2, object\)"),
    (lambda d: d["robots"][1].update(name="robot1"), r"robots: robot names must differ"),
    (lambda d: d["safety"].update(setpoint_timeout=-0.1), r"safety.setpoint_timeout: must be positive"),
    (lambda d: d["safety"].update(watchdog_period=0.2), r"safety.watchdog_period: must be below setpoint_timeout"),
    (lambda d: d["robots"][0]["arm"].update(port="10000"), r"robots\[0\].arm.port: expected an integer"),
    (lambda d: d.update(fleet="a/b"), r"fleet: 'a/b' must be one key segment"),
])
def test_bad_config_names_field(tmp_path, edit, message):
    with pytest.raises(ConfigError, match=message):
        load_deploy(_edit(tmp_path, edit))


def test_lab_needs_routers(tmp_path):
    path = _edit(tmp_path, lambda d: d["zenoh"].update(routers=[]), ROOT / "configs/deploy/lab.yaml")
    with pytest.raises(ConfigError, match="zenoh.routers: expected a non-empty list of router endpoints"):
        load_deploy(path)


def _as_dict(conf) -> dict:
    return json.loads(str(conf))


def test_session_configs_never_scout_and_stay_on_loopback(tmp_path):
    d = load_deploy(write_free_port_copy(tmp_path / "d.yaml"))
    for role in [*d.zenoh.endpoints, None]:
        c = _as_dict(session_config(d, role))
        assert c["scouting"]["multicast"]["enabled"] is False and c["scouting"]["gossip"]["enabled"] is False
        eps = c["listen"]["endpoints"] + c["connect"]["endpoints"]
        assert eps and all(e.startswith("tcp/127.0.0.1:") for e in eps)
        if role is None:
            assert c["listen"]["endpoints"] == [], "an unlisted process only connects"
        else:
            assert c["listen"]["endpoints"] == [d.zenoh.endpoints[role]]
            assert d.zenoh.endpoints[role] not in c["connect"]["endpoints"]
        assert c["adminspace"]["enabled"] is False


def test_lab_sessions_show_their_own_certificate(tmp_path):
    certs = tmp_path / "certs"
    certs.mkdir()
    for name in ("ca", "robot1-base", "operator"):
        (certs / f"{name}.pem").write_text("-")
        (certs / f"{name}.key").write_text("-")
    lab = load_deploy(_edit(tmp_path, lambda d: d["zenoh"].update(
        tls={"root_ca_certificate": "../certs/ca.pem", "certificates": "../certs"}), LAB))
    for role, name in (("robot1/base", "robot1-base"), (None, "operator")):
        c = _as_dict(session_config(lab, role))
        assert c["mode"] == "client" and c["listen"]["endpoints"] == []
        assert c["connect"]["endpoints"] == ["tls/cograsp-router.lab:7447"]
        assert c["scouting"]["gossip"]["enabled"] is False and c["adminspace"]["enabled"] is False
        tls = c["transport"]["link"]["tls"]
        assert tls["enable_mtls"] is True and tls["root_ca_certificate"] == str(certs.resolve() / "ca.pem")
        assert (tls["connect_certificate"], tls["connect_private_key"]) == \
            (str(certs.resolve() / f"{name}.pem"), str(certs.resolve() / f"{name}.key"))


def _lab(**zenoh):
    def edit(d):
        for k, v in zenoh.items():
            if v is None:
                d["zenoh"].pop(k)
            elif k == "access":
                d["zenoh"]["access"].update(v)
            else:
                d["zenoh"][k] = v
    return edit


@pytest.mark.parametrize("edit, message", [
    (_lab(tls=None), r"lab.yaml: zenoh.tls: a lab config needs mutual TLS"),
    (_lab(access=None), r"zenoh.access: a lab config needs the router's access control"),
    (_lab(routers=["tls/r.lab:7447", "tcp/r.lab:7448"]),
     r"zenoh.routers\[1\]: 'tcp/r.lab:7448' is not a tls/ endpoint"),
    (_lab(tls={"root_ca_certificate": "ca.pem"}), r"zenoh.tls.certificates: missing required key"),
    (_lab(tls={"root_ca_certificate": "ca.pem", "certificates": ".", "connect_certificate": "c.pem"}),
     r"zenoh.tls.connect_certificate: unknown key"),
    (_lab(access={"operators": []}), r"zenoh.access.operators: expected a list of names \(at least 1"),
    (_lab(access={"operators": ["operator", "operator"]}), r"zenoh.access.operators\[1\]: 'operator' is listed twice"),
    (_lab(access={"operators": ["robot1-base"]}),
     r"zenoh.access.operators\[0\]: 'robot1-base' is the identity of a process of the fleet"),
    (_lab(access={"operators": ["bridge-dingo2"]}), r"'bridge-dingo2' is the identity of a process of the fleet"),
    (_lab(access={"operators": ["router"]}), r"'router' is the identity of a process of the fleet"),
    (_lab(access={"operators": ["ops/x"]}), r"zenoh.access.operators\[0\]: 'ops/x' is not a operator identity"),
    (_lab(access={"estop": []}), r"zenoh.access.estop: expected a list of names \(at least 1: nobody could latch"),
    (_lab(access={"estop": ["runtime", "visitor"]}),
     r"zenoh.access.estop\[1\]: 'visitor' is not allowed \(allowed: runtime, operator\)"),
    (_lab(access={"command": ["robot1-arm"]}), r"zenoh.access.command\[0\]: 'robot1-arm' is not allowed"),
    (_lab(access={"command": "operator"}), r"zenoh.access.command: expected a list of names"),
    (_lab(access={"admins": ["operator"]}), r"zenoh.access.admins: unknown key 'admins'"),
])
def test_lab_security_settings_that_do_not_fit_are_refused(tmp_path, edit, message):
    with pytest.raises(ConfigError, match=message):
        load_deploy(_edit(tmp_path, edit, LAB))


def test_free_port_copies_differ(tmp_path):
    a = load_deploy(write_free_port_copy(tmp_path / "a.yaml"))
    b = load_deploy(write_free_port_copy(tmp_path / "b.yaml"))
    assert set(a.zenoh.endpoints.values()).isdisjoint(b.zenoh.endpoints.values()) or \
        a.zenoh.endpoints != b.zenoh.endpoints
