"""A fake of Kinova's ``kortex_api`` (the parts cograsp uses) that records every call.

Put ``tests/mocks`` on ``sys.path`` of the driver process and set ``FAKE_KORTEX_LOG`` to a file: each call is
appended as one JSON line ``{"t": monotonic s, "call": name, "args": {...}}``. ``FAKE_KORTEX_FAIL_CONNECT=1``
makes ``TCPTransport.connect`` fail like an unreachable arm.
"""

from __future__ import annotations

import json
import os
import threading
import time

_lock = threading.Lock()


def record(call: str, **args) -> None:
    path = os.environ.get("FAKE_KORTEX_LOG")
    if not path:
        return
    line = json.dumps({"t": time.monotonic(), "call": call, "args": args})
    with _lock, open(path, "a") as f:
        f.write(line + "\n")
        f.flush()
