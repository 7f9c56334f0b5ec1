"""A second bus process for the pub/sub tests: ``token`` holds the runtime's token until killed; ``publish``
waits for the test's token, then sends good, malformed and wrong-type payloads on one setpoint key."""

from __future__ import annotations

import sys
import time

from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import load_deploy
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.liveliness import AliveWatch, declare_token
from cograsp.runtime.bus.pubsub import SETPOINT, Publisher
from cograsp.runtime.bus.session import open_session


def main() -> int:
    mode, path = sys.argv[1], sys.argv[2]
    deploy = load_deploy(path)
    keys = Keys(deploy.fleet)
    session = open_session(deploy, "runtime")
    if mode == "token":
        token = declare_token(session, keys.alive_runtime)
        print("READY", flush=True)
        time.sleep(60)
        token.undeclare()
    else:
        test = AliveWatch(session, keys.alive_driver("mocap"))
        if not test.wait(True, 10):
            return 1
        key = keys.base_setpoint("robot1")
        good = Publisher(session, key, m.BASE_SETPOINT, SETPOINT)
        wrong = Publisher(session, key, m.TWIST_STAMPED, SETPOINT)
        raw = session.declare_publisher(key)
        for i in range(1, 6):
            good.put(m.base_setpoint(i, time.time_ns(), i, 0, 0))
        wrong.put(m.twist_stamped(time.time_ns(), 1, 2, 3))
        raw.put(b"\x00\x01\x00\x00" + b"\x07" * 3)
        raw.put(m.encode(m.arm_setpoint(9, time.time_ns()), m.ARM_SETPOINT))
        good.put(m.base_setpoint(6, time.time_ns(), float("nan"), 0, 0))
        print("SENT", flush=True)
        time.sleep(1.0)
        for p in (good, wrong):
            p.close()
        raw.undeclare()
        test.close()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
