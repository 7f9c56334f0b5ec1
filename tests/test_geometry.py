"""Our numpy geometry (runtime/geometry, runtime/scene/goals.py) checked against shapely as an independent reference.

shapely is a test-only dependency: runtime code never imports it. Random inputs come from hypothesis; coordinates
are drawn on dyadic grids or from integer angles/radii so that every case is well conditioned (no two vertices a
few ulps apart) and shapely's exact predicates and our tolerances answer the same question. Cases that sit
within round-off of a boundary are filtered out by distance, never by looking at our own answer.

Round-off cases that once broke the library (hull of near-vertical sides, touching under normalised normals) have
regression tests at the end of their sections.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import LinearRing, LineString, MultiPoint, Point, Polygon, box
from shapely.geometry.polygon import orient

from cograsp.runtime.config.objects import load_object
from cograsp.runtime.config.scenes import load_scene
from cograsp.runtime.geometry.convex import ConvexPolygon, convex_hull
from cograsp.runtime.geometry.polygon import (
    convex_decomposition,
    distance_to_boundary,
    first_self_intersection,
    points_in_polygon,
    signed_area,
)
from cograsp.runtime.geometry.raster import rasterize
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.scene.goals import nearest_room_across

CONFIGS = Path(__file__).resolve().parents[1] / "configs"

FAST = settings(max_examples=150, deadline=None)
SLOW = settings(max_examples=60, deadline=None)

FAR = 1e-6  # [m] random points closer than this to a boundary are skipped (boundary answers are undefined)


def _object_polygon(name: str) -> np.ndarray:
    return np.asarray(load_object(CONFIGS / "objects" / f"{name}.yaml").polygon, dtype=float)


NONCONVEX_OBJECTS = ("t_panel", "lab_l_panel", "asymmetric_panel")
ALL_OBJECTS = tuple(p.stem for p in sorted((CONFIGS / "objects").glob("*.yaml")))


# ---------------------------------------------------------------------------------------------------------------
# strategies


def _dyadic(lo: float, hi: float, denom: int = 16):
    """Floats k / denom in [lo, hi]: exact in binary, so sums and cross products of small ones are exact."""
    return st.integers(int(lo * denom), int(hi * denom)).map(lambda k: k / denom)


@st.composite
def star_polygons(draw, min_n: int = 3, max_n: int = 12) -> np.ndarray:
    """Simple counter-clockwise polygons: vertices at distinct half-degree angles round a point, radii 0.25-1.25."""
    n = draw(st.integers(min_n, max_n))
    ks = sorted(draw(st.lists(st.integers(0, 719), min_size=n, max_size=n, unique=True)))
    radii = draw(st.lists(st.integers(4, 20), min_size=n, max_size=n))
    cx, cy = draw(_dyadic(-3, 3)), draw(_dyadic(-3, 3))
    ang = np.array(ks) * math.pi / 360.0
    r = np.array(radii) / 16.0
    v = np.stack([cx + r * np.cos(ang), cy + r * np.sin(ang)], axis=1)
    ring = LinearRing(v)
    assume(ring.is_simple and Polygon(v).area > 1e-3)
    # sorted angles around a point outside the polygon (a gap over 180 degrees) run clockwise
    return v if ring.is_ccw else v[::-1].copy()


@st.composite
def integer_star_polygons(draw, min_n: int = 4, max_n: int = 12) -> np.ndarray:
    """Simple counter-clockwise polygons with small integer vertices: many collinear triples and reflex corners."""
    n = draw(st.integers(min_n, max_n))
    ks = sorted(draw(st.lists(st.integers(0, 359), min_size=n, max_size=n, unique=True)))
    radii = draw(st.lists(st.integers(1, 6), min_size=n, max_size=n))
    ang = np.array(ks) * math.pi / 180.0
    v = np.round(np.stack([np.array(radii) * np.cos(ang), np.array(radii) * np.sin(ang)], axis=1))
    v = v + 0.0  # no negative zeros
    assume(len(np.unique(v, axis=0)) == len(v))
    assume(LinearRing(v).is_simple and Polygon(v).area > 0)
    if not LinearRing(v).is_ccw:
        v = v[::-1].copy()
    return v


@st.composite
def rectilinear_polygons(draw) -> np.ndarray:
    """Unions of unit cells of a 5 x 5 grid that form one polygon without holes (T, L, U, stairs ...)."""
    cells = draw(st.sets(st.tuples(st.integers(0, 4), st.integers(0, 4)), min_size=2, max_size=12))
    union = shapely.union_all([box(i, j, i + 1, j + 1) for i, j in cells])  # may keep collinear vertices
    assume(isinstance(union, Polygon) and len(union.interiors) == 0)
    v = np.array(orient(union, 1.0).exterior.coords)[:-1]
    assume(len(v) >= 5)  # not a plain rectangle
    return v


@st.composite
def random_vertex_lists(draw) -> np.ndarray:
    """Arbitrary closed vertex lists on a 5 x 5 integer grid (mostly not simple), all vertices distinct."""
    pts = draw(st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), min_size=3, max_size=8, unique=True))
    v = np.array(pts, dtype=float)
    assume(Polygon(v).area > 0)
    return v


@st.composite
def convex_polygons(draw, spread: float = 2.0) -> np.ndarray:
    """Counter-clockwise convex polygons: shapely's hull of 3-9 dyadic points (independent of our hull)."""
    pts = draw(st.lists(st.tuples(_dyadic(-spread, spread), _dyadic(-spread, spread)), min_size=3, max_size=9))
    hull = MultiPoint(pts).convex_hull
    assume(isinstance(hull, Polygon) and hull.area > 1e-2)
    return np.array(orient(hull, 1.0).exterior.coords)[:-1]


