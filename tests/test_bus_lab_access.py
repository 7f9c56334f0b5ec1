"""The lab bus on this machine: a router from the lab config (mutual TLS, access control by certificate common
name, admin space closed) on tls/localhost, certificates made here by openssl, a Dingo driver and the processes
around it as its clients. Peers that are not allowed must neither command the base nor release the e-stop nor
resume the mission; the allowed ones must (the same runs, so the denials are the access control's)."""

from __future__ import annotations

import json
import shutil
import time

import pytest
import zenoh

from cograsp.drivers.dingo import DingoDriver
from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import load_deploy
from cograsp.runtime.bus.keys import Keys, ros_emergency_stop
from cograsp.runtime.bus.liveliness import declare_owner, declare_runtime, session_id
from cograsp.runtime.bus.pubsub import ESTOP, SETPOINT, Publisher, Subscriber
from cograsp.runtime.bus.session import BusError, open_router, open_session, router_config, session_config
from tests.bus_helpers import deploy_file, lab_file, make_certificates, wait_until

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command line")

IDENTITIES = ["router", "runtime", "mocap", "robot1-base", "robot1-arm", "robot2-base", "robot2-arm", "operator",
              "bridge-dingo1", "visitor"]


def _as(deploy, name: str, certificates, timeout_ms: int | None = None) -> zenoh.Session:
    """A client session of the lab bus showing ``name``'s certificate from ``certificates`` (any identity)."""
    conf = session_config(deploy, None)
    conf.insert_json5("transport/link/tls/connect_certificate", json.dumps(str(certificates / f"{name}.pem")))
    conf.insert_json5("transport/link/tls/connect_private_key", json.dumps(str(certificates / f"{name}.key")))
    if timeout_ms is not None:
        conf.insert_json5("connect/timeout_ms", str(timeout_ms))
    return zenoh.open(conf)


class Lab:
    def __init__(self, tmp):
        self.certs = make_certificates(tmp / "certs", IDENTITIES)
        self.deploy = load_deploy(lab_file(tmp, self.certs))
        self.keys = Keys(self.deploy.fleet)
        self.router = open_router(self.deploy)
        self.driver = DingoDriver(self.deploy, "robot1").connect()
        self.runtime = open_session(self.deploy, "runtime")
        self.operator = open_session(self.deploy)  # a tool: the first operator's certificate
        self.bridge = _as(self.deploy, "bridge-dingo1", self.certs)
        self.visitor = _as(self.deploy, "visitor", self.certs)  # signed by the lab CA, but no role
        self.arm2 = open_session(self.deploy, "robot2/arm")  # a process of the fleet, not robot1's runtime
        self.platform: list[bool] = []  # what reached the Dingo's platform/emergency_stop
        self.commands: list[str] = []   # mission commands the driver's session heard
        self._barrier = 0
        self._barrier_n = 0
        d = self.driver
        self._subs = [
            Subscriber(self.bridge, ros_emergency_stop(d.cfg.namespace), m.BOOL,
                       lambda msg, k, t: self.platform.append(bool(msg.data))),
            Subscriber(d.session, self.keys.mission_command, m.STRING,
                       lambda msg, k, t: self.commands.append(msg.data)),
            Subscriber(d.session, self.keys.arm_status("robot2"), m.STRING, self._on_barrier, require_type=False),
        ]
        self.tokens = declare_runtime(self.runtime, self.keys)
        self.setpoints = Publisher(self.runtime, self.keys.base_setpoint("robot1"), m.BASE_SETPOINT, SETPOINT)
        self.seq = 0
        assert wait_until(lambda: d.runtime_owner.owners == {session_id(self.runtime)} and
                          d.watchdog.runtime.alive, 10.0), "the driver never saw the runtime through the router"

    def _on_barrier(self, msg, _k, _t):
        self._barrier = int(msg.data)

    def barrier(self) -> None:
        """Wait until the driver's session has heard everything robot2/arm sent before: a sample on robot2/arm's own
        status key at the same priority, over the same two links (robot2/arm -> router -> driver)."""
        self._barrier_n += 1
        n = self._barrier_n
        self.arm2.put(self.keys.arm_status("robot2"), m.encode(m.string_msg(str(n)), m.STRING),
                      priority=zenoh.Priority.REAL_TIME, express=True)
        assert wait_until(lambda: self._barrier == n, 10.0), "robot2/arm's own status never arrived"

    def runtime_setpoint(self, x: float) -> None:
        self.seq += 1
        self.setpoints.put(m.base_setpoint(self.seq, time.time_ns(), x, 2.0, 0.0))

    def close(self) -> None:
        for s in self._subs:
            s.close()
        self.setpoints.close()
        self.tokens.undeclare()
        self.driver.disconnect()
        for s in (self.runtime, self.operator, self.bridge, self.visitor, self.arm2, self.router):
            s.close()


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    lab = Lab(tmp_path_factory.mktemp("lab"))
    yield lab
    lab.close()


