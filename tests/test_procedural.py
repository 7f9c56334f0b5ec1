"""The procedural family (runtime/procedural): deterministic per seed, every drawn situation valid (checked here
with the runtime's own geometry and shapely, apart from the generator's checks), exported YAML loading back to the
same content hash, the contact sheet made at a small size, config errors naming the file and the key."""

from __future__ import annotations

import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy import ndimage

from cograsp.runtime.config.objects import load_object
from cograsp.runtime.config.scenes import load_scene
from cograsp.runtime.errors import ConfigError
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.procedural.family import ProceduralDataset
from cograsp.runtime.procedural.limits import (
    GRASP_HEIGHT_RANGE,
    OBJECT_MAX_MASS,
    OBJECT_MAX_RADIUS,
    OBJECT_MIN_EXTENT,
    PANEL_DENSITY,
    PASSAGE_SLACK,
    THICKNESS_RANGE,
)
from cograsp.runtime.procedural.objects import SHAPES
from cograsp.runtime.scene.datasets import load_dataset
from cograsp.runtime.scene.tasks import load_task
from cograsp.runtime.scene.world import scene_geometry

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "configs" / "datasets" / "procedural.yaml"


def family(tmp_path: Path, name: str = "fam", seed: int = 7, scenes: int = 6, per_scene: int = 2, tables: int = 1,
           yaws: int = 2, extra: str = "") -> Path:
    path = tmp_path / "datasets" / f"{name}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"name: {name}\nfamily: procedural\nseed: {seed}\nscenes: {scenes}\nobjects_per_scene: {per_scene}"
                    f"\ntables: {tables}\nyaws: {yaws}\ngoal: nearest_room_across\n{extra}")
    return path


def test_shipped_family_loads_as_a_dataset():
    ds = load_dataset(SHIPPED)
    assert isinstance(ds, ProceduralDataset)
    assert len(ds) == 48 * 2 * 2 * 3


def test_same_seed_same_situations(tmp_path: Path):
    path = family(tmp_path)
    a = [s.content_hash() for s in load_dataset(path).situations()]
    fresh = load_dataset(path)
    b = [fresh.situation(i).content_hash() for i in reversed(range(len(fresh)))][::-1]  # any order of access
    assert a == b and len(set(a)) == len(a)
    other = [s.content_hash() for s in load_dataset(family(tmp_path, "other", seed=8)).situations()]
    assert not set(a) & set(other)


def _least_width(polygon: np.ndarray) -> float:
    angles = np.linspace(0.0, math.pi, 721)
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    proj = polygon @ d.T
    return float(np.min(proj.max(axis=0) - proj.min(axis=0)))


def _object_problems(obj, mass_bound: float, least_bound: float) -> list[str]:
    out = []
    poly = shapely.Polygon(obj.polygon)
    if not (poly.is_valid and poly.exterior.is_simple and poly.exterior.is_ccw):
        out.append("outline not simple and counter-clockwise")
    far = max(poly.exterior.distance(shapely.Point(p)) for p in obj.grasp_points)
    if far > 0.01 or len(obj.grasp_points) < 4:
        out.append(f"{len(obj.grasp_points)} grasp points, one {far:.3f} m off the outline")
    gaps = np.linalg.norm(obj.grasp_points[:, None] - obj.grasp_points[None], axis=2) + np.eye(len(obj.grasp_points))
    if gaps.min() < 0.04:
        out.append("two grasp points closer than 4 cm")
    if np.max(np.linalg.norm(obj.polygon, axis=1)) > OBJECT_MAX_RADIUS + 1e-9:
        out.append("outline beyond the family's radius")
    extent = max(poly.hausdorff_distance(shapely.Point(p)) for p in obj.polygon)
    if extent < OBJECT_MIN_EXTENT - 1e-9:
        out.append(f"extent {extent:.2f} m")
    if _least_width(obj.polygon) > least_bound + 1e-3:
        out.append(f"least width {_least_width(obj.polygon):.3f} m")
    mass = PANEL_DENSITY * poly.area * obj.thickness
    if mass > mass_bound + 1e-9:
        out.append(f"{mass:.2f} kg")
    if not GRASP_HEIGHT_RANGE[0] <= obj.grasp_height <= GRASP_HEIGHT_RANGE[1]:
        out.append(f"grasp height {obj.grasp_height}")
    if not THICKNESS_RANGE[0] <= obj.thickness <= THICKNESS_RANGE[1]:
        out.append(f"thickness {obj.thickness}")
    return out


