"""Properties of ``cograsp.runtime.grasping.candidates.sample_grasp_candidates`` (paper App. A), checked with shapely.

Situations: every task in configs/tasks, and every 17th situation of configs/datasets/training.yaml and
generalisation.yaml (a spread over scenes, objects, tables and yaws). Geometry that decides a check is rebuilt here
from the config numbers with shapely, independent of runtime/geometry.

Regression: training situation 510 (start yaw exactly -pi/2) once kept bases overlapping the object, when
``convex_hull`` lost corners to round-off (tests/test_geometry.py::test_minkowski_sum_rectangle_at_minus_half_pi).
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely import affinity
from shapely.geometry import LineString, Polygon, box

from cograsp.runtime.config.scenes import Obstacle
from cograsp.runtime.grasping.candidates import ARM_APPROACH_ALLOWANCE, REJECTION_REASONS, sample_grasp_candidates
from cograsp.runtime.scene.datasets import load_dataset
from cograsp.runtime.scene.situation import Situation
from cograsp.runtime.scene.tasks import load_task

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
TASKS = tuple(p.stem for p in sorted((CONFIGS / "tasks").glob("*.yaml")))
DATASETS = ("training", "generalisation")
STEP = 17



def _dataset_size(name: str) -> int:
    return len(load_dataset(CONFIGS / "datasets" / f"{name}.yaml"))


POSTS = [("posts", "default"), ("posts", "lab_l_panel")]  # tasks with extra posts, see _with_posts
KEYS = ([("task", t) for t in TASKS] + [(d, i) for d in DATASETS for i in range(0, _dataset_size(d), STEP)]
        + POSTS)


def _id(key) -> str:
    return f"{key[0]}-{key[1]}"


def _params(keys):
    return [pytest.param(k, id=_id(k)) for k in keys]


@cache
def _dataset(name: str):
    return list(load_dataset(CONFIGS / "datasets" / f"{name}.yaml").situations())


@cache
def _situation(key):
    kind, which = key
    if kind == "task":
        return load_task(CONFIGS / "tasks" / f"{which}.yaml").situation
    if kind == "posts":
        return _with_posts(_situation(("task", which)))
    return _dataset(kind)[which]


POST_HEIGHTS = (2.0, 0.30)  # [m] above and below the grasp height (0.45 m)


def _with_posts(situation) -> Situation:
    """The situation with 2 x 2 cm posts 12 cm from every grasp point every 30 degrees, and 5 cm from it (inside
    the arm's approach allowance, which covers only the object) every 30 degrees from 15, all off the object,
    alternately tall and low. The config scenes never exercise the arm-obstacle rule (a base whose grown footprint
    clears the walls never reaches across one); here an arm line through a post can have a clear footprint."""
    outline = _outline(situation)
    posts = []
    rings = [(0.12, deg) for deg in range(0, 360, 30)] + [(0.05, deg) for deg in range(15, 360, 30)]
    for gi, g in enumerate(_world(situation.T_world_object_start, situation.object.grasp_points)):
        for j, (dist, deg) in enumerate(rings):
            c = g + dist * np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
            if box(c[0] - 0.01, c[1] - 0.01, c[0] + 0.01, c[1] + 0.01).distance(outline) < 0.01:
                continue
            posts.append(Obstacle(f"post_{gi}_{j}", "wall", (float(c[0]), float(c[1])), (0.02, 0.02), 0.0,
                                  POST_HEIGHTS[(gi + j) % 2]))
    scene = dataclasses.replace(situation.scene, name=situation.scene.name + "_posts",
                                obstacles=situation.scene.obstacles + tuple(posts))
    return Situation(scene, situation.object, situation.T_world_object_start, situation.p_world_goal,
                     situation.goal_yaw)


@cache
def _candidates(key):
    return sample_grasp_candidates(_situation(key))


# ---------------------------------------------------------------------------------------------------------------
# independent geometry (shapely, straight from the config numbers)


def _world(T, pts) -> np.ndarray:
    """Object-frame points (n, 2) at pose T, written out with cos/sin."""
    pts = np.asarray(pts, dtype=float)
    c, s = math.cos(T.yaw), math.sin(T.yaw)
    return np.stack([T.x + c * pts[:, 0] - s * pts[:, 1], T.y + s * pts[:, 0] + c * pts[:, 1]], axis=1)


def _obstacle_shapes(scene) -> list[tuple[object, Polygon]]:
    out = []
    for o in scene.obstacles:
        hx, hy = 0.5 * o.size[0], 0.5 * o.size[1]
        shape = affinity.rotate(box(-hx, -hy, hx, hy), o.yaw, origin=(0, 0), use_radians=True)
        out.append((o, affinity.translate(shape, *o.center)))
    return out


def _grown_footprint(base, center) -> Polygon:
    """The base footprint grown by its margin on every side, at ``center``, at the bases' constant yaw."""
    hx, hy = 0.5 * base.footprint[0] + base.margin, 0.5 * base.footprint[1] + base.margin
    shape = affinity.rotate(box(-hx, -hy, hx, hy), base.yaw, origin=(0, 0), use_radians=True)
    return affinity.translate(shape, float(center[0]), float(center[1]))


def _footprints(situation, center) -> list[Polygon]:
    """Ungrown and grown footprints from the library, and the grown one built here: all must be clear."""
    base = situation.robots.base
    return [
        Polygon(base.footprint_polygon(center).vertices),
        Polygon(base.footprint_polygon(center, inflate=base.margin).vertices),
        _grown_footprint(base, center),
    ]


def _outline(situation) -> Polygon:
    return Polygon(_world(situation.T_world_object_start, situation.object.polygon))


def _arm_end(base_xy, grasp_xy) -> np.ndarray:
    """The point ARM_APPROACH_ALLOWANCE before the grasp point on the line from the base."""
    d = np.asarray(grasp_xy) - np.asarray(base_xy)
    return np.asarray(base_xy) + d * (1.0 - ARM_APPROACH_ALLOWANCE / np.linalg.norm(d))


# ---------------------------------------------------------------------------------------------------------------
# shape, layout and bookkeeping


@pytest.mark.parametrize("key", _params(KEYS))
def test_output_shape_and_dtype(key):
    """configs is a non-empty (m, 4) float array with matching (m,) integer index arrays (every situation here
    has some free grasp configuration, so the other properties are not vacuous)."""
    c = _candidates(key)
    assert c.configs.ndim == 2 and c.configs.shape[1] == 4
    assert np.issubdtype(c.configs.dtype, np.floating)
    assert c.m == c.configs.shape[0] > 0
    assert c.grasp_index.shape == c.sample_index.shape == (c.m,)
    assert np.issubdtype(c.grasp_index.dtype, np.integer) and np.issubdtype(c.sample_index.dtype, np.integer)
    assert np.all(np.isfinite(c.configs))


@pytest.mark.parametrize("key", _params(KEYS))
def test_rows_on_sample_circle(key):
    """Every base lies exactly ``arm.sample_radius`` from its grasp point (1e-9 m)."""
    s, c = _situation(key), _candidates(key)
    dist = np.hypot(*(c.configs[:, :2] - c.configs[:, 2:]).T)
    np.testing.assert_allclose(dist, s.robots.arm.sample_radius, rtol=0, atol=1e-9)


@pytest.mark.parametrize("key", _params(KEYS))
def test_grasp_columns_are_start_pose_grasp_points(key):
    """Columns 2-3 are the object's grasp points at the start pose, row by row through grasp_index."""
    s, c = _situation(key), _candidates(key)
    g = s.object.grasp_points
    assert np.all((c.grasp_index >= 0) & (c.grasp_index < len(g)))
    expected = _world(s.T_world_object_start, g)[c.grasp_index]
    np.testing.assert_allclose(c.configs[:, 2:], expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(c.p_world_grasp, s.p_world_grasp_points[c.grasp_index])


@pytest.mark.parametrize("key", _params(KEYS))
def test_at_most_samples_per_grasp_point(key):
    """No grasp point has more than ``arm.samples`` rows, and sample indices lie in [0, samples)."""
    s, c = _situation(key), _candidates(key)
    n = s.robots.arm.samples
    assert np.bincount(c.grasp_index, minlength=len(s.object.grasp_points)).max() <= n
    assert np.all((c.sample_index >= 0) & (c.sample_index < n))


@pytest.mark.parametrize("key", _params(KEYS))
def test_sample_index_matches_angle(key):
    """sample_index k is the angle of (base - grasp) from the world x axis in steps of 2 pi / samples."""
    s, c = _situation(key), _candidates(key)
    n = s.robots.arm.samples
    d = c.configs[:, :2] - c.configs[:, 2:]
    steps = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi) / (2 * np.pi / n)
    k = np.rint(steps)
    np.testing.assert_allclose(steps, k, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(np.mod(k.astype(int), n), c.sample_index)


@pytest.mark.parametrize("key", _params(KEYS))
def test_rows_sorted_by_grasp_then_sample(key):
    """Rows come in strictly increasing (grasp_index, sample_index) order: sorted, no duplicates."""
    s, c = _situation(key), _candidates(key)
    order = c.grasp_index * s.robots.arm.samples + c.sample_index
    assert np.all(np.diff(order) > 0)


@pytest.mark.parametrize("key", _params(KEYS))
def test_rejected_counts_add_up(key):
    """Each sampled base is either kept or counted under exactly one reason: sum(rejected) + m = g x samples."""
    s, c = _situation(key), _candidates(key)
    assert tuple(c.rejected) == REJECTION_REASONS
    assert all(isinstance(v, int) and v >= 0 for v in c.rejected.values())
    assert sum(c.rejected.values()) + c.m == len(s.object.grasp_points) * s.robots.arm.samples


@pytest.mark.parametrize("key", _params([("task", t) for t in TASKS] + [("training", 0), ("generalisation", 17)]))
def test_deterministic(key):
    """Two runs give bitwise-equal arrays and equal counts (tasks: also from a freshly loaded situation)."""
    s = _situation(key)
    runs = [sample_grasp_candidates(s), sample_grasp_candidates(s)]
    if key[0] == "task":
        runs.append(sample_grasp_candidates(load_task(CONFIGS / "tasks" / f"{key[1]}.yaml").situation))
    first = runs[0]
    for other in runs[1:]:
        for a, b in ((first.configs, other.configs), (first.grasp_index, other.grasp_index),
                     (first.sample_index, other.sample_index)):
            assert a.dtype == b.dtype and a.shape == b.shape
            assert a.tobytes() == b.tobytes()
        assert first.rejected == other.rejected


# ---------------------------------------------------------------------------------------------------------------
# collision rules, checked with shapely


@pytest.mark.parametrize("key", _params(KEYS))
def test_footprint_inside_bounds(key):
    """Every kept base's footprint, ungrown and grown by the margin, lies inside the scene bounds."""
    s, c = _situation(key), _candidates(key)
    (x0, y0), (x1, y1) = s.scene.bounds
    bounds = box(x0, y0, x1, y1)
    for p in c.p_world_base:
        for fp in _footprints(s, p):
            assert bounds.covers(fp), p.tolist()


@pytest.mark.parametrize("key", _params(KEYS))
def test_footprint_clear_of_obstacles(key):
    """Every kept base's footprint (ungrown and grown) touches no obstacle, whatever its height."""
    s, c = _situation(key), _candidates(key)
    obstacles = _obstacle_shapes(s.scene)
    tree = shapely.STRtree([shape for _, shape in obstacles])
    for p in c.p_world_base:
        for fp in _footprints(s, p):
            hits = tree.query(fp, predicate="intersects")
            assert len(hits) == 0, (p.tolist(), [obstacles[i][0].name for i in hits])


@pytest.mark.parametrize("key", _params(KEYS))
def test_footprint_clear_of_object(key):
    """Every kept base's footprint (ungrown and grown) is clear of the object outline at its start pose."""
    s, c = _situation(key), _candidates(key)
    outline = _outline(s)
    bad = [p.tolist() for p in c.p_world_base if any(fp.intersects(outline) for fp in _footprints(s, p))]
    assert not bad, f"{len(bad)} bases overlap the object, e.g. {bad[:3]}"


@pytest.mark.parametrize("key", _params(KEYS))
def test_arm_clear_of_tall_obstacles(key):
    """The arm line from base centre to grasp point crosses no obstacle taller than the grasp height."""
    s, c = _situation(key), _candidates(key)
    tall = [shape for o, shape in _obstacle_shapes(s.scene) if o.height > s.object.grasp_height]
    assert tall  # walls: the check is not vacuous
    for row in c.configs:
        arm = LineString([row[:2], row[2:]])
        assert not any(arm.intersects(t) for t in tall), row.tolist()


@pytest.mark.parametrize("key", _params(KEYS))
def test_arm_clear_of_object(key):
    """The arm line stays off the object except for the last ARM_APPROACH_ALLOWANCE before the grasp point."""
    s, c = _situation(key), _candidates(key)
    outline = _outline(s)
    for row in c.configs:
        assert not LineString([row[:2], _arm_end(row[:2], row[2:])]).intersects(outline), row.tolist()


# ---------------------------------------------------------------------------------------------------------------
# brute force re-implementation of the App. A filter

TOUCH = 1e-9  # [m] shapely distances up to this count as touching (closed sets), see the test docstring


def _brute_force(situation) -> tuple[dict[tuple[int, int], np.ndarray], dict[str, int]]:
    """Slow App. A filter: loop over grasp points and sample angles, apply the module docstring's rules in order
    (first failing rule is the reason). Returns {(grasp, sample): (4,) config} of kept bases and the counts."""
    sc, obj, arm, base = situation.scene, situation.object, situation.robots.arm, situation.robots.base
    (x0, y0), (x1, y1) = sc.bounds
    bounds = box(x0 - TOUCH, y0 - TOUCH, x1 + TOUCH, y1 + TOUCH)
    obstacles = [shape for _, shape in _obstacle_shapes(sc)]
    tall = [shape for o, shape in _obstacle_shapes(sc) if o.height > obj.grasp_height]
    outline = _outline(situation)
    kept: dict[tuple[int, int], np.ndarray] = {}
    rejected = dict.fromkeys(REJECTION_REASONS, 0)
    for gi, g in enumerate(_world(situation.T_world_object_start, obj.grasp_points)):
        for k in range(arm.samples):
            angle = 2.0 * math.pi * k / arm.samples
            b = g + arm.sample_radius * np.array([math.cos(angle), math.sin(angle)])
            fp = _grown_footprint(base, b)
            arm_line = LineString([b, g])
            if not bounds.covers(fp):
                reason = "bounds"
            elif any(fp.distance(o) <= TOUCH for o in obstacles):
                reason = "obstacle"
            elif fp.distance(outline) <= TOUCH:
                reason = "object"
            elif any(arm_line.distance(o) <= TOUCH for o in tall):
                reason = "arm_obstacle"
            elif LineString([b, _arm_end(b, g)]).distance(outline) <= TOUCH:
                reason = "arm_object"
            else:
                reason = None
            if reason is None:
                kept[(gi, k)] = np.concatenate([b, g])
            else:
                rejected[reason] += 1
    return kept, rejected


BRUTE_KEYS = [("task", t) for t in TASKS] + POSTS + [
    ("training", 136),  # training_a/bar/table_6/yaw+1.047: arm lines running along the bar's edges
    ("training", 510),  # the convex_hull bug
    ("generalisation", 17),  # t_panel
    ("generalisation", 68),  # triangle
    ("generalisation", 136),  # asymmetric_panel, 1440 samples, many tangent arm lines
]


@pytest.mark.parametrize("key", _params(BRUTE_KEYS))
def test_matches_brute_force(key):
    """The library keeps exactly the rows the brute-force shapely filter keeps, with the same configs and the same
    per-reason counts.

    Touching counts as a collision (closed sets), with a 1e-9 m tolerance: with exact predicates (tolerance 0) the
    brute force keeps a few extra rows per situation, e.g. training 136 grasp 0 sample 40. Those are all bases on the
    extension of an object edge through the grasp point (sample angle parallel to the edge at the start yaw), whose
    arm line runs along the edge: mathematically it touches the object and is rejected ("arm_object"), but the
    rotated coordinates put it 1e-16 m off the edge, which shapely's exact test calls clear. The library's segment
    test treats near-parallel edges with a 1e-12 tolerance and rejects them, which is the intended answer.
    """
    s, c = _situation(key), _candidates(key)
    kept, rejected = _brute_force(s)
    ours = {(int(g), int(k)): row for g, k, row in zip(c.grasp_index, c.sample_index, c.configs)}
    only_ours, only_brute = sorted(set(ours) - set(kept)), sorted(set(kept) - set(ours))
    assert not only_ours and not only_brute, f"library only: {only_ours[:8]}, brute force only: {only_brute[:8]}"
    for key_row, row in ours.items():
        np.testing.assert_allclose(row, kept[key_row], rtol=0, atol=1e-12)
    assert c.rejected == rejected


@pytest.mark.parametrize("key", _params(POSTS))
def test_posts_exercise_arm_rule(key):
    """With posts, some bases are rejected only for the arm crossing a tall post, while kept arms may pass over
    low posts (lower than the grasp height): both sides of the arm-obstacle rule are exercised."""
    s, c = _situation(key), _candidates(key)
    assert c.rejected["arm_obstacle"] > 0
    low = [shape for o, shape in _obstacle_shapes(s.scene) if o.height < s.object.grasp_height
           and o.name.startswith("post_")]
    over_low = sum(any(LineString([r[:2], r[2:]]).intersects(p) for p in low) for r in c.configs)
    assert over_low > 0
