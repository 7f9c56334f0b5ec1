"""The mirror augmentation: an involution that moves every input consistently (occupancy, outline, candidates,
goal) and keeps the labels; training with it is seeded and sees both images; the config names its choices."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cograsp.learning.train.augment import mirror_y
from cograsp.runtime.ranking.features import canonical_order, map_canvas, raw_candidate_features
from tests.model_helpers import lab_samples, tiny_config


@pytest.fixture(scope="module")
def sample():
    return lab_samples(1)[0]


def _occupied_at(raster, p_world: np.ndarray) -> np.ndarray:
    cells = raster.cell_of(p_world)
    return raster.occupied[cells[:, 0], cells[:, 1]]  # (row, col)


def test_mirror_is_an_involution_that_keeps_the_labels(sample):
    twice = mirror_y(mirror_y(sample))
    np.testing.assert_array_equal(twice.raster.occupied, sample.raster.occupied)
    for a, b in ((twice.configs, sample.configs), (twice.p_world_vertices, sample.p_world_vertices),
                 (twice.p_world_goal, sample.p_world_goal)):
        np.testing.assert_allclose(a, b, atol=1e-12)
    once = mirror_y(sample)
    assert once.labels is sample.labels and once.meta["mirrored"] and not twice.meta["mirrored"]
    np.testing.assert_allclose(once.configs[:, [0, 2]], sample.configs[:, [0, 2]])  # x unchanged


def test_mirror_moves_occupancy_outline_and_candidates_together(sample):
    once = mirror_y(sample)
    # every world point sees the same occupancy as its mirror image, cell for cell (checked at cell centres)
    centres = sample.raster.cell_centers().reshape(-1, 2)
    y_mid = sample.raster.origin[1] + sample.raster.shape[0] * sample.raster.resolution / 2
    mirrored = np.stack([centres[:, 0], 2 * y_mid - centres[:, 1]], axis=1)
    np.testing.assert_array_equal(_occupied_at(once.raster, mirrored), _occupied_at(sample.raster, centres))
    np.testing.assert_allclose(once.configs[:, [1, 3]], 2 * y_mid - sample.configs[:, [1, 3]])
    # the outline keeps its orientation (signed area), the arm vector its length
    def area(v):
        return 0.5 * np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
    assert np.sign(area(once.p_world_vertices)) == np.sign(area(sample.p_world_vertices))
    a, b = raw_candidate_features(once), raw_candidate_features(sample)
    np.testing.assert_allclose(np.hypot(a[:, 4], a[:, 5]), np.hypot(b[:, 4], b[:, 5]))
    # the canvas the model sees: the map's rows reversed, the padding beyond the map left as it is
    ny = int(round(sample.raster.shape[0] * sample.raster.resolution / 0.10))
    c0, c1 = map_canvas(sample.raster), map_canvas(once.raster)
    np.testing.assert_allclose(c1[:ny], c0[:ny][::-1], atol=1e-6)
    np.testing.assert_array_equal(c1[ny:], c0[ny:])
    assert sorted(canonical_order(once)) == list(range(once.m))


def test_training_with_the_mirror_is_seeded(tmp_path):
    from cograsp.learning.train.trainer import load_checkpoint, train

    samples = list(lab_samples(8))
    plain_cfg = tiny_config(epochs=2, batch_size=2)
    cfg = dataclasses.replace(plain_cfg, train=dataclasses.replace(plain_cfg.train, augment="mirror_y"))
    a = train(cfg, samples, "mirror", tmp_path / "a", quiet=True)
    b = train(cfg, samples, "mirror", tmp_path / "b", quiet=True)
    plain = train(plain_cfg, samples, "mirror", tmp_path / "c", quiet=True)
    wa, wb, wc = (load_checkpoint(r.checkpoint)[0].state_dict() for r in (a, b, plain))
    assert all(torch_equal(wa[k], wb[k]) for k in wa)
    assert not all(torch_equal(wa[k], wc[k]) for k in wa), "the mirrored images changed nothing"
    assert load_checkpoint(a.checkpoint)[1]["config"]["train"]["augment"] == "mirror_y"


def torch_equal(x, y) -> bool:
    import torch

    return bool(torch.equal(x, y))


def test_the_config_names_the_allowed_augmentations():
    from cograsp.learning.model.config import parse_experiment
    from cograsp.runtime.errors import CograspError

    with pytest.raises(CograspError, match=r"augment.*'rotate'.*mirror_y"):
        parse_experiment({"name": "x", "model": {}, "train": {"augment": "rotate"}})
