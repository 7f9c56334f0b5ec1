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

from runtime.bus.deploy import load_deploy, write_free_port_copy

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