def _scene_problems(ds: ProceduralDataset, k: int) -> list[str]:
    """The passage and table checks of the family, redone with SceneGeometry on a 0.1 m grid."""
    drawn = ds.drawn_scene(k)
    scene, layout = drawn.scene, drawn.layout
    geom = scene_geometry(scene)
    out = []
    lo, hi = scene.lower, scene.upper
    xs, ys = np.arange(lo[0] + 0.05, hi[0], 0.1), np.arange(lo[1] + 0.05, hi[1], 0.1)
    gx, gy = np.meshgrid(xs, ys)
    free = geom.base_free(np.stack([gx.ravel(), gy.ravel()], axis=1)).reshape(gx.shape)
    labels, _ = ndimage.label(free)
    # a straight line of base positions through each passage, from 0.6 m before the wall to 0.6 m past it
    for ya, yb in layout.passages:
        line = np.stack([np.linspace(layout.wall[0] - 0.6, layout.wall[1] + 0.6, 80), np.full(80, (ya + yb) / 2)], 1)
        if not geom.base_free(line).all():
            out.append(f"a base does not pass the passage at y {ya}-{yb}")
    ya, yb = layout.passages[0]
    line = np.stack([np.linspace(layout.wall[0] - 0.6, layout.wall[1] + 0.6, 20), np.full(20, (ya + yb) / 2)], 1)
    cells = labels[np.abs(ys[:, None] - line[:, 1]).argmin(0), np.abs(xs[:, None] - line[:, 0]).argmin(0)]
    if not cells.any():
        return out + ["the first passage's approach is blocked"]
    main = np.bincount(cells[cells > 0]).argmax()
    for table in scene.tables:
        d = np.hypot(*(np.stack([gx, gy]) - np.asarray(table.center)[:, None, None]))
        ring = (d <= 0.5 * math.hypot(*table.size) + 0.7) & (labels == main)
        if not ring.any():
            out.append(f"{table.name}: no reachable base position within reach")
    for room in scene.rooms:
        d = np.hypot(*(np.stack([gx, gy]) - np.asarray(room.center)[:, None, None]))
        if not ((d <= OBJECT_MAX_RADIUS + 0.7) & (labels == main)).any():
            out.append(f"{room.name}: no reachable base position near it")
    return out


def _situation_problems(ds: ProceduralDataset, k: int, situation) -> list[str]:
    """The object fits on its table and in its goal room at every yaw, the goal lies across the wall."""
    scene, layout = situation.scene, ds.drawn_scene(k).layout
    geom = scene_geometry(scene)
    heights = [o.height for o in scene.tables]
    out = []
    # the object fits on its table and in its goal room at every yaw, and the handles clear every table
    yaws = np.linspace(-math.pi, math.pi, 36, endpoint=False)
    for p in (situation.T_world_object_start.translation, np.asarray(situation.p_world_goal)):
        poses = np.column_stack([np.full(36, p[0]), np.full(36, p[1]), yaws])
        worst = max(float(v.max()) for v in geom.object_overlaps(situation.object, poses).values())
        if worst > 0:
            out.append(f"the object hits a wall at ({p[0]:.2f}, {p[1]:.2f}) by {worst:.3f} m")
    if situation.object.grasp_height - 0.04 - 0.01 < max(heights) - 1e-9:
        out.append("the handles of the carried object do not clear a table")
    side = np.sign(situation.T_world_object_start.x - sum(layout.wall) / 2)
    if np.sign(situation.p_world_goal[0] - sum(layout.wall) / 2) != -side:
        out.append("the goal is on the start side")
    if situation.goal_room is None or scene.room(situation.goal_room).occupied:
        out.append("the goal is no unoccupied room")
    return out


