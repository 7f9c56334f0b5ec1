"""The drivers need only the bus: no torch, onnxruntime, Drake or protobuf (kortex_api pins its own protobuf)."""

from __future__ import annotations

import subprocess
import sys


def test_drivers_import_only_the_bus():
    code = ("import sys, cograsp.drivers.cli, cograsp.drivers.dingo, cograsp.drivers.kinova, cograsp.drivers.mocap,"
            " cograsp.runtime.bus.session;"
            "print(sorted(n for n in ('torch', 'onnxruntime', 'pydrake', 'google.protobuf', 'scipy', 'kortex_api',"
            " 'motioncapture') if n in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
