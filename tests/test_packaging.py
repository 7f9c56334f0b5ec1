"""The installed distribution: one top-level package, ``cograsp``, whose parts are the repository's folders
(``setup.py``); a wheel that installs into a clean virtual environment and imports there; the robots' extra pulls
no torch."""

from __future__ import annotations

import configparser
import subprocess
import sys
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("runtime", "drivers", "export", "sim_twin", "learning")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out),
                    str(ROOT)], check=True, capture_output=True, text=True, cwd=out)
    (path,) = out.glob("cograsp-*.whl")
    return path


def _members(wheel: Path) -> list[str]:
    with zipfile.ZipFile(wheel) as z:
        return z.namelist()


def test_the_wheel_holds_one_top_level_package_with_every_part(wheel):
    members = _members(wheel)
    tops = {m.split("/")[0] for m in members if not m.split("/")[0].endswith(".dist-info")}
    assert tops == {"cograsp"}
    # every package folder of every part, and no test, benchmark or data file
    folders = {f"cograsp/{p.parent.relative_to(ROOT).as_posix()}" for part in PARTS
               for p in (ROOT / part).rglob("__init__.py")}
    assert folders - {m.rpartition("/")[0] for m in members} == set()
    assert not [m for m in members if m.startswith(("cograsp/tests", "cograsp/bench", "cograsp/data"))]


def test_the_entry_points_name_modules_of_the_package(wheel):
    with zipfile.ZipFile(wheel) as z:
        text = z.read(next(m for m in z.namelist() if m.endswith("entry_points.txt"))).decode()
    ep = configparser.ConfigParser()
    ep.read_string(text)
    assert ep["console_scripts"]["cograsp"] == "cograsp.runtime.cli.main:main"
    for name, target in ep["cograsp.commands"].items():
        module = target.split(":")[0]
        assert module.startswith("cograsp."), (name, target)
        assert (ROOT / Path(*module.split(".")[1:])).with_suffix(".py").is_file(), (name, target)


def test_the_robots_extra_pulls_no_torch(wheel):
    with zipfile.ZipFile(wheel) as z:
        meta = Parser().parsestr(z.read(next(m for m in z.namelist() if m.endswith("METADATA"))).decode())
    requires = meta.get_all("Requires-Dist")
    runtime = [r for r in requires if 'extra == "runtime"' in r]
    assert runtime, requires
    assert not [r for r in runtime if r.split(";")[0].strip().lower().startswith(("torch", "onnx>", "onnx="))]
    assert [r for r in requires if r.startswith("torch") and 'extra == "learn"' in r]


def test_the_wheel_installs_and_imports_in_a_clean_venv(wheel, tmp_path):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", "-q",
                    str(wheel)], check=True, capture_output=True, text=True)
    code = ("import importlib.util, cograsp, cograsp.runtime, cograsp.drivers, cograsp.sim_twin;"
            "print(cograsp.runtime.__file__);"
            "print([n for n in ('runtime', 'drivers', 'export', 'sim_twin', 'learning', 'bench')"
            " if importlib.util.find_spec(n) is not None])")
    # run from an empty folder: nothing of the repository on the path
    done = subprocess.run([str(python), "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    where, stray = done.stdout.strip().splitlines()
    assert Path(where).is_relative_to(venv), where
    assert stray == "[]", f"top-level modules installed beside cograsp: {stray}"