def test_a_thousand_draws_are_valid(tmp_path: Path):
    """1,000 situations, each its own object, two to a scene: every one passes the loaders, make_situation and the
    checks above."""
    ds = load_dataset(family(tmp_path, "thousand", seed=11, scenes=500, per_scene=2, tables=1, yaws=1))
    least = ds.object_ranges.max_least_width
    assert least == pytest.approx(0.9 - PASSAGE_SLACK)
    problems, shapes, widths, two, outer = [], set(), [], 0, 0
    for i, situation in enumerate(ds.situations()):
        k, j, _, _ = ds.index(i)
        drawn = ds.drawn_object(k, j)
        shapes.add(drawn.shape)
        found = _object_problems(situation.object, OBJECT_MAX_MASS, least) + _situation_problems(ds, k, situation)
        if j == 0:
            layout = ds.drawn_scene(k).layout
            widths += [b - a for a, b in layout.passages]
            two += len(layout.passages) == 2
            outer += any(o.name == "wall_south" for o in situation.scene.obstacles)
            w, d = situation.scene.upper - situation.scene.lower
            if not (6.0 <= w <= 12.0 and 4.0 <= d <= 8.0 and situation.scene.resolution == 0.05):
                found.append(f"bounds {w} x {d}")
            found += _scene_problems(ds, k)
        problems += [f"{i} ({situation.name}): {p}" for p in found]
    assert not problems, "\n".join(problems[:20])
    assert shapes == set(SHAPES)
    assert 0.9 - 1e-9 <= min(widths) < 1.0 and 1.5 < max(widths) <= 1.6 + 1e-9
    assert len(ds) == 1000 and len(shapes) == len(SHAPES)
    assert 75 < two < 175 and 175 < outer < 325   # of 500 scenes: a second passage one time in four, outer walls in two


def test_same_seed_same_situations_in_another_process(tmp_path: Path):
    """No draw depends on the process (Python's string hashing, import order): another interpreter with another
    hash seed lists the same content hashes."""
    path = family(tmp_path, scenes=3)
    code = ("import sys; from cograsp.runtime.scene.datasets import load_dataset; "
            "print(' '.join(s.content_hash() for s in load_dataset(sys.argv[1]).situations()))")
    done = subprocess.run([sys.executable, "-c", code, str(path)], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, env={**os.environ, "PYTHONHASHSEED": "12345"})
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == [s.content_hash() for s in load_dataset(path).situations()]


def test_the_arm_reaches_the_family_s_grasp_heights():
    """The grasp height range is what the Gen3-lite model reaches at every radius of its reach band, from the front
    and from the side, with the handle's approach (the numpy IK the twin and the planner's arm check use)."""
    from cograsp.runtime.arm.ik import solve_cold
    from cograsp.runtime.arm.poses import grasp_tool_rotation
    from cograsp.runtime.config.robots import DEFAULT_ARM_MOUNT

    for z in GRASP_HEIGHT_RANGE:
        for r in (0.35, 0.55, 0.70):
            for bearing in (0.0, 1.0):
                u = np.array([math.cos(bearing), math.sin(bearing)])
                p = np.array([r * u[0], r * u[1], z - DEFAULT_ARM_MOUNT[2]])
                answer = solve_cold(p, grasp_tool_rotation(p, np.array([-u[0], -u[1], 0.0])))
                assert answer.ok, (z, r, bearing)


def test_objects_weigh_what_the_twin_weighs():
    from cograsp.sim_twin.world import OBJECT_DENSITY

    assert PANEL_DENSITY == OBJECT_DENSITY


def test_export_loads_back_to_the_same_hash(tmp_path: Path):
    from cograsp.runtime.procedural.export import export_situation

    ds = load_dataset(family(tmp_path, yaws=3))
    for i in (0, 7, len(ds) - 1):
        s = ds.situation(i)
        done = export_situation(s, tmp_path / "out", f"t{i}")
        assert load_task(done.task).situation.content_hash() == s.content_hash() == done.content_hash
        scene, obj = load_scene(done.scene), load_object(done.object)
        assert scene.name == s.scene.name and np.array_equal(obj.polygon, s.object.polygon)
        assert done.robots is not None and done.robots.is_file()
    # a hand-written dataset's situation too
    shipped = next(iter(load_dataset(ROOT / "configs/datasets/lab.yaml").situations()))
    done = export_situation(shipped, tmp_path / "lab", "lab_0")
    assert load_task(done.task).situation.content_hash() == shipped.content_hash()