def _points(n_max: int = 40, lo: float = -3.0, hi: float = 3.0):
    return st.lists(st.tuples(st.floats(lo, hi), st.floats(lo, hi)), min_size=1, max_size=n_max).map(
        lambda p: np.array(p, dtype=float)
    )


def _robust_intersects(a, b) -> bool | None:
    """shapely's answer to ``a intersects b``, or None when growing/shrinking ``b`` by FAR changes it."""
    answer = a.intersects(b)
    if a.intersects(b.buffer(FAR)) != answer or a.intersects(b.buffer(-FAR)) != answer:
        return None
    return answer


# ---------------------------------------------------------------------------------------------------------------
# signed_area


@FAST
@given(star_polygons())
def test_signed_area_matches_shapely(v):
    """Shoelace area equals shapely's area for counter-clockwise vertices and its negative for clockwise ones."""
    area = Polygon(v).area
    assert signed_area(v) == pytest.approx(area, rel=1e-12, abs=1e-14)
    assert signed_area(v[::-1]) == pytest.approx(-area, rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_signed_area_of_config_objects(name):
    """Every object outline in configs/objects is counter-clockwise with shapely's area."""
    v = _object_polygon(name)
    assert signed_area(v) == pytest.approx(Polygon(v).area, rel=1e-12)
    assert signed_area(v) > 0


def test_signed_area_hand_values():
    """Areas worked out by hand from the configs: T 0.51, L 0.30, asymmetric panel 0.7875 m^2."""
    assert signed_area(_object_polygon("t_panel")) == pytest.approx(0.51, abs=1e-12)
    assert signed_area(_object_polygon("lab_l_panel")) == pytest.approx(0.30, abs=1e-12)
    # panel, in horizontal strips: 1.15 x 0.25 + 1.45 x 0.20 + (0.40 + 0.55) x 0.20 + 0.40 x 0.05 = 0.7875 m^2
    assert signed_area(_object_polygon("asymmetric_panel")) == pytest.approx(0.7875, abs=1e-12)


# ---------------------------------------------------------------------------------------------------------------
# first_self_intersection


@settings(max_examples=400, deadline=None)
@given(random_vertex_lists())
def test_first_self_intersection_matches_shapely_simplicity(v):
    """None exactly when shapely calls the ring simple (integer vertices: both decide exactly)."""
    simple = LinearRing(v).is_simple
    found = first_self_intersection(v)
    assert (found is None) == simple, (v.tolist(), found)
    if found is None:
        assert Polygon(v).is_valid
    else:
        i, j = found
        assert 0 <= i <= j < len(v)


@FAST
@given(st.one_of(star_polygons(), integer_star_polygons(), rectilinear_polygons()))
def test_first_self_intersection_none_for_simple(v):
    """Simple polygons (star-shaped, integer, rectilinear with collinear vertices) report no intersection."""
    assert Polygon(v).is_valid
    assert first_self_intersection(v) is None


@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_first_self_intersection_config_objects(name):
    """Every config object outline (T, L, panel, ...) is simple, for us and for shapely."""
    v = _object_polygon(name)
    assert Polygon(v).is_valid
    assert first_self_intersection(v) is None


@pytest.mark.parametrize(
    "v, what",
    [
        ([[0, 0], [1, 1], [1, 0], [0, 1]], "bow-tie: edges 0 and 2 cross"),
        ([[0, 0], [4, 0], [4, 3], [2, 0], [0, 3]], "vertex (2, 0) touches edge 0"),
        ([[0, 0], [2, 0], [1, 1], [2, 2], [0, 2], [1, 1]], "vertex (1, 1) visited twice"),
        ([[0, 0], [3, 0], [3, 3], [0, 3], [0, 1], [2, 1], [2, 2], [0, 2], [0, 1.5]], "edge along another edge"),
        ([[0, 0], [2, 0], [2, 2], [1, 2], [1, 3], [1, 1], [0, 1]], "spike folding back onto its edge"),
    ],
)
def test_first_self_intersection_detects(v, what):
    """Crossing, self-touching and degenerate outlines are reported, and shapely agrees they are not valid."""
    v = np.array(v, dtype=float)
    assert not Polygon(v).is_valid, what
    assert first_self_intersection(v) is not None, what


def test_first_self_intersection_zero_length_edge():
    """A repeated consecutive vertex (a zero-length edge) makes the outline not simple for us; shapely just drops
    the repeat, so this case has no shapely reference."""
    assert first_self_intersection(np.array([[0, 0], [1, 0], [1, 0], [0, 1]], dtype=float)) is not None
    assert first_self_intersection(np.array([[0, 0], [1, 0], [0, 1], [0, 1]], dtype=float)) is not None


# ---------------------------------------------------------------------------------------------------------------
# points_in_polygon, distance_to_boundary


@FAST
@given(st.one_of(star_polygons(), rectilinear_polygons()), _points(lo=-4, hi=6))
def test_points_in_polygon_matches_shapely(v, pts):
    """Even-odd inside test equals shapely's contains for points at least 1e-6 from the boundary."""
    poly = Polygon(v)
    far = shapely.distance(poly.exterior, shapely.points(pts)) > FAR
    assume(far.any())
    ours = points_in_polygon(v, pts)
    ref = shapely.contains(poly, shapely.points(pts))
    np.testing.assert_array_equal(ours[far], ref[far])


@pytest.mark.parametrize("name", NONCONVEX_OBJECTS)
def test_points_in_polygon_config_objects(name):
    """A 7 mm grid over the T, L and panel outlines (plus margin) classifies like shapely."""
    v = _object_polygon(name)
    lo, hi = v.min(axis=0) - 0.1, v.max(axis=0) + 0.1
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], 0.007), np.arange(lo[1], hi[1], 0.007))
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    poly = Polygon(v)
    far = shapely.distance(poly.exterior, shapely.points(pts)) > FAR
    ours = points_in_polygon(v, pts)
    ref = shapely.contains(poly, shapely.points(pts))
    assert ref[far].any() and (~ref[far]).any()
    np.testing.assert_array_equal(ours[far], ref[far])


