"""Procedural lab-like scenes: one dividing wall with one or two passages, tables on the start side, rooms and
obstacles (partitions, pillars, shelves, free-standing panels) on the goal side.

A scene is drawn in a canonical frame (the dividing wall across x, the start side at small x), then mirrored in x
and in y at random. Every value is rounded (positions to 1 mm, yaws to 1e-4 rad) before the scene is built, so
that its YAML reads back to the same numbers. The drawn mapping goes through :func:`cograsp.runtime.config.scenes.
parse_scene`, the loader of hand-written scenes, and then through :func:`scene_problems`:

- each passage: the base footprint (with its margin) passes it, on the map's raster of base positions shrunk by
  ``ROUTE_CLEARANCE`` (every route below is looked for on that raster);
- each start table: free base positions on the passages' side of the map lie within the arm's reach of the table's
  footprint, far enough apart for both robots at once; the table stands at least ``OBJECT_MAX_RADIUS`` +
  ``OBJECT_CLEARANCE`` from every wall and map edge, so every object of the family fits on it at every yaw;
- each goal room: on the goal side, as clear of walls and edges as a table, both robots can stand near it.

A draw that fails a check is drawn again from the next seed (at most ``MAX_ATTEMPTS`` times).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from cograsp.runtime.config.scenes import SceneConfig, parse_scene
from cograsp.runtime.errors import ConfigError
from cograsp.runtime.geometry.convex import ConvexPolygon
from cograsp.runtime.geometry.polygon import distance_to_boundary
from cograsp.runtime.procedural.limits import OBJECT_CLEARANCE, OBJECT_MAX_RADIUS, PASSAGE_MIN_SLACK, WALL_HEIGHT

#: draws of one scene before the family gives up (a draw fails when its tables or rooms do not fit, or a check fails)
MAX_ATTEMPTS = 40
OUTER_WALL = 0.1           # [m] thickness of the outer walls, when a scene has them (the training scenes' 0.1 m)
PASSAGE_END = 0.3          # [m] at least this much wall between a passage and the map edge
PASSAGE_GAP = 1.0          # [m] at least this much wall between two passages
APPROACH_DEPTH = 1.2       # [m] kept free of tables and obstacles in front of a passage, on both sides
APPROACH_SIDE = 0.3        # [m] ... and this far beside it
TABLE_GAP = 0.15           # [m] between the circles around two tables
OBSTACLE_GAP = 0.1         # [m] between the circles around two goal-side obstacles
ROOM_GAP = 1.5             # [m] between two room centres in an open goal area
PARTITION_THICKNESS = 0.1  # [m]
#: the centre of a table or room keeps this far from walls and edges: every object fits at every yaw
CLEAR = OBJECT_MAX_RADIUS + OBJECT_CLEARANCE
#: [m] the bases' routes keep this much clearance beyond their margin: the checks shrink the free base positions by
#: it before they look for routes, so that a gap of a raster cell or two between two tables (which the planner's
#: regions do not pass) joins nothing; a passage then needs ``PASSAGE_MIN_SLACK`` over the grown footprint
ROUTE_CLEARANCE = 0.5 * PASSAGE_MIN_SLACK


@dataclass(frozen=True)
class SceneRanges:
    """What a scene is drawn from (each pair is an inclusive [low, high] range; probabilities in [0, 1]).

    Attributes:
        width, depth: map extent in x and y [m].
        passage_width: [m] of each passage.
        second_passage: probability of a second passage.
        wall_thickness: [m] of the dividing wall (the passage's length).
        tables: how many tables on the start side.
        table_length, table_width: [m] of a table's sides.
        table_height: [m].
        rooms: how many goal rooms.
        obstacles: how many pillars, shelves and panels on the goal side.
        outer_walls: probability of walls along the map edges (else the bounds alone, as in the lab).
        resolution: raster cell [m], as the shipped scenes.
    """

    width: tuple[float, float] = (6.0, 12.0)
    depth: tuple[float, float] = (4.0, 8.0)
    passage_width: tuple[float, float] = (0.9, 1.6)
    second_passage: float = 0.25
    wall_thickness: tuple[float, float] = (0.1, 0.5)
    tables: tuple[int, int] = (2, 6)
    table_length: tuple[float, float] = (0.5, 1.2)
    table_width: tuple[float, float] = (0.4, 0.7)
    table_height: tuple[float, float] = (0.30, 0.40)
    rooms: tuple[int, int] = (1, 3)
    obstacles: tuple[int, int] = (0, 5)
    outer_walls: float = 0.5
    resolution: float = 0.05


@dataclass(frozen=True)
class SceneLayout:
    """What the draw knows about a scene beyond its config.

    Attributes:
        wall: (x_min, x_max) [m] of the dividing wall.
        start_side: -1 when the start side lies at x < wall, +1 when at x > wall.
        passages: (y_min, y_max) [m] of each passage.
        start_tables: the tables of the start side (every table of the scene).
        goal_rooms: the rooms of the goal side (every room of the scene).
    """

    wall: tuple[float, float]
    start_side: int
    passages: tuple[tuple[float, float], ...]
    start_tables: tuple[str, ...]
    goal_rooms: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class DrawnScene:
    """A drawn scene: the config, its layout, the mapping it was parsed from and the attempt that passed."""

    scene: SceneConfig
    layout: SceneLayout
    data: dict
    attempt: int


def _u(rng: np.random.Generator, lo_hi: Sequence[float], digits: int = 3) -> float:
    return round(float(rng.uniform(lo_hi[0], lo_hi[1])), digits)


def _box(name: str, kind: str, center, size, yaw: float, height: float) -> dict:
    return {"name": name, "kind": kind, "center": [round(float(center[0]), 3), round(float(center[1]), 3)],
            "size": [round(float(size[0]), 3), round(float(size[1]), 3)], "yaw": round(float(yaw), 4) + 0.0,
            "height": round(float(height), 3)}


def _dist_to_rect(p, rect) -> float:
    """[m] from point p (2,) to the axis-aligned rectangle (x0, x1, y0, y1), 0 inside."""
    dx = max(rect[0] - p[0], 0.0, p[0] - rect[1])
    dy = max(rect[2] - p[1], 0.0, p[1] - rect[3])
    return math.hypot(dx, dy)


def _layout(rng: np.random.Generator, r: SceneRanges, robots: str, name: str) -> tuple[dict, SceneLayout] | None:
    """One draw in the canonical frame, mirrored; None when its tables or rooms do not fit."""
    W, H = _u(rng, r.width, 1), _u(rng, r.depth, 1)
    outer = bool(rng.random() < r.outer_walls)
    e = OUTER_WALL if outer else 0.0
    x_lo, x_hi, y_lo, y_hi = e, W - e, e, H - e
    t = _u(rng, r.wall_thickness, 2)
    inner = x_hi - x_lo
    start_min, goal_min = 2 * CLEAR + 0.3, 2 * CLEAR + 0.2
    s_lo, s_hi = max(start_min, 0.35 * inner), min(0.6 * inner, inner - t - goal_min)
    if s_hi < s_lo:
        return None
    wx0 = round(x_lo + _u(rng, (s_lo, s_hi), 2), 3)
    wx1 = round(wx0 + t, 3)

    span = (y_lo + PASSAGE_END, y_hi - PASSAGE_END)
    two = bool(rng.random() < r.second_passage)
    widths = [_u(rng, r.passage_width, 2) for _ in range(2 if two else 1)]
    if two and sum(widths) + PASSAGE_GAP > span[1] - span[0]:
        widths = widths[:1]
    free = span[1] - span[0] - sum(widths) - (PASSAGE_GAP if len(widths) == 2 else 0.0)
    if free < 0:
        return None
    a = float(rng.uniform(0.0, free))
    passages = [(round(span[0] + a, 3), round(span[0] + a + widths[0], 3))]
    if len(widths) == 2:
        b = float(rng.uniform(0.0, free - a))
        y0 = passages[0][1] + PASSAGE_GAP + b
        passages.append((round(y0, 3), round(y0 + widths[1], 3)))

    obstacles: list[dict] = []
    if outer:
        obstacles += [_box("wall_south", "wall", (W / 2, e / 2), (W, e), 0.0, WALL_HEIGHT),
                      _box("wall_north", "wall", (W / 2, H - e / 2), (W, e), 0.0, WALL_HEIGHT),
                      _box("wall_west", "wall", (e / 2, H / 2), (e, H - 2 * e), 0.0, WALL_HEIGHT),
                      _box("wall_east", "wall", (W - e / 2, H / 2), (e, H - 2 * e), 0.0, WALL_HEIGHT)]
    cuts = [0.0] + [v for p in passages for v in p] + [H]
    for k in range(0, len(cuts), 2):
        ya, yb = cuts[k], cuts[k + 1]
        obstacles.append(_box(f"divider_{k // 2 + 1}", "wall", ((wx0 + wx1) / 2, (ya + yb) / 2), (t, yb - ya), 0.0,
                              WALL_HEIGHT))
    zones = [(wx0 - APPROACH_DEPTH, wx1 + APPROACH_DEPTH, ya - APPROACH_SIDE, yb + APPROACH_SIDE)
             for ya, yb in passages]

    # tables on the start side
    n_tables = int(rng.integers(r.tables[0], r.tables[1] + 1))
    tables: list[tuple[dict, float]] = []
    cx, cy = (x_lo + CLEAR, wx0 - CLEAR), (y_lo + CLEAR, y_hi - CLEAR)
    for k in range(n_tables):
        for _ in range(40):
            length, width = _u(rng, r.table_length, 2), _u(rng, r.table_width, 2)
            length, width = max(length, width), min(length, width)
            yaw = float(rng.choice([0.0, math.pi / 2])) if rng.random() < 0.5 else float(rng.uniform(-math.pi / 2,
                                                                                                       math.pi / 2))
            c = (_u(rng, cx), _u(rng, cy))
            rad = 0.5 * math.hypot(length, width)
            if any(math.dist(c, o["center"]) < rad + ro + TABLE_GAP for o, ro in tables):
                continue
            if any(_dist_to_rect(c, z) < rad + 0.1 for z in zones):
                continue
            height = _u(rng, r.table_height, 2)
            for o, ro in tables:  # an object on this table reaches over that one: one height for both
                if math.dist(c, o["center"]) < OBJECT_MAX_RADIUS + ro:
                    height = o["height"]
                    break
            tables.append((_box(f"table_{k + 1}", "table", c, (length, width), yaw, height), rad))
            break
    if len(tables) < r.tables[0]:
        return None
    for i, (o, _) in enumerate(tables):  # named in placement order: table_1, table_2, ...
        o["name"] = f"table_{i + 1}"
    obstacles += [o for o, _ in tables]

    # rooms on the goal side, in bays between partitions or in the open
    gx, gy = (wx1 + CLEAR, x_hi - CLEAR), (y_lo + CLEAR, y_hi - CLEAR)
    if gx[1] < gx[0] or gy[1] < gy[0]:
        return None
    n_rooms = int(rng.integers(r.rooms[0], r.rooms[1] + 1))
    bays = int((y_hi - y_lo) // (2 * CLEAR + PARTITION_THICKNESS + 0.1))
    rooms: list[list[float]] = []
    walls: list[tuple[float, float, float, float]] = []   # the partitions' rectangles, which obstacles keep off
    partitions = n_rooms >= 2 and bays >= 2 and rng.random() < 0.6
    if partitions:
        n_rooms = min(n_rooms, bays)
        depth = x_hi - wx1
        bay = (y_hi - y_lo) / n_rooms
        edges = [y_lo] + [y_lo + (k + float(rng.uniform(-0.1, 0.1))) * bay for k in range(1, n_rooms)] + [y_hi]
        plen = _u(rng, (0.35 * depth, 0.6 * depth), 2)
        for k in range(1, n_rooms):
            obstacles.append(_box(f"partition_{k}", "wall", (x_hi - plen / 2, edges[k]), (plen, PARTITION_THICKNESS),
                                  0.0, WALL_HEIGHT))
            walls.append((x_hi - plen, x_hi, edges[k] - PARTITION_THICKNESS / 2, edges[k] + PARTITION_THICKNESS / 2))
        for k in range(n_rooms):
            ylo = edges[k] + (PARTITION_THICKNESS / 2 if k > 0 else 0.0) + CLEAR
            yhi = edges[k + 1] - (PARTITION_THICKNESS / 2 if k < n_rooms - 1 else 0.0) - CLEAR
            xlo = max(gx[0], x_hi - plen)
            if yhi < ylo:
                return None
            rooms.append([_u(rng, (xlo if xlo <= gx[1] else gx[0], gx[1])), _u(rng, (ylo, yhi))])
    else:
        for _ in range(n_rooms):
            for _ in range(30):
                c = [_u(rng, gx), _u(rng, gy)]
                if all(math.dist(c, q) >= ROOM_GAP for q in rooms):
                    rooms.append(c)
                    break
    if len(rooms) < max(1, r.rooms[0]):
        return None

    # pillars, shelves and panels on the goal side
    placed: list[tuple[tuple[float, float], float]] = []
    for k in range(int(rng.integers(r.obstacles[0], r.obstacles[1] + 1))):
        kind = ("pillar", "shelf", "panel")[int(rng.integers(3))]
        for _ in range(30):
            if kind == "pillar":
                side = _u(rng, (0.2, 0.45), 2)
                size, yaw, height = (side, side), 0.0, 2.5
            elif kind == "shelf":
                size, height = (_u(rng, (0.8, 1.8), 2), _u(rng, (0.3, 0.5), 2)), _u(rng, (1.6, 2.2), 2)
                yaw = float(rng.choice([0.0, math.pi / 2]))
            else:
                size, height = (_u(rng, (1.0, 2.2), 2), _u(rng, (0.08, 0.15), 2)), _u(rng, (1.5, 2.0), 2)
                yaw = float(rng.choice([0.0, math.pi / 2])) if rng.random() < 0.7 else float(
                    rng.uniform(-math.pi / 2, math.pi / 2))
            rad = 0.5 * math.hypot(*size)
            c = (_u(rng, (wx1 + rad, x_hi - rad)) if x_hi - rad > wx1 + rad else None,
                 _u(rng, (y_lo + rad, y_hi - rad)))
            if c[0] is None:
                break
            if any(math.dist(c, q) < rad + CLEAR for q in rooms):
                continue
            if any(_dist_to_rect(c, z) < rad for z in zones):
                continue
            if any(_dist_to_rect(c, w) < rad + OBSTACLE_GAP for w in walls):
                continue
            if any(math.dist(c, q) < rad + rq + OBSTACLE_GAP for q, rq in placed):
                continue
            placed.append((c, rad))
            obstacles.append(_box(f"{kind}_{k + 1}", "wall", c, size, yaw, height))
            break

    occupied = [bool(rng.random() < 0.2) for _ in rooms]
    if all(occupied):
        occupied[0] = False
    room_maps = [{"name": f"room_{k + 1}", "center": [c[0], c[1]], "occupied": occ}
                 for k, (c, occ) in enumerate(zip(rooms, occupied))]

    # mirror
    flip_x, flip_y = bool(rng.random() < 0.5), bool(rng.random() < 0.5)
    for item in obstacles + room_maps:
        x, y = item["center"]
        item["center"] = [round(W - x, 3) if flip_x else x, round(H - y, 3) if flip_y else y]
        if "yaw" in item and flip_x != flip_y:
            item["yaw"] = -item["yaw"] + 0.0
    for item in obstacles[:4] if outer else ():  # the outer walls are named by where they ended up
        (x, y), (sx, sy) = item["center"], item["size"]
        item["name"] = ("wall_south" if y < H / 2 else "wall_north") if sx > sy else (
            "wall_west" if x < W / 2 else "wall_east")
    wall = (round(W - wx1, 3), round(W - wx0, 3)) if flip_x else (wx0, wx1)
    if flip_y:
        passages = [(round(H - b, 3), round(H - a, 3)) for a, b in reversed(passages)]
    data = {"name": name, "bounds": [[0.0, 0.0], [W, H]], "resolution": r.resolution, "robots": robots,
            "obstacles": obstacles, "rooms": room_maps}
    layout = SceneLayout(wall=wall, start_side=1 if flip_x else -1, passages=tuple(passages),
                         start_tables=tuple(o["name"] for o in obstacles if o["kind"] == "table"),
                         goal_rooms=tuple(m["name"] for m in room_maps))
    return data, layout


def draw_scene(seed: Sequence[int], ranges: SceneRanges, robots: str, name: str,
               source: str | Path | None = None) -> DrawnScene:
    """The scene of ``seed`` (a sequence of non-negative integers), its tables, rooms and passages checked.

    Args:
        seed: the words of the draw's seed (the family's seed and the scene's index).
        ranges: what to draw from.
        robots: the robots config, by name or path, as a scene config names it.
        name: the scene's name.
        source: the file the draw is made for (the dataset config): loader errors name it.

    Raises:
        ConfigError: no draw in ``MAX_ATTEMPTS`` passed (naming ``source``): the ranges leave no room.
    """
    last: list[str] = []
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([*seed, attempt])
        drawn = _layout(rng, ranges, robots, name)
        if drawn is None:
            last = ["its tables or rooms did not fit"]
            continue
        data, layout = drawn
        scene = parse_scene(data, source)
        found = _problems(scene, layout)
        if found and all(culprit is not None for culprit, _ in found):
            fewer = _without(data, layout, {culprit for culprit, _ in found}, ranges)
            if fewer is not None:
                data, layout = fewer
                scene = parse_scene(data, source)
                found = _problems(scene, layout)
        last = [message for _, message in found]
        if not last:
            return DrawnScene(scene, layout, data, attempt)
    raise ConfigError(source, "scene", f"no scene {name} in {MAX_ATTEMPTS} draws passed its checks (last: "
                                       f"{'; '.join(last)}); widen the ranges")


def minkowski_sum(a: ConvexPolygon, b: ConvexPolygon) -> ConvexPolygon:
    """The Minkowski sum of two convex polygons (counter-clockwise), by merging their edges in angle order (the
    same polygon as ``ConvexPolygon.minkowski_sum``, without its hull: a scene has dozens of them to draw)."""
    def start_and_edges(v: np.ndarray):
        k = int(np.lexsort((v[:, 0], v[:, 1]))[0])   # lowest, then leftmost vertex
        v = np.roll(v, -k, axis=0)
        return v[0], np.roll(v, -1, axis=0) - v
    pa, ea = start_and_edges(a.vertices)
    pb, eb = start_and_edges(b.vertices)
    edges = np.concatenate([ea, eb])
    angles = np.mod(np.arctan2(edges[:, 1], edges[:, 0]), 2 * math.pi)
    edges = edges[np.argsort(angles, kind="stable")]
    vertices = pa + pb + np.concatenate([np.zeros((1, 2)), np.cumsum(edges[:-1], axis=0)])
    return ConvexPolygon(vertices)


def base_free_raster(scene: SceneConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where a base centre is free, on the cell centres of the scene's raster: ((ny, nx) bool, xs (nx,), ys (ny,))
    [m]. A base at a cell is free when its footprint grown by the margin stays inside the map and off every
    obstacle (the obstacles' Minkowski sums with the grown footprint, as ``SceneGeometry.base_free``)."""
    res = scene.resolution
    lo, hi = scene.lower, scene.upper
    nx, ny = max(int(round((hi[0] - lo[0]) / res)), 1), max(int(round((hi[1] - lo[1]) / res)), 1)
    xs, ys = lo[0] + (np.arange(nx) + 0.5) * res, lo[1] + (np.arange(ny) + 0.5) * res
    clearance = scene.robots.base.clearance_polygon()
    half = 0.5 * (clearance.vertices.max(axis=0) - clearance.vertices.min(axis=0))
    free = np.ones((ny, nx), dtype=bool)
    free &= ((xs >= lo[0] + half[0]) & (xs <= hi[0] - half[0]))[None, :]
    free &= ((ys >= lo[1] + half[1]) & (ys <= hi[1] - half[1]))[:, None]
    for o in scene.obstacles:
        cobs = minkowski_sum(o.polygon, clearance)
        vmin, vmax = cobs.vertices.min(axis=0), cobs.vertices.max(axis=0)
        c0, c1 = np.searchsorted(xs, vmin[0]), np.searchsorted(xs, vmax[0], side="right")
        r0, r1 = np.searchsorted(ys, vmin[1]), np.searchsorted(ys, vmax[1], side="right")
        if c1 <= c0 or r1 <= r0:
            continue
        gx, gy = np.meshgrid(xs[c0:c1], ys[r0:r1])
        inside = cobs.contains(np.stack([gx.ravel(), gy.ravel()], axis=1)).reshape(gx.shape)
        free[r0:r1, c0:c1] &= ~inside
    return free, xs, ys


def wall_distances(scene: SceneConfig, points: np.ndarray) -> np.ndarray:
    """(n,) [m] from points (n, 2) to the nearest wall (what a carried object hits: the tables are lower than its
    underside) or map edge; 0 inside a wall."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    d = np.min(np.concatenate([p - scene.lower, scene.upper - p], axis=1), axis=1)
    for o in scene.obstacles:
        if o.kind != "wall":
            continue
        inside = o.polygon.contains(p)
        d = np.minimum(d, np.where(inside, 0.0, distance_to_boundary(o.polygon.vertices, p)))
    return np.maximum(d, 0.0)


def _two_fit(mask: np.ndarray, xs: np.ndarray, ys: np.ndarray, size: np.ndarray) -> bool:
    """Some two cells of ``mask`` hold two bases of grown footprint ``size`` (2,) [m] side by side (the bases keep
    one yaw, so their boxes are apart when their centres are a box length apart in x or a box width in y)."""
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return False
    return bool(np.ptp(xs[cols]) >= size[0] or np.ptp(ys[rows]) >= size[1])


def _without(data: dict, layout: SceneLayout, names: set[str], ranges: SceneRanges) -> tuple[dict, SceneLayout] | None:
    """The draw without the tables and rooms ``names`` (renumbered), or None when too few would be left."""
    tables = [n for n in layout.start_tables if n not in names]
    rooms = [m for m in data["rooms"] if m["name"] not in names]
    if len(tables) < ranges.tables[0] or len(rooms) < max(1, ranges.rooms[0]) or all(m["occupied"] for m in rooms):
        return None
    obstacles = [dict(o) for o in data["obstacles"] if o["name"] not in names]
    for k, o in enumerate(o for o in obstacles if o["kind"] == "table"):
        o["name"] = f"table_{k + 1}"
    rooms = [dict(m, name=f"room_{k + 1}") for k, m in enumerate(rooms)]
    out = dict(data, obstacles=obstacles, rooms=rooms)
    return out, SceneLayout(layout.wall, layout.start_side, layout.passages,
                            tuple(f"table_{k + 1}" for k in range(len(tables))), tuple(m["name"] for m in rooms))


def scene_problems(scene: SceneConfig, layout: SceneLayout) -> list[str]:
    """What keeps ``scene`` from being used (empty when it passes): see the module docstring for the checks."""
    return [message for _, message in _problems(scene, layout)]


def _problems(scene: SceneConfig, layout: SceneLayout) -> list[tuple[str | None, str]]:
    """(the table or room at fault, or None; what is wrong) of every check ``scene`` fails."""
    free, xs, ys = base_free_raster(scene)
    grow = int(math.ceil(ROUTE_CLEARANCE / scene.resolution - 1e-9))
    disc = np.hypot(*np.mgrid[-grow:grow + 1, -grow:grow + 1]) <= grow + 1e-9
    labels, _ = ndimage.label(ndimage.binary_erosion(free, disc, border_value=0))
    res = scene.resolution
    clearance = scene.robots.base.clearance_polygon().vertices
    size = clearance.max(axis=0) - clearance.min(axis=0)
    reach = scene.robots.arm.reach[1]

    def label_at(p) -> int:
        c = int(np.clip((p[0] - scene.lower[0]) // res, 0, len(xs) - 1))
        r = int(np.clip((p[1] - scene.lower[1]) // res, 0, len(ys) - 1))
        return int(labels[r, c])

    problems: list[tuple[str | None, str]] = []
    x_start = layout.wall[0] if layout.start_side < 0 else layout.wall[1]
    x_goal = layout.wall[1] if layout.start_side < 0 else layout.wall[0]
    step = layout.start_side * (0.5 * size[0] + 2 * res)
    main = 0
    for k, (ya, yb) in enumerate(layout.passages):
        ym = 0.5 * (ya + yb)
        a, b = label_at((x_start + step, ym)), label_at((x_goal - step, ym))
        if a == 0 or a != b:
            problems.append((None, f"passage {k + 1} (y {ya:g}-{yb:g} m): the bases do not pass it"))
        elif main == 0:
            main = a
        elif a != main:
            problems.append((None, f"passage {k + 1}: its approach is cut off from passage 1's"))
    if main == 0:
        return problems or [(None, "no passage the bases pass")]
    reachable = labels == main
    tables = [scene.obstacle(n) for n in layout.start_tables]
    rooms = [scene.room(n) for n in layout.goal_rooms]
    clear = wall_distances(scene, np.array([o.center for o in tables] + [r.center for r in rooms]).reshape(-1, 2))

    for table, clear_m in zip(tables, clear):
        name, c = table.name, np.asarray(table.center)
        if np.sign(c[0] - 0.5 * sum(layout.wall)) != layout.start_side:
            problems.append((name, f"{name} is not on the start side"))
        if clear_m < CLEAR - 1e-9:
            problems.append((name, f"{name}: an object of radius {OBJECT_MAX_RADIUS:g} m at its centre would hit"
                                   " a wall"))
        half = 0.5 * np.asarray(table.size)
        rad = float(np.hypot(*half)) + reach
        cols = (xs >= c[0] - rad) & (xs <= c[0] + rad)
        rows = (ys >= c[1] - rad) & (ys <= c[1] + rad)
        gx, gy = np.meshgrid(xs[cols] - c[0], ys[rows] - c[1])
        cs, sn = math.cos(table.yaw), math.sin(table.yaw)
        qx, qy = np.abs(cs * gx + sn * gy) - half[0], np.abs(-sn * gx + cs * gy) - half[1]
        d = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        near = (d <= reach) & reachable[np.ix_(rows, cols)]
        if not near.any():
            problems.append((name, f"{name}: no base position within the arm's reach ({reach:g} m) of it is"
                                   " reachable"))
        elif not _two_fit(near, xs[cols], ys[rows], size):
            problems.append((name, f"{name}: only one base at a time fits within reach of it"))

    unoccupied = 0
    for room, clear_m in zip(rooms, clear[len(tables):]):
        name, c = room.name, np.asarray(room.center)
        unoccupied += not room.occupied
        if np.sign(c[0] - 0.5 * sum(layout.wall)) != -layout.start_side:
            problems.append((name, f"{name} is not on the goal side"))
        if clear_m < CLEAR - 1e-9:
            problems.append((name, f"{name}: an object of radius {OBJECT_MAX_RADIUS:g} m at its centre would hit"
                                   " a wall"))
        rad = OBJECT_MAX_RADIUS + reach
        cols = np.abs(xs - c[0]) <= rad
        rows = np.abs(ys - c[1]) <= rad
        gx, gy = np.meshgrid(xs[cols] - c[0], ys[rows] - c[1])
        near = (np.hypot(gx, gy) <= rad) & reachable[np.ix_(rows, cols)]
        if not _two_fit(near, xs[cols], ys[rows], size):
            problems.append((name, f"{name}: the bases cannot both reach it"))
    if unoccupied == 0:
        problems.append((None, "every room is occupied"))
    return problems
