"""A motion-capture source with scripted dropouts (the motioncapture interface), and a process that runs the
real mocap adapter on it: ``python tests/mocks/scripted_mocap.py --deploy FILE``.

Body ``dingo1`` moves along x at 0.01 m per frame, frames repeat in cycles of 100 at 100 Hz; in each cycle frames
20-39 lose the body, frames 50-59 report it with NaN position, frames 70-79 with a zero quaternion (how
some systems report an untracked body). The other configured bodies stand still.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from types import SimpleNamespace

import numpy as np

CYCLE = 100
ABSENT, NAN_POS, ZERO_QUAT = range(20, 40), range(50, 60), range(70, 80)


def scripted_x(frame: int) -> float:
    """x [m] of dingo1 in adapter frame ``frame`` (counted from 1)."""
    return 0.01 * ((frame - 1) % CYCLE)


class ScriptedSource:
    def __init__(self, bodies, rate: float = 100.0):
        self.bodies = [b for b in bodies if b != "dingo1"]
        self.period = 1.0 / rate
        self.index = -1
        self._next = time.monotonic()

    def waitForNextFrame(self):  # noqa: N802 (motioncapture's name)
        self._next += self.period
        time.sleep(max(0.0, self._next - time.monotonic()))
        self.index += 1

    @property
    def rigidBodies(self):  # noqa: N802
        k = self.index % CYCLE
        ident = SimpleNamespace(w=1.0, x=0.0, y=0.0, z=0.0)
        out = {b: SimpleNamespace(name=b, position=np.array([3.0, 2.0, 0.1], np.float32), rotation=ident)
               for b in self.bodies}
        if k in ABSENT:
            return out
        pos = np.array([0.01 * k, 2.0, 0.1])
        rot = ident
        if k in NAN_POS:
            pos = np.array([np.nan, 2.0, 0.1])
        if k in ZERO_QUAT:
            rot = SimpleNamespace(w=0.0, x=0.0, y=0.0, z=0.0)
        out["dingo1"] = SimpleNamespace(name="dingo1", position=pos, rotation=rot)
        return out


def main() -> int:
    from cograsp.drivers.mocap import MocapDriver
    from cograsp.runtime.bus.deploy import load_deploy

    ap = argparse.ArgumentParser()
    ap.add_argument("--deploy", required=True)
    deploy = load_deploy(ap.parse_args().deploy)
    drv = MocapDriver(deploy, source=ScriptedSource(deploy.mocap.bodies))
    signal.signal(signal.SIGTERM, drv.request_exit)
    with drv:
        print("READY", flush=True)
        drv.run_forever()
    return 0


if __name__ == "__main__":
    sys.exit(main())
