"""Config fuzzing: seeded mutations of every shipped config under configs/, each loaded by its own loader.

Over every generated bad config: no traceback (only :class:`~cograsp.runtime.errors.CograspError` subclasses), no hang
(a watchdog turns a load that never returns into a failure) and no silent acceptance of a value that would switch safety
off or hurt the process. What counts as unsafe is judged here, apart from the loaders' own bounds and looser than
them (:func:`unsafe_reasons`), so a loader that stops checking fails this test.

Three families of mutations (every one seeded, so a failure names the case that reproduces it):

- values: one field replaced by a bad value (NaN, inf, 1e9, 1e-6, a huge integer, a wrong type, a name with a
  '/' or a wildcard, ...), 2,000 copies of a list entry, a key dropped or an unknown one added; such a config may
  still be valid, and is then checked by :func:`unsafe_reasons`;
- the unsafe values the loaders must refuse (:data:`MUST_REFUSE`), each applied to the shipped configs it fits;
- text: a byte that is not UTF-8, a key written twice, nesting 2,000 deep, an alias bomb, a file over the size limit
  (all must be refused), a truncated file and bytes replaced by YAML punctuation (either way, no traceback).
"""

from __future__ import annotations

import copy
import math
import random
import re
import signal
from contextlib import contextmanager
from dataclasses import fields, is_dataclass
from pathlib import Path

import numpy as np
import pytest
import shapely
import yaml

from cograsp.runtime.errors import CograspError

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
SEED = 20240528
#: value mutations per shipped config, by kind (tasks load a scene and an object each: fewer of them)
VALUE_MUTATIONS = {"tasks": 6, "datasets": 8}
DEFAULT_VALUE_MUTATIONS = 14
#: [s] a load that takes this long is a hang (a valid config loads in well under a second)
HANG_SECONDS = 30


def _loaders():
    from cograsp.learning.model.config import load_experiment
    from cograsp.runtime.bus.deploy import load_deploy
    from cograsp.runtime.config.objects import load_object
    from cograsp.runtime.config.robots import load_robots
    from cograsp.runtime.config.scenes import load_scene
    from cograsp.runtime.mission.config import load_mission
    from cograsp.runtime.scene.datasets import load_dataset
    from cograsp.runtime.scene.tasks import load_task

    return {"objects": load_object, "robots": load_robots, "scenes": load_scene, "tasks": load_task,
            "datasets": load_dataset, "deploy": load_deploy, "model": load_experiment, "mission": load_mission}


def shipped() -> list[Path]:
    return sorted(CONFIGS.glob("*/*.yaml"))


# -- what is unsafe, judged apart from the loaders -----------------------------------------------------------------

SEGMENT = re.compile(r"[A-Za-z0-9_-]+")


def _numbers(value, path="", seen=None):
    """(path, float) of every number inside a loaded config (dataclasses, tuples, dicts, arrays)."""
    seen = set() if seen is None else seen
    if id(value) in seen:
        return
    if isinstance(value, bool) or value is None or isinstance(value, (str, Path)):
        return
    if isinstance(value, (int, float)):
        yield path, float(value)
    elif isinstance(value, np.ndarray):
        if value.dtype.kind in "fiu":
            for v in value.ravel():
                yield path, float(v)
    elif is_dataclass(value):
        seen.add(id(value))
        for f in fields(value):
            yield from _numbers(getattr(value, f.name), f"{path}.{f.name}", seen)
    elif isinstance(value, dict):
        seen.add(id(value))
        for k, v in value.items():
            yield from _numbers(v, f"{path}.{k}", seen)
    elif isinstance(value, (list, tuple)):
        seen.add(id(value))
        for i, v in enumerate(value):
            yield from _numbers(v, f"{path}[{i}]", seen)