def test_unauthorised_peers_cannot_publish_setpoints(lab):
    d = lab.driver
    for session in (lab.visitor, lab.arm2):
        tokens = declare_runtime(session, lab.keys)  # owner and alive tokens of the runtime: refused by the router
        pub = Publisher(session, lab.keys.base_setpoint("robot1"), m.BASE_SETPOINT, SETPOINT)
        for seq in range(20):
            pub.put(m.base_setpoint(10_000 + seq, time.time_ns(), 7.0, 3.0, 0.5))
        pub.close()
        tokens.undeclare()
    lab.barrier()
    before = d.accepted
    lab.runtime_setpoint(1.0)
    assert wait_until(lambda: d.accepted == before + 1, 10.0), "the runtime's setpoint did not reach the driver"
    assert d.setpoint.x == 1.0 and d.setpoint.seq == lab.seq
    assert d.runtime_owner.owners == {session_id(lab.runtime)}
    assert d.rejected == 0, f"an intruder's setpoint reached the driver: {dict(d.rejects)}"


def test_unauthorised_peers_cannot_release_the_estop_or_resume(lab):
    d = lab.driver
    tokens = [declare_owner(lab.runtime, lab.keys, "estop")]  # the driver takes the e-stop from its owners only
    assert wait_until(lambda: d.estop_owner.owners == {session_id(lab.runtime)}, 10.0), \
        "the runtime's e-stop owner token did not pass the router"
    latch = Publisher(lab.runtime, lab.keys.estop, m.BOOL, ESTOP)
    latch.put(m.bool_msg(True))
    assert wait_until(lambda: d.estopped and lab.platform == [True], 10.0), "the runtime's e-stop did not latch"
    for session in (lab.visitor, lab.arm2, lab.runtime):  # the runtime may latch and release, not resume
        if session is not lab.runtime:
            # their owner tokens are refused by the router as their payloads are
            tokens += [declare_owner(session, lab.keys, "estop"), declare_owner(session, lab.keys, "command")]
            release = Publisher(session, lab.keys.estop, m.BOOL, ESTOP)
            for _ in range(5):
                release.put(m.bool_msg(False))
            release.close()
        resume = Publisher(session, lab.keys.mission_command, m.STRING, ESTOP)
        for _ in range(5):
            resume.put(m.string_msg("resume"))
        resume.close()
    tokens.append(declare_owner(lab.runtime, lab.keys, "command"))  # not in zenoh.access.command: refused too
    lab.barrier()
    assert d.estopped and lab.platform == [True], "an unauthorised peer released the e-stop"
    assert lab.commands == [], "an unauthorised peer's resume went through"
    assert d.estop_owner.owners == {session_id(lab.runtime)}, "an unauthorised peer's owner token passed the router"

    tokens += [declare_owner(lab.operator, lab.keys, "estop"), declare_owner(lab.operator, lab.keys, "command")]
    assert wait_until(lambda: d.estop_owner.owns(session_id(lab.operator)), 10.0), \
        "the operator's e-stop owner token did not pass the router"
    release = Publisher(lab.operator, lab.keys.estop, m.BOOL, ESTOP)
    release.put(m.bool_msg(False))
    assert wait_until(lambda: not d.estopped and lab.platform == [True, False], 10.0), "the operator's release failed"
    resume = Publisher(lab.operator, lab.keys.mission_command, m.STRING, ESTOP)
    resume.put(m.string_msg("resume"))
    assert wait_until(lambda: lab.commands == ["resume"], 10.0), "the operator's resume did not arrive"
    for p in (latch, release, resume):
        p.close()
    for t in tokens:
        t.undeclare()


