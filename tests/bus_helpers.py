"""Helpers for the bus and driver tests: loopback deploy files on free ports and child processes to watch."""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

from cograsp.runtime.bus.deploy import load_deploy, write_free_port_copy

ROOT = Path(__file__).resolve().parents[1]
PROCS = ROOT / "tests/procs"
MOCKS = ROOT / "tests/mocks"


def deploy_file(tmp_path: Path, safety: dict | None = None, mocap: dict | None = None) -> Path:
    """A copy of configs/deploy/loopback.yaml with free ports (and ``safety`` / ``mocap`` entries replaced)."""
    path = write_free_port_copy(tmp_path / "deploy.yaml", fleet=f"t{os.getpid()}x{time.monotonic_ns() % 10**6}")
    if safety or mocap:
        data = yaml.safe_load(path.read_text())
        data["safety"].update(safety or {})
        data["mocap"].update(mocap or {})
        path.write_text(yaml.safe_dump(data, sort_keys=False))
    load_deploy(path)
    return path


class Proc:
    """A child process whose stdout lines are collected; killed (SIGKILL) on close if still running."""

    def __init__(self, argv: list[str], env: dict | None = None):
        full_env = dict(os.environ, PYTHONUNBUFFERED="1", **(env or {}))
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=full_env,
                                  cwd=ROOT)
        self.lines: list[str] = []
        self._q: queue.Queue[str] = queue.Queue()
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        for line in self.p.stdout:
            self.lines.append(line.rstrip("\n"))
            self._q.put(line.rstrip("\n"))

    def wait_line(self, prefix: str, timeout: float = 15.0) -> str:
        t_end = time.monotonic() + timeout
        while True:
            left = t_end - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no line starting {prefix!r} in {timeout} s; output so far:\n" + self.output())
            try:
                line = self._q.get(timeout=left)
            except queue.Empty:
                continue
            if line.startswith(prefix):
                return line

    def output(self) -> str:
        return "\n".join(self.lines)

    def terminate(self, timeout: float = 5.0) -> int:
        if self.p.poll() is None:
            self.p.terminate()
        rc = self.p.wait(timeout)
        self._t.join(timeout=2.0)
        return rc

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
        self.p.wait(5.0)

    def __enter__(self) -> Proc:
        return self

    def __exit__(self, *exc) -> None:
        self.kill()


def driver(device: str, deploy: Path, robot: str = "robot1", env: dict | None = None) -> Proc:
    exe = Path(sys.executable).parent / "cograsp"
    return Proc([str(exe), "driver", device, "--deploy", str(deploy), "--robot", robot], env)


def runtime(deploy: Path, *args: str) -> Proc:
    return Proc([sys.executable, str(PROCS / "runtime_proc.py"), "--deploy", str(deploy), *args])


def wait_until(pred, timeout: float = 5.0, period: float = 0.01) -> bool:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(period)
    return pred()


LAB = ROOT / "configs/deploy/lab.yaml"


def make_certificates(folder: Path, names: list[str], ca: str = "ca") -> Path:
    """A CA (``<ca>.pem``/``<ca>.key``) and, signed by it, ``<name>.pem``/``<name>.key`` with common name ``name``
    for each of ``names`` (SAN ``localhost`` and ``127.0.0.1``, server and client use), by the openssl command line.
    """
    folder.mkdir(parents=True, exist_ok=True)
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]

    def run(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)

    run("req", "-x509", *ec, "-keyout", f"{ca}.key", "-out", f"{ca}.pem", "-days", "2", "-subj", f"/CN={ca}")
    ext = folder / "leaf.cnf"
    ext.write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n"
                   "keyUsage=digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\n")
    for n in names:
        run("req", *ec, "-keyout", f"{n}.key", "-out", f"{n}.csr", "-subj", f"/CN={n}")
        run("x509", "-req", "-in", f"{n}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key", "-CAcreateserial",
            "-out", f"{n}.pem", "-days", "2", "-extfile", ext.name)
    return folder


def lab_file(tmp_path: Path, certificates: Path, access: dict | None = None) -> Path:
    """A copy of configs/deploy/lab.yaml for this machine: the router on ``tls/localhost:<free port>``, the TLS
    files in ``certificates`` (``ca.pem`` and one pair per identity), a fleet of its own."""
    from cograsp.runtime.bus.deploy import free_loopback_ports

    data = yaml.safe_load(LAB.read_text())
    data["fleet"] = f"lab{os.getpid()}x{time.monotonic_ns() % 10**6}"
    data["zenoh"]["routers"] = [f"tls/localhost:{free_loopback_ports(1)[0]}"]
    data["zenoh"]["tls"] = {"root_ca_certificate": str(certificates / "ca.pem"), "certificates": str(certificates)}
    if access is not None:
        data["zenoh"]["access"] = access
    data["robots_config"] = str(ROOT / "configs/robots/dingo_gen3lite.yaml")
    path = tmp_path / "lab.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    load_deploy(path)
    return path