def _object_problems(obj) -> list[str]:
    out = []
    poly = shapely.Polygon(obj.polygon)
    if not poly.is_valid or not poly.is_simple:
        out.append("self-intersecting outline")
    if len(obj.grasp_points) > 1000:
        out.append(f"{len(obj.grasp_points)} grasp points")
    ring = poly.exterior
    far = max(ring.distance(shapely.Point(p)) for p in obj.grasp_points)
    if far > 0.02:
        out.append(f"a grasp point {far:.3f} m off the outline")
    if not 0.0 < obj.grasp_height <= 3.0:
        out.append(f"grasp_height {obj.grasp_height}")
    return out


def _scene_problems(scene) -> list[str]:
    (x0, y0), (x1, y1) = scene.bounds
    cells = (x1 - x0) * (y1 - y0) / scene.resolution**2
    out = [f"resolution {scene.resolution} m: {cells:.3g} cells"] if cells > 1e8 or scene.resolution < 1e-3 else []
    if scene.robots.arm.samples > 10_000 or scene.robots.count > 100:
        out.append("a team too large to plan")
    return out


def unsafe_reasons(kind: str, cfg) -> list[str]:
    """Why an accepted config would switch safety off or hurt the process (empty: nothing found)."""
    out = [f"{p} = {v}" for p, v in _numbers(cfg) if not math.isfinite(v)]
    if kind == "deploy":
        s = cfg.safety
        if s.setpoint_timeout > 1.0 or s.mocap_timeout > 1.0:
            out.append(f"safety timeouts {s.setpoint_timeout}, {s.mocap_timeout} s")
        if cfg.status_rate < 0.5:
            out.append(f"status_rate {cfg.status_rate} Hz")
        bases = [r.base for r in cfg.robots]
        if len({b.namespace for b in bases}) < len(bases):
            out.append("two robots on one namespace")
        if len({b.mocap_body for b in bases}) < len(bases):
            out.append("two robots on one mocap body")
        if any(b.mocap_body == "object" for b in bases):
            out.append("a base steering on the object body")
        for name in [r.name for r in cfg.robots] + [b.namespace for b in bases] + list(cfg.mocap.bodies):
            if not SEGMENT.fullmatch(name):
                out.append(f"name {name!r} is not one key segment")
        if any(b.rate < 5.0 for b in bases):
            out.append("a pose loop slower than 5 Hz")
        if not 0.0 < cfg.mocap.unit_scale <= 1.0:
            out.append(f"unit_scale {cfg.mocap.unit_scale}")
        if sum(len(v) for v in cfg.mocap.options.values()) > 100_000:
            out.append("mocap options of more than 100,000 characters")
        if cfg.zenoh.lease > 60.0:
            out.append(f"lease {cfg.zenoh.lease} s")
    elif kind == "mission":
        v = cfg.supervisor
        if v.mocap_timeout > 1.0 or v.base_tracking > 1.0 or v.object_tracking > 1.0 or v.check_rate < 1.0:
            out.append(f"supervisor {v}")
        if max(cfg.timeouts.values()) > 86_400:
            out.append("a state timeout over a day")
        if cfg.arm.max_speed > 1.0 or cfg.approach.max_speed > 5.0 or cfg.transport.max_speed > 5.0:
            out.append("motion limits above any robot's")
    elif kind == "objects":
        out += _object_problems(cfg)
    elif kind == "scenes":
        out += _scene_problems(cfg)
    elif kind == "robots":
        if cfg.arm.samples > 10_000 or cfg.count > 100 or cfg.base.max_speed > 5.0:
            out.append("a team too large or too fast")
    elif kind == "tasks":
        out += _object_problems(cfg.situation.object) + _scene_problems(cfg.situation.scene)
    elif kind == "datasets":
        for o in cfg.objects:
            out += _object_problems(o)
        for s in cfg.scenes:
            out += _scene_problems(s)
        if cfg.yaws > 100_000:
            out.append(f"{cfg.yaws} yaws")
    return out


# -- mutations -------------------------------------------------------------------------------------------------------