def test_the_router_refuses_peers_without_a_lab_certificate(lab, tmp_path):
    no_cert = session_config(lab.deploy, None)
    no_cert.insert_json5("transport/link/tls/enable_mtls", "false")
    no_cert.insert_json5("transport/link/tls/connect_certificate", "null")
    no_cert.insert_json5("transport/link/tls/connect_private_key", "null")
    no_cert.insert_json5("connect/timeout_ms", "1500")
    with pytest.raises(zenoh.ZError):
        zenoh.open(no_cert).close()
    rogue = make_certificates(tmp_path / "rogue", ["runtime"], ca="rogue")  # a "runtime" from another CA
    with pytest.raises(zenoh.ZError):
        _as(lab.deploy, "runtime", rogue, timeout_ms=1500).close()


def remote_admin_replies(session: zenoh.Session) -> list[str]:
    """Keys under ``@/**`` that another session (the router, a peer) answers; a session's own connectivity
    queryable (``@/<own zid>/session/...``) answers only itself."""
    me = str(session.info.zid())
    return [str(r.ok.key_expr) for r in session.get("@/**", timeout=1.0)
            if r.ok is not None and (r.replier_id is None or str(r.replier_id.zid) != me)]


def test_the_admin_space_answers_nobody(lab):
    for session in (lab.operator, lab.visitor, lab.runtime):
        assert remote_admin_replies(session) == []
    assert json.loads(str(router_config(lab.deploy)))["adminspace"]["enabled"] is False


def test_a_lab_process_needs_its_certificate_files(lab, tmp_path):
    (tmp_path / "certs").mkdir()
    shutil.copy(lab.certs / "ca.pem", tmp_path / "certs/ca.pem")
    deploy = load_deploy(lab_file(tmp_path, tmp_path / "certs"))
    with pytest.raises(BusError, match=r"lab.yaml: zenoh.tls.certificates: .*certs/robot1-arm.pem does not exist"):
        open_session(deploy, "robot1/arm")
    with pytest.raises(BusError, match=r"'robot3/base' has no identity on the lab bus"):
        open_session(deploy, "robot3/base")


def test_loopback_peers_answer_no_admin_queries(tmp_path):
    deploy = load_deploy(deploy_file(tmp_path))
    with open_session(deploy, "runtime") as a, open_session(deploy, "mocap") as b:
        assert wait_until(lambda: any(True for _ in a.info.peers_zid()), 10.0), "the peers never linked"
        assert remote_admin_replies(a) == [] and remote_admin_replies(b) == []


def test_router_command_prints_the_config_it_runs(lab, capsys):
    from cograsp.runtime.cli.main import main

    assert main(["bus", "router", "--deploy", str(lab.deploy.source), "--print-config"]) == 0
    conf = json.loads(capsys.readouterr().out)
    assert conf["mode"] == "router" and conf["listen"]["endpoints"] == list(lab.deploy.zenoh.routers)
    acl = conf["access_control"]
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert {s["id"] for s in acl["subjects"]} == set(IDENTITIES) - {"router", "visitor"} | {"bridge-dingo2"}
    assert conf["transport"]["link"]["tls"]["listen_certificate"] == str(lab.certs / "router.pem")
