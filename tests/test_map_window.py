"""The ranker's map window: maps of any size and aspect are ranked through a canvas-sized crop at full resolution."""

from __future__ import annotations

import dataclasses
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from cograsp.runtime.errors import ModelError
from cograsp.runtime.geometry.raster import OccupancyRaster
from cograsp.runtime.ranking.features import (
    CANVAS_RESOLUTION,
    CANVAS_SHAPE,
    WINDOW_MARGIN,
    build_inputs,
    map_canvas,
    map_window,
    raw_candidate_features,
    raw_vertex_features,
    sample_canvas,
)
from cograsp.runtime.ranking.onnx_ranker import OnnxGraspRanker
from cograsp.runtime.ranking.sample import sample_from_situation

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models/ce_planner.onnx"


@cache
def big_situation(width: float, depth: float):
    """A procedural situation on a ``width`` x ``depth`` [m] map (walls, a passage, tables and rooms)."""
    from cograsp.runtime.procedural.family import parse_family

    family = parse_family({"name": "big", "family": "procedural", "seed": 3, "scenes": 1, "objects_per_scene": 1,
                           "tables": 1, "yaws": 1, "goal": "nearest_room_across",
                           "scene": {"width": [width, width], "depth": [depth, depth]}})
    situation = family.situation(0)
    return situation, sample_from_situation(situation)


def test_a_map_that_fits_keeps_the_canvas_at_its_corner_and_the_features_from_it():
    from cograsp.runtime.scene.tasks import load_task

    s = sample_from_situation(load_task(ROOT / "configs/tasks/default.yaml").situation)
    w = map_window(s)
    assert np.array_equal(w.origin, s.raster.origin)
    assert np.array_equal(sample_canvas(s, w), map_canvas(s.raster))
    o = np.asarray(s.raster.origin)
    v = s.p_world_vertices - o
    np.testing.assert_allclose(raw_vertex_features(s)[:, :2], v)
    np.testing.assert_allclose(raw_vertex_features(s)[0, 4:], s.p_world_goal - o - v.mean(0))
    np.testing.assert_allclose(raw_candidate_features(s)[:, :4], s.configs - np.tile(o, 2))


@pytest.mark.parametrize("size", [(10.0, 7.0), (20.0, 15.0)])
def test_larger_maps_are_cropped_around_the_object_its_candidates_and_the_goal(size):
    situation, s = big_situation(*size)
    assert s.raster.shape[1] * s.raster.resolution == pytest.approx(size[0])
    assert s.raster.shape[0] * s.raster.resolution == pytest.approx(size[1])
    w = map_window(s)
    G = s.configs
    keep = np.concatenate([s.p_world_vertices, G[:, :2], G[:, 2:]])
    lo, hi = w.origin, w.origin + np.asarray(w.size)
    # the whole span of the object and its candidates, with the margin less at most half a canvas cell
    slack = WINDOW_MARGIN - CANVAS_RESOLUTION / 2 - 1e-9
    map_lo = np.asarray(s.raster.origin)
    map_hi = map_lo + np.array(s.raster.shape[::-1]) * s.raster.resolution
    assert np.all((keep.min(0) - lo >= slack) | np.isclose(lo, map_lo))
    assert np.all((hi - keep.max(0) >= slack) | np.isclose(hi, map_hi))
    longer = map_hi - map_lo > np.asarray(w.size)
    assert np.all(np.where(longer, (lo >= map_lo - 1e-9) & (hi <= map_hi + 1e-9), lo == map_lo))
    # on the canvas grid from the map's corner: each canvas cell is the mean of 2 x 2 raster cells of the crop (the
    # canvas beyond the map occupied)
    cells = (w.origin - map_lo) / CANVAS_RESOLUTION
    np.testing.assert_allclose(cells, np.round(cells), atol=1e-9)
    r0, c0 = (np.round((w.origin - map_lo) / s.raster.resolution)).astype(int)[::-1]
    padded = np.pad(s.raster.occupied, ((0, 2 * CANVAS_SHAPE[0]), (0, 2 * CANVAS_SHAPE[1])), constant_values=True)
    crop = padded[r0:r0 + 2 * CANVAS_SHAPE[0], c0:c0 + 2 * CANVAS_SHAPE[1]].astype(float)
    reference = crop.reshape(CANVAS_SHAPE[0], 2, CANVAS_SHAPE[1], 2).mean(axis=(1, 3))
    np.testing.assert_array_equal(sample_canvas(s, w), reference)
    # the shipped ranker ranks it
    ranked = OnnxGraspRanker(MODEL).rank(situation, 5)
    assert len(ranked.pairs) == 5 and np.all(np.isfinite(ranked.probabilities))


def test_the_inputs_do_not_change_when_the_whole_scene_moves_by_whole_canvas_cells():
    _, s = big_situation(20.0, 15.0)
    shift = np.array([3.0, -1.7])
    moved = dataclasses.replace(
        s, raster=OccupancyRaster(s.raster.occupied, np.asarray(s.raster.origin) + shift, s.raster.resolution),
        p_world_vertices=s.p_world_vertices + shift, configs=s.configs + np.tile(shift, 2),
        p_world_goal=s.p_world_goal + shift)
    np.testing.assert_allclose(map_window(moved).origin, map_window(s).origin + shift)
    from cograsp.runtime.ranking.features import Normalisation

    a, b = build_inputs(s, Normalisation.identity()), build_inputs(moved, Normalisation.identity())
    np.testing.assert_array_equal(a.map, b.map)
    np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-5)
    np.testing.assert_allclose(a.candidates, b.candidates, atol=1e-5)


def test_a_goal_beyond_the_window_is_drawn_in_to_its_edge_in_the_same_direction():
    _, s = big_situation(20.0, 15.0)
    c = s.p_world_vertices.mean(0)
    far = dataclasses.replace(s, p_world_goal=c + np.array([30.0, 4.0]))  # beyond the map: the window can't reach
    w = map_window(far)
    g = w.pull_in(c, far.p_world_goal)
    assert w.contains(g) and np.isclose(g[0], w.origin[0] + w.size[0])
    d = g - c
    assert d[0] > 0 and d[1] / d[0] == pytest.approx(4.0 / 30.0)
    f = raw_vertex_features(far, w)
    np.testing.assert_allclose(f[0, 4:], g - c)
    assert np.array_equal(w.pull_in(c, c + 0.5), c + 0.5)  # a goal inside stays where it is


def test_candidates_wider_than_the_canvas_are_refused_with_the_span_and_the_canvas():
    _, s = big_situation(20.0, 15.0)
    G = s.configs.copy()
    G[0, [0, 2]] = 1.0
    G[1, [0, 2]] = 18.0
    with pytest.raises(ModelError, match=r"the object and its grasp candidates span 17.00 m along x \(plus 1.0 m on"
                                         r" each side\), more than the model's canvas of 12.80 m"):
        map_window(dataclasses.replace(s, configs=G))
    # a canvas placed at the raster's own corner names the map and the canvas
    with pytest.raises(ModelError, match=r"map of 20.00 x 15.00 m does not fit the model's canvas of 12.80 x 6.40 m"):
        map_canvas(s.raster)