BAD_VALUES = [math.nan, math.inf, -math.inf, 1e9, -1e9, 1e-6, 1e-9, 1e-5, 0, 0.0, -1, -0.5, 45, 1e308, 10**30,
              10**400, True, None, "", "x", "robot1/x", "*", "nan", "object", [], {}, [1.0, 2.0, 3.0], {"a": 1},
              [math.nan, 0.0], "dingo1", "\u00e9\u00e8"]


def _paths(data, path=()):
    """Every path (tuple of keys and indices) into a parsed YAML document, containers included."""
    yield path
    if isinstance(data, dict):
        for k, v in data.items():
            yield from _paths(v, path + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from _paths(v, path + (i,))


def _get(data, path):
    for p in path:
        data = data[p]
    return data


def _set(data, path, value):
    _get(data, path[:-1])[path[-1]] = value


def _grow(value, data: dict, n: int = 2000) -> list:
    """``n`` entries made from a list (grasp points: on the outline, so that only their number is wrong)."""
    if value and isinstance(value[0], list) and len(value[0]) == 2 and "polygon" in data:
        poly = np.array(data["polygon"], dtype=float)
        k = np.arange(n) % len(poly)
        t = (np.arange(n) // len(poly) + 1) / (n // len(poly) + 2)
        pts = poly[k] + t[:, None] * (np.roll(poly, -1, axis=0)[k] - poly[k])
        return pts.round(6).tolist()
    return [copy.deepcopy(value[0]) if value else 0.0 for _ in range(n)]


def value_mutation(data: dict, rng: random.Random) -> tuple[dict, str]:
    d = copy.deepcopy(data)
    paths = [p for p in _paths(d) if p]
    path = rng.choice(paths)
    old = _get(d, path)
    what = rng.random()
    if what < 0.1 and isinstance(_get(d, path[:-1]), dict):
        del _get(d, path[:-1])[path[-1]]
        return d, f"drop {path}"
    if what < 0.17 and isinstance(old, dict):
        old[rng.choice(["colour", "safety", "1", "x/y"])] = rng.choice(BAD_VALUES[:8])
        return d, f"unknown key under {path}"
    if what < 0.3 and isinstance(old, list):
        _set(d, path, _grow(old, d))
        return d, f"2,000 entries at {path}"
    if isinstance(old, (int, float)) and not isinstance(old, bool) and rng.random() < 0.5:
        new = rng.choice([old * 1000, old * 1e6, old / 1000, -old, old + 1e-3, old * 100])
    else:
        new = copy.deepcopy(rng.choice(BAD_VALUES))
    _set(d, path, new)
    return d, f"{path} = {new!r:.40}"


def _deploy_safety(key, value):
    def change(d):
        d.setdefault("safety", {})[key] = value
    return change


def _robot_base(i, key, value):
    def change(d):
        d["robots"][i]["base"][key] = value
    return change


def _robot_name(value):
    def change(d):
        d["robots"][0]["name"] = value
    return change


def _sub(section, key, value):
    def change(d):
        d.setdefault(section, {})[key] = value
    return change


def _top(key, value):
    def change(d):
        d[key] = value
    return change


def _grasp_points(n):
    def change(d):
        d["grasp_points"] = _grow(d["grasp_points"], d, n)
    return change


def _bowtie(d):
    p = d["polygon"]
    p[0], p[1] = p[1], p[0]


def _off_outline(d):
    """Grasp point 0 moved 4 cm outwards, square to its edge of the (counter-clockwise) outline."""
    p = np.array(d["polygon"], dtype=float)
    g = np.array(d["grasp_points"][0], dtype=float)
    a, ab = p, np.roll(p, -1, axis=0) - p
    t = np.clip(np.sum((g - a) * ab, axis=1) / np.sum(ab * ab, axis=1), 0.0, 1.0)
    k = int(np.argmin(np.linalg.norm(a + t[:, None] * ab - g, axis=1)))
    normal = np.array([ab[k, 1], -ab[k, 0]]) / np.linalg.norm(ab[k])
    d["grasp_points"][0] = (g + 0.04 * normal).round(6).tolist()


#: (kind, description, change): the unsafe values the loaders must refuse, applied to every shipped config of kind
MUST_REFUSE = [
    ("deploy", "setpoint_timeout 1e9", _deploy_safety("setpoint_timeout", 1e9)),
    ("deploy", "mocap_timeout 1e9", _deploy_safety("mocap_timeout", 1e9)),
    ("deploy", "setpoint_timeout nan", _deploy_safety("setpoint_timeout", math.nan)),
    ("deploy", "both robots on one namespace", _robot_base(1, "namespace", "dingo1")),
    ("deploy", "both robots on one mocap body", _robot_base(1, "mocap_body", "dingo1")),
    ("deploy", "a base on the object body", _robot_base(0, "mocap_body", "object")),
    ("deploy", "robot named robot1/x", _robot_name("robot1/x")),
    ("deploy", "robot named *", _robot_name("*")),
    ("deploy", "status_rate 1e-6", _top("status_rate", 1e-6)),
    ("deploy", "base rate 1e-6", _robot_base(0, "rate", 1e-6)),
    ("mission", "supervisor base_tracking 1e9", _sub("supervisor", "base_tracking", 1e9)),
    ("mission", "supervisor object_tracking 1e9", _sub("supervisor", "object_tracking", 1e9)),
    ("mission", "supervisor mocap_timeout 1e9", _sub("supervisor", "mocap_timeout", 1e9)),
    ("mission", "supervisor check_rate 1e-6", _sub("supervisor", "check_rate", 1e-6)),
    ("mission", "a state timeout of 1e9 s", _sub("timeouts", "transport", 1e9)),
    ("scenes", "resolution 1e-5", _top("resolution", 1e-5)),
    ("objects", "10,000 grasp points", _grasp_points(10_000)),
    ("objects", "grasp_height 45", _top("grasp_height", 45)),
    ("objects", "a self-intersecting outline", _bowtie),
    ("objects", "a grasp point 4 cm off the outline", _off_outline),
    ("objects", "a vertex at 1e200", lambda d: d["polygon"][0].__setitem__(0, 1e200)),
    ("robots", "10**30 samples", _sub("arm", "samples", 10**30)),
    ("datasets", "10**9 yaws", _top("yaws", 10**9)),
]

BOMB = """{key}:
  l0: &l0 ["lolololololololololololololololololololol"]
  l1: &l1 [*l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0, *l0]
  l2: &l2 [*l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1, *l1]
  l3: &l3 [*l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2, *l2]
  l4: &l4 [*l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3, *l3]
  l5: &l5 [*l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4, *l4]
  l6: &l6 [*l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5, *l5]
"""


def text_mutations(path: Path, data: dict, rng: random.Random) -> list[tuple[bytes, str, bool]]:
    """(file bytes, what, must be refused)."""
    raw = path.read_bytes()
    out = []
    k = rng.randrange(len(raw) + 1)
    out.append((raw[:k] + bytes([rng.choice([0xFF, 0xC3, 0x80, 0xFE])]) + raw[k:], f"non-UTF-8 byte at {k}", True))
    key = rng.choice(list(data))
    out.append((raw + b"\n" + yaml.safe_dump({key: data[key]}).encode(), f"second {key!r}", True))
    out.append((raw + b"\ndeep: " + b"[" * 2000 + b"]" * 2000 + b"\n", "nesting 2000 deep", True))
    out.append((raw + b"\n" + BOMB.format(key="bomb").encode(), "alias bomb", True))
    out.append((raw + b"\n#" + b"x" * (1 << 20) + b"\n", "over 1 MiB", True))
    out.append((raw[:rng.randrange(len(raw))], "truncated", False))
    b = bytearray(raw)
    for _ in range(3):
        b[rng.randrange(len(b))] = ord(rng.choice(":-[]{},&*!|>'\"%@`#\n 0.e"))
    out.append((bytes(b), "punctuation", False))
    return out


# -- the harness -----------------------------------------------------------------------------------------------------


class Hang(Exception):
    pass


@contextmanager
def watchdog(seconds: int):
    """Raise :class:`Hang` in the loading thread after ``seconds`` (a hang detector, not a timing check)."""
    def fire(*_):
        raise Hang()

    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def generate(tmp_path: Path):
    """Every bad config: (kind, file written under tmp_path, what was done, must be refused)."""
    rng = random.Random(SEED)
    n = 0
    for src in shipped():
        kind = src.parent.name
        data = yaml.safe_load(src.read_text())
        cases: list[tuple[bytes, str, bool]] = []
        for _ in range(VALUE_MUTATIONS.get(kind, DEFAULT_VALUE_MUTATIONS)):
            d, what = value_mutation(data, rng)
            cases.append((yaml.safe_dump(d, sort_keys=False).encode(), what, False))
        for k, what, change in MUST_REFUSE:
            if k == kind:
                d = copy.deepcopy(data)
                change(d)
                cases.append((yaml.safe_dump(d, sort_keys=False).encode(), what, True))
        if kind == "deploy" and "options" in data.get("mocap", {}):
            body = "".join("  " + line + "\n" for line in BOMB.splitlines()[1:])
            text = src.read_text().replace("  options:\n", "  options:\n" + body)
            cases.append((text.encode(), "alias bomb under mocap.options", True))
        cases += text_mutations(src, data, rng)
        for raw, what, refuse in cases:
            path = tmp_path / kind / f"{src.stem}_{n:04d}.yaml"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(raw)
            n += 1
            yield kind, path, f"{src.relative_to(ROOT)}: {what}", refuse


def test_fuzzed_configs_are_refused_cleanly(tmp_path):
    loaders = _loaders()
    tracebacks, hangs, accepted_unsafe, accepted_must_refuse, unnamed = [], [], [], [], []
    total = refused = 0
    for kind, path, what, refuse in generate(tmp_path):
        total += 1
        try:
            with watchdog(HANG_SECONDS):
                cfg = loaders[kind](path)
        except Hang:
            hangs.append(what)
            continue
        except CograspError as exc:
            refused += 1
            if str(path) not in str(exc):
                unnamed.append(f"{what}: {exc}")
            continue
        except Exception as exc:  # noqa: BLE001 - the point of the test: any other exception is a traceback
            tracebacks.append(f"{what}: {type(exc).__name__}: {str(exc)[:200]}")
            continue
        if refuse:
            accepted_must_refuse.append(what)
        reasons = unsafe_reasons(kind, cfg)
        if reasons:
            accepted_unsafe.append(f"{what}: {'; '.join(reasons)[:300]}")
    assert total >= 500, f"only {total} bad configs generated"
    assert not tracebacks, f"{len(tracebacks)} tracebacks:\n" + "\n".join(tracebacks)
    assert not hangs, f"{len(hangs)} hangs:\n" + "\n".join(hangs)
    assert not accepted_must_refuse, f"{len(accepted_must_refuse)} unsafe configs accepted:\n" + \
        "\n".join(accepted_must_refuse)
    assert not accepted_unsafe, f"{len(accepted_unsafe)} unsafe values accepted:\n" + "\n".join(accepted_unsafe)
    assert not unnamed, "refusals that do not name the file:\n" + "\n".join(unnamed)
    assert refused > total // 2


@pytest.mark.parametrize("path", shipped(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shipped_configs_are_safe(path: Path):
    """The oracle above finds nothing in the shipped configs themselves (else the fuzzing proves nothing)."""
    assert unsafe_reasons(path.parent.name, _loaders()[path.parent.name](path)) == []
