"""``cograsp bus status`` and ``cograsp bus estop`` against real driver processes."""

from __future__ import annotations

from bus_helpers import deploy_file, driver

from cograsp.runtime.cli.main import main


def test_status_and_estop_round_trip(tmp_path, capsys):
    path = deploy_file(tmp_path)
    assert main(["bus", "estop", "--deploy", str(path), "--timeout", "0.3"]) == 2
    assert "no base driver is alive to take it" in capsys.readouterr().err
    with driver("dingo", path) as drv, driver("mocap", path) as mocap:
        assert drv.wait_line("driver robot1/base up") and mocap.wait_line("driver mocap up")
        assert main(["bus", "estop", "--deploy", str(path)]) == 0
        assert "e-stop latched: robot1/base" in capsys.readouterr().out
        assert main(["bus", "status", "--deploy", str(path), "--seconds", "0.5"]) == 0
        out = capsys.readouterr().out
        assert "alive: mocap, robot1/base" in out
        assert "robot1/base  estop" in out and "% valid" in out
        assert main(["bus", "estop", "--release", "--deploy", str(path)]) == 0
        assert "e-stop released: robot1/base" in capsys.readouterr().out