@FAST
@given(st.one_of(star_polygons(), rectilinear_polygons()), _points(lo=-4, hi=6))
def test_distance_to_boundary_matches_shapely(v, pts):
    """Distance to the nearest edge equals shapely's ``exterior.distance`` inside and outside."""
    ref = shapely.distance(Polygon(v).exterior, shapely.points(pts))
    np.testing.assert_allclose(distance_to_boundary(v, pts), ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", NONCONVEX_OBJECTS)
def test_distance_to_boundary_near_edge_ends(name):
    """Points 1-5 mm off each edge of the T, L and panel, near both ends and the middle, measure like shapely
    (catches a clamp of the edge parameter that leaves out the ends of edges)."""
    v = _object_polygon(name)
    a, b = v, np.roll(v, -1, axis=0)
    normal = np.stack([(b - a)[:, 1], -(b - a)[:, 0]], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    pts = [a + f * (b - a) + side * off * normal
           for f in (0.002, 0.01, 0.5, 0.99, 0.998) for off in (0.001, 0.005) for side in (1.0, -1.0)]
    pts = np.concatenate(pts)
    ref = shapely.distance(Polygon(v).exterior, shapely.points(pts))
    np.testing.assert_allclose(distance_to_boundary(v, pts), ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ALL_OBJECTS)
def test_distance_to_boundary_grasp_points(name):
    """The config grasp points lie on (within 5 cm of) their outline, as shapely measures it."""
    obj = load_object(CONFIGS / "objects" / f"{name}.yaml")
    ref = shapely.distance(Polygon(obj.polygon).exterior, shapely.points(obj.grasp_points))
    ours = distance_to_boundary(obj.polygon, obj.grasp_points)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12)
    assert np.all(ours <= 0.05 + 1e-9)


# ---------------------------------------------------------------------------------------------------------------
# convex_decomposition


def _check_decomposition(v: np.ndarray) -> list[ConvexPolygon]:
    """Every piece convex and CCW, areas summing to the polygon's, union = polygon, pairwise overlaps empty."""
    target = Polygon(v)
    pieces = convex_decomposition(v)
    assert pieces
    shapes = []
    for p in pieces:
        s = Polygon(p.vertices)
        assert s.is_valid and LinearRing(p.vertices).is_ccw, p.vertices.tolist()
        # convex: the piece is its own convex hull
        assert s.convex_hull.area == pytest.approx(s.area, rel=1e-12, abs=1e-15), p.vertices.tolist()
        assert s.area > 0
        shapes.append(s)
    assert sum(s.area for s in shapes) == pytest.approx(target.area, rel=1e-12, abs=1e-12)
    assert shapely.union_all(shapes).symmetric_difference(target).area < 1e-9
    for i in range(len(shapes)):
        for j in range(i):
            assert shapes[i].intersection(shapes[j]).area < 1e-9, (i, j)
    return pieces


@SLOW
@given(st.one_of(star_polygons(), integer_star_polygons(), rectilinear_polygons()))
def test_convex_decomposition_properties(v):
    """Convex pieces whose union is the polygon (shapely), on random star, integer and rectilinear polygons."""
    _check_decomposition(v)


@pytest.mark.parametrize("name, max_pieces", [("t_panel", 2), ("lab_l_panel", 2), ("asymmetric_panel", 4)])
def test_convex_decomposition_config_objects(name, max_pieces):
    """The T, L and asymmetric panel split into a few convex pieces covering exactly the outline."""
    pieces = _check_decomposition(_object_polygon(name))
    assert 2 <= len(pieces) <= max_pieces


@pytest.mark.parametrize("name", ["bar", "rectangle", "triangle", "lab_bar"])
def test_convex_decomposition_keeps_convex_objects_whole(name):
    """A convex outline comes back as the one piece with its own vertices."""
    v = _object_polygon(name)
    pieces = convex_decomposition(v)
    assert len(pieces) == 1
    np.testing.assert_array_equal(pieces[0].vertices, v)


# ---------------------------------------------------------------------------------------------------------------
# ConvexPolygon: contains, intersects (SAT), intersects_segments, minkowski_sum; convex_hull


@FAST
@given(convex_polygons(), _points())
def test_convex_contains_matches_shapely(v, pts):
    """Half-plane containment equals shapely's covers away from the boundary."""
    poly = Polygon(v)
    far = shapely.distance(poly.exterior, shapely.points(pts)) > FAR
    ours = ConvexPolygon(v).contains(pts)
    ref = shapely.covers(poly, shapely.points(pts))
    np.testing.assert_array_equal(ours[far], ref[far])


@FAST
@given(convex_polygons(), convex_polygons(), _dyadic(-4, 4), _dyadic(-4, 4), st.integers(0, 359))
def test_convex_intersects_matches_shapely(va, vb, dx, dy, deg):
    """SAT intersection test equals shapely's intersects for polygon pairs not within 1e-6 of touching."""
    b_shape = affinity.translate(affinity.rotate(Polygon(vb), deg, origin=(0, 0)), dx, dy)
    ref = _robust_intersects(Polygon(va), b_shape)
    assume(ref is not None)
    vb_moved = np.array(orient(b_shape, 1.0).exterior.coords)[:-1]
    a, b = ConvexPolygon(va), ConvexPolygon(vb_moved)
    assert a.intersects(b) == ref
    assert b.intersects(a) == ref


@pytest.mark.filterwarnings("ignore:overflow encountered in divide:RuntimeWarning")  # near-zero-length segments:
# intersects_segments divides by ~1e-300 and the inf it gets is masked out (np.errstate there ignores only
# divide/invalid)
@FAST
@given(convex_polygons(), _points(20), _points(20))
def test_convex_intersects_segments_matches_shapely(v, p0, p1):
    """Segment-vs-polygon clipping equals shapely's intersects for segments not within 1e-6 of touching."""
    n = min(len(p0), len(p1))
    p0, p1 = p0[:n], p1[:n]
    poly = Polygon(v)
    ours = ConvexPolygon(v).intersects_segments(p0, p1)
    for k in range(n):
        seg = LineString([p0[k], p1[k]]) if np.any(p0[k] != p1[k]) else Point(p0[k])
        ref = _robust_intersects(seg, poly)
        if ref is not None:
            assert bool(ours[k]) == ref, (p0[k].tolist(), p1[k].tolist())


def test_convex_intersects_segments_fixed():
    """Hand cases on the unit square: through, inside, outside, on an edge's line beyond it, zero length, diagonals."""
    sq = ConvexPolygon.box((0.5, 0.5), (1.0, 1.0))
    p0 = np.array([[-1, 0.5], [0.2, 0.2], [-1, -1], [2, 0.0], [0.5, 0.5], [2, 2], [-1, 3.5], [-1, 2.5]])
    p1 = np.array([[2, 0.5], [0.8, 0.8], [-1, 3], [3, 0.0], [0.5, 0.5], [2, 2], [3.5, -1], [2.5, -1]])
    expected = [True, True, False, False, True, False, False, True]
    assert sq.intersects_segments(p0, p1).tolist() == expected


@st.composite
def _boxes(draw):
    """A centred box (base footprint-like): dyadic sides, yaw in whole degrees avoiding odd multiples of 90.

    Yaws of exactly 90, 180 and 270 degrees put vertices a few ulps apart, which trips the convex_hull bug pinned by
    ``test_convex_hull_roundoff_neighbours`` below; this test is about the Minkowski sum in general position.
    """
    size = (draw(_dyadic(0.125, 1.5)), draw(_dyadic(0.125, 1.5)))
    deg = draw(st.integers(0, 359).filter(lambda d: d % 90 != 0 or d == 0))
    return size, math.radians(deg)


@SLOW
@given(convex_polygons(), _boxes(), _points(40, -5, 5))
def test_minkowski_sum_brute_force(v, box_spec, pts):
    """p is in ``obstacle (+) box`` iff the box translated to p intersects the obstacle (shapely), off the boundary."""
    size, yaw = box_spec
    obstacle = ConvexPolygon(v)
    footprint = ConvexPolygon.box((0.0, 0.0), size, yaw)
    grown = obstacle.minkowski_sum(footprint)
    fp_shape = affinity.rotate(box(-size[0] / 2, -size[1] / 2, size[0] / 2, size[1] / 2), yaw, origin=(0, 0),
                               use_radians=True)
    ob_shape = Polygon(v)
    ours = grown.contains(pts)
    for k, p in enumerate(pts):
        ref = _robust_intersects(affinity.translate(fp_shape, p[0], p[1]), ob_shape)
        if ref is not None:
            assert bool(ours[k]) == ref, p.tolist()
    # and the sum's area is shapely's hull of the vertex sums
    sums = (v[:, None, :] + footprint.vertices[None, :, :]).reshape(-1, 2)
    assert grown.area == pytest.approx(MultiPoint(sums).convex_hull.area, rel=1e-12)


@SLOW
@given(convex_polygons(), convex_polygons(1.0), _points(40, -5, 5))
def test_minkowski_sum_general_other(va, vb, pts):
    """For a non-symmetric ``other`` B: p is in A (+) B iff A meets p - B (B reflected and moved to p), shapely."""
    grown = ConvexPolygon(va).minkowski_sum(ConvexPolygon(vb))
    a_shape = Polygon(va)
    reflected = affinity.scale(Polygon(vb), -1.0, -1.0, origin=(0, 0))
    ours = grown.contains(pts)
    for k, p in enumerate(pts):
        ref = _robust_intersects(affinity.translate(reflected, p[0], p[1]), a_shape)
        if ref is not None:
            assert bool(ours[k]) == ref, p.tolist()


@FAST
@given(st.one_of(
    st.lists(st.tuples(_dyadic(-2, 2), _dyadic(-2, 2)), min_size=3, max_size=25),
    st.lists(st.tuples(st.integers(-3, 3), st.integers(-3, 3)), min_size=3, max_size=25),  # many collinear
))
def test_convex_hull_matches_shapely(pts):
    """Counter-clockwise hull with collinear points dropped: shapely's hull, vertex for vertex."""
    pts = np.array(pts, dtype=float)
    ref = MultiPoint(pts).convex_hull
    assume(isinstance(ref, Polygon) and ref.area > 0)
    hull = convex_hull(pts)
    assert LinearRing(hull).is_ccw
    assert Polygon(hull).symmetric_difference(ref).area < 1e-12
    ref_vertices = {tuple(p) for p in np.array(ref.exterior.coords)[:-1]}
    assert {tuple(p) for p in hull} == ref_vertices
    assert len(hull) == len(ref_vertices)


def test_convex_hull_roundoff_neighbours():
    """Points whose x differs by 4e-16 (as rotated vertices do) keep their whole hull: area 2, not 1.75."""
    pts = np.array([[0.0, 1.0], [0.0, 2.0], [4e-16, 0.0], [4e-16, 0.5], [1.0, 0.0], [1.0, 2.0]])
    assert Polygon(convex_hull(pts)).area == pytest.approx(MultiPoint(pts).convex_hull.area, abs=1e-9)


def test_minkowski_sum_rectangle_at_minus_half_pi():
    """The training rectangle at yaw -pi/2 grown by the base clearance box is a 1.346 x 1.577 m rectangle."""
    rect = _object_polygon("rectangle")  # 1.0 x 0.6 m
    piece = ConvexPolygon(Pose2(1.6, 3.2, -math.pi / 2).apply(rect))
    clearance = ConvexPolygon.box((0.0, 0.0), (0.746, 0.577))
    grown = piece.minkowski_sum(clearance)
    assert grown.area == pytest.approx((0.6 + 0.746) * (1.0 + 0.577), abs=1e-9)


def _integer_convex_polygons(count: int = 100, seed: int = 7) -> list[np.ndarray]:
    """Fixed sample of CCW convex polygons with small integer vertices (exact input, so touching is exact)."""
    rng = np.random.default_rng(seed)
    polys: list[np.ndarray] = []
    while len(polys) < count:
        hull = MultiPoint(rng.integers(-4, 5, (7, 2)).astype(float)).convex_hull
        if isinstance(hull, Polygon) and hull.area > 0:
            polys.append(np.array(orient(hull, 1.0).exterior.coords)[:-1])
    return polys


# Regression for a round-off bug: ConvexPolygon normalises its edge normals, so a point exactly on the boundary
# could come out ~1e-16 "outside" (e.g. ConvexPolygon([[0, 0], [3, 1], [1, 3]]).contains(its vertices) was
# [True, True, False]). Which cases fail depends on the batch shape, hence a batch of cases.


def test_convex_contains_own_vertices():
    """'inside or on the boundary': every polygon contains each of its own vertices."""
    misses = [v.tolist() for v in _integer_convex_polygons() if not ConvexPolygon(v).contains(v).all()]
    assert not misses, f"{len(misses)} polygons miss a vertex, e.g. {misses[0]}"


def test_convex_intersects_sharing_a_vertex():
    """A convex polygon and its point reflection through one of its vertices touch at that vertex: they
    intersect (closed sets), as shapely says."""
    misses = []
    for v in _integer_convex_polygons():
        other = 2.0 * v[0] - v  # point reflection keeps the orientation
        assert Polygon(v).intersects(Polygon(other))
        if not ConvexPolygon(v).intersects(ConvexPolygon(other)):
            misses.append(v.tolist())
    assert not misses, f"{len(misses)} touching pairs reported apart, e.g. {misses[0]}"


def test_convex_intersects_segment_from_vertex():
    """Segments from each vertex outwards (away from the centroid) touch the polygon at their start."""
    misses = []
    for v in _integer_convex_polygons():
        hits = ConvexPolygon(v).intersects_segments(v, v + (v - v.mean(axis=0)))
        if not hits.all():
            misses.append(v.tolist())
    assert not misses, f"{len(misses)} polygons miss a segment from a vertex, e.g. {misses[0]}"


# ---------------------------------------------------------------------------------------------------------------
# Pose2


_coord = st.floats(-20, 20, allow_nan=False)
_yaw = st.floats(-20, 20, allow_nan=False)


@FAST
@given(_coord, _coord, _yaw, _points(10, -5, 5))
def test_pose_apply_inverse_round_trip(x, y, yaw, pts):
    """inverse_apply(apply(p)) = p and apply equals the homogeneous matrix product, for (n, 2) and (2,) input."""
    T = Pose2(x, y, yaw)
    world = T.apply(pts)
    np.testing.assert_allclose(T.inverse_apply(world), pts, atol=1e-11)
    M = T.matrix()
    homog = np.concatenate([pts, np.ones((len(pts), 1))], axis=1)
    np.testing.assert_allclose(world, (homog @ M.T)[:, :2], atol=1e-11)
    np.testing.assert_allclose(T.inverse_apply(pts), (homog @ np.linalg.inv(M).T)[:, :2], atol=1e-10)
    one = T.apply(pts[0])
    assert one.shape == (2,)
    np.testing.assert_allclose(one, world[0], atol=1e-12)
    # distances are preserved (rigid motion)
    if len(pts) > 1:
        np.testing.assert_allclose(np.linalg.norm(world[1:] - world[0], axis=1),
                                   np.linalg.norm(pts[1:] - pts[0], axis=1), atol=1e-11)


@FAST
@given(_coord, _coord, _yaw, _coord, _coord, _yaw)
def test_pose_compose_is_matrix_product(x1, y1, a1, x2, y2, a2):
    """compose(A, B).matrix() = A.matrix() @ B.matrix(), with the yaw wrapped into [-pi, pi)."""
    A, B = Pose2(x1, y1, a1), Pose2(x2, y2, a2)
    C = A.compose(B)
    np.testing.assert_allclose(C.matrix(), A.matrix() @ B.matrix(), atol=1e-11)
    assert -math.pi <= C.yaw < math.pi
    assert math.isclose(math.cos(C.yaw), math.cos(a1 + a2), abs_tol=1e-9)
    assert math.isclose(math.sin(C.yaw), math.sin(a1 + a2), abs_tol=1e-9)


def test_pose_fixed_values():
    """A quarter turn about (1, 2) maps (1, 0) to (1, 3); composing it with itself is a half turn."""
    T = Pose2(1.0, 2.0, math.pi / 2)
    np.testing.assert_allclose(T.apply(np.array([1.0, 0.0])), [1.0, 3.0], atol=1e-15)
    np.testing.assert_allclose(T.inverse_apply(np.array([1.0, 3.0])), [1.0, 0.0], atol=1e-15)
    TT = T.compose(T)
    np.testing.assert_allclose([TT.x, TT.y], [-1.0, 3.0], atol=1e-15)
    assert abs(abs(TT.yaw) - math.pi) < 1e-15


# ---------------------------------------------------------------------------------------------------------------
# rasterize


@st.composite
def _raster_inputs(draw):
    n = draw(st.integers(0, 5))
    polys = []
    for _ in range(n):
        c = (draw(_dyadic(-1, 5)), draw(_dyadic(-1, 4)))
        s = (draw(_dyadic(0.0625, 2.5)), draw(_dyadic(0.0625, 2.5)))
        deg = draw(st.one_of(st.just(0), st.integers(0, 179)))  # axis-aligned boxes often
        polys.append(ConvexPolygon.box(c, s, math.radians(deg)))
    lower = np.array([draw(_dyadic(-1, 0.5)), draw(_dyadic(-1, 0.5))])
    upper = lower + np.array([draw(_dyadic(1, 6)), draw(_dyadic(1, 5))])
    res = draw(st.sampled_from([0.05, 0.1, 0.125, 0.25, 0.3]))
    return polys, lower, upper, res


@SLOW
@given(_raster_inputs())
def test_rasterize_matches_shapely(inputs):
    """A cell is occupied iff its centre lies inside one of the polygons (shapely covers), off the boundaries."""
    polys, lower, upper, res = inputs
    r = rasterize(polys, lower, upper, res)
    ny, nx = r.shape
    assert (nx, ny) == (math.ceil((upper[0] - lower[0]) / res - 1e-9), math.ceil((upper[1] - lower[1]) / res - 1e-9))
    assert r.occupied.dtype == bool
    # independent cell centres: row i is y, column j is x, from the lower-left corner
    xs = lower[0] + (np.arange(nx) + 0.5) * res
    ys = lower[1] + (np.arange(ny) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    centres = shapely.points(np.stack([gx.ravel(), gy.ravel()], axis=1))
    if polys:
        union = shapely.union_all([Polygon(p.vertices) for p in polys])
        ref = shapely.covers(union, centres)
        far = shapely.distance(union.boundary, centres) > 1e-9
    else:
        ref = np.zeros(nx * ny, dtype=bool)
        far = np.ones(nx * ny, dtype=bool)
    np.testing.assert_array_equal(r.occupied.ravel()[far], ref[far])
    x0, x1, y0, y1 = r.extent
    assert (x0, y0) == (lower[0], lower[1]) and x1 >= upper[0] - 1e-9 and y1 >= upper[1] - 1e-9


def test_rasterize_edges_close_to_cell_centres():
    """Box edges 5 mm outside a row/column of cell centres still mark that row/column (closed, no culling slack)."""
    r = rasterize([ConvexPolygon.box((1.5, 1.0), (0.91, 0.91))], np.array([0.0, 0.0]), np.array([3.0, 2.0]), 0.1)
    expected = np.zeros((20, 30), dtype=bool)
    expected[5:15, 10:20] = True  # centres 1.05 .. 1.95 in x, 0.55 .. 1.45 in y
    np.testing.assert_array_equal(r.occupied, expected)


def test_rasterize_orientation():
    """Row 0 is the lowest y, column 0 the lowest x: a box in the lower-right corner fills the last columns of the
    first rows."""
    r = rasterize([ConvexPolygon.box((3.5, 0.5), (1.0, 1.0))], np.array([0.0, 0.0]), np.array([4.0, 2.0]), 0.5)
    assert r.shape == (4, 8)
    expected = np.zeros((4, 8), dtype=bool)
    expected[0:2, 6:8] = True
    np.testing.assert_array_equal(r.occupied, expected)


# ---------------------------------------------------------------------------------------------------------------
# goals


@pytest.mark.parametrize("scene_name", ["training_a", "training_b", "training_c", "generalisation"])
def test_nearest_room_across_divider(scene_name):
    """Every table (west of the divider) goes to a room east of the divider wall, the nearest such unoccupied room
    by straight-line distance (training_b: room_2 is occupied and never chosen)."""
    scene = load_scene(CONFIGS / "scenes" / f"{scene_name}.yaml")
    divider = scene.obstacle("divider_south")
    east_face = divider.center[0] + 0.5 * divider.size[0]
    east_rooms = [r for r in scene.rooms if r.center[0] > east_face and not r.occupied]
    assert east_rooms
    for table in scene.tables:
        assert table.center[0] < divider.center[0]
        room = nearest_room_across(scene, np.array(table.center))
        assert room is not None, table.name
        assert room.center[0] > east_face, (table.name, room.name)
        nearest = min(east_rooms, key=lambda r: math.dist(r.center, table.center))
        assert room.name == nearest.name, (table.name, room.name)


def test_nearest_room_across_lab():
    """In the lab, the object on table_1 goes to room_a (across the passage, nearest)."""
    scene = load_scene(CONFIGS / "scenes" / "lab.yaml")
    room = nearest_room_across(scene, np.array(scene.obstacle("table_1").center))
    assert room is not None and room.name == "room_a"