def test_export_command(tmp_path: Path, capsys):
    from cograsp.runtime.cli.main import main

    path = family(tmp_path)
    assert main(["scene", "export", str(path), "--situation", "3", "--out", str(tmp_path / "x")]) == 0
    task = tmp_path / "x" / "tasks" / "fam_00003.yaml"
    assert load_task(task).situation.content_hash() == load_dataset(path).situation(3).content_hash()
    assert "content hash" in capsys.readouterr().out
    assert main(["candidates", str(task), "--out", str(tmp_path / "c.npz")]) == 0   # a task as any other
    assert main(["scene", "export", str(path), "--situation", "99", "--out", str(tmp_path / "y")]) == 2


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def test_contact_sheet_small(tmp_path: Path, capsys):
    """The gallery as CI makes it: four panels of a seeded sample of the shipped family, at a small size."""
    from cograsp.runtime.cli.main import main

    out = tmp_path / "sheet.png"
    argv = ["scene", "show", str(SHIPPED), "--sample", "4", "--columns", "2", "--panel-size", "1.5", "--dpi", "60",
            "--out", str(out)]
    assert main(argv) == 0
    width, height = _png_size(out)
    assert 150 <= width <= 200 and 100 <= height <= 200
    said = capsys.readouterr().out
    assert "4 of 576 situations" in said
    assert main(argv[:-1] + [str(tmp_path / "again.png")]) == 0
    assert said.splitlines()[0] == capsys.readouterr().out.splitlines()[0]   # the same sample for the same seed


@pytest.mark.parametrize("extra,key,message", [
    ("scene: {passage_width: [0.5, 1.0]}\n", "scene.passage_width[0]", "within [0.8, 3]"),
    ("scene: {tables: [3, 2]}\n", "scene.tables", "exceeds"),
    ("scene: {outer_walls: 2}\n", "scene.outer_walls", "probability"),
    ("scene: {doors: 2}\n", "scene.doors", "unknown key"),
    ("object: {shapes: [bar, disc]}\n", "object.shapes[1]", "not a shape"),
    ("object: {shapes: [bar, bar]}\n", "object.shapes[1]", "twice"),
    ("object: {grasp_height: [0.3, 0.5]}\n", "object.grasp_height[0]", "reach"),
    ("object: {thickness: [0.02, 0.2]}\n", "object.thickness[1]", "handles"),
])
def test_config_errors_name_file_and_key(tmp_path: Path, extra: str, key: str, message: str):
    path = family(tmp_path, extra=extra)
    with pytest.raises(ConfigError) as exc:
        load_dataset(path)
    assert exc.value.source == str(path) and exc.value.field == key and message in exc.value.reason


def test_counts_are_bounded(tmp_path: Path):
    with pytest.raises(ConfigError, match="tables: 3 start tables"):
        load_dataset(family(tmp_path, tables=3))
    with pytest.raises(ConfigError, match="scenes: must be 1 to 10000"):
        load_dataset(family(tmp_path, scenes=10**6))
    with pytest.raises(ConfigError, match="seed: must be 0 to 9223372036854775807, got an integer of 401 digits"):
        load_dataset(family(tmp_path, seed=10**400))
    with pytest.raises(ConfigError, match="family"):
        load_dataset(_rewrite(family(tmp_path), "family: procedural", "family: random"))


def _rewrite(path: Path, old: str, new: str) -> Path:
    path.write_text(path.read_text().replace(old, new))
    return path


def test_generation_spec_accepts_a_family(tmp_path: Path):
    """The dataset machinery reads a family as any dataset config: its spec, config hash and situation order."""
    from cograsp.learning.data.spec import GenerationSpec, config_hash, selected_indices, selected_situations

    path = family(tmp_path)
    spec = GenerationSpec(str(path), seed=0, max_pairs=3, max_situations=2)
    cfg = spec.config()
    situations = list(cfg.situations())
    picked = selected_situations(spec, situations)
    assert [k for k, _ in picked] == selected_indices(spec, len(cfg)) and len(picked) == 2
    assert all(s.content_hash() == cfg.situation(k).content_hash() for k, s in picked)
    assert config_hash(spec, cfg, situations) == config_hash(spec, spec.config())


def test_start_on_a_table_at_any_yaw_keeps_clear(tmp_path: Path):
    """Every object of a scene fits on every start table at every yaw (tables keep the family's radius clear)."""
    ds = load_dataset(family(tmp_path, scenes=3, per_scene=3, tables=2, yaws=1))
    for k in range(ds.n_scenes):
        scene = ds.drawn_scene(k).scene
        geom = scene_geometry(scene)
        for j in range(ds.objects_per_scene):
            obj = ds.drawn_object(k, j).object
            for table in ds.start_tables(k):
                c = scene.obstacle(table).center
                for yaw in np.linspace(-math.pi, math.pi, 24, endpoint=False):
                    assert not geom.object_collisions(obj, Pose2(c[0], c[1], float(yaw)))
