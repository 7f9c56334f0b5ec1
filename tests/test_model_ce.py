"""CE model: padding is masked, the context order is canonical, eq. (5) equals a per-sample reference, N = 3
affinity against brute force, ResNet-18 layer names, config errors."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from cograsp.learning.model.ce_model import CEModel, affinity, tuple_affinity
from cograsp.learning.model.config import ModelConfig, parse_experiment
from cograsp.learning.train.batching import collate, prepare
from cograsp.learning.train.loss import batch_weights, ce_loss, pair_weights
from cograsp.runtime.errors import ConfigError
from cograsp.runtime.ranking.affinity import top_tuples
from cograsp.runtime.ranking.features import fit_normalisation
from cograsp.runtime.ranking.sample import SituationSample
from tests.model_helpers import lab_samples


def _model(seed=0):
    torch.manual_seed(seed)
    return CEModel(ModelConfig(embedding_size=8, hidden=16, set_features=16, map_features=16)).eval()


def _items(samples):
    return prepare(samples, fit_normalisation(samples))


def test_padding_with_masked_slots_changes_no_embedding():
    samples = list(lab_samples(10))
    items = _items(samples)
    small = min(items, key=lambda p: p.m)
    big = max(items, key=lambda p: p.m)
    assert big.m > small.m + 5
    model = _model()
    with torch.no_grad():
        alone = model(*collate([small]).inputs())
        padded = model(*collate([small, big]).inputs())
    for a, b in zip(alone, padded):
        assert torch.allclose(a[0], b[0, : small.m], atol=1e-5)
        assert torch.count_nonzero(b[0, small.m:]) == 0  # padded rows are zero
    norms = alone[0][0].norm(dim=-1)
    assert torch.allclose(norms, torch.ones_like(norms), atol=1e-5)  # unit-length embeddings


def test_affinity_does_not_depend_on_input_order():
    from cograsp.learning.evaluate.inference import embed_all

    s = lab_samples(10)[3]
    perm = np.random.default_rng(1).permutation(s.m)
    shuffled = SituationSample(s.raster, s.p_world_vertices, s.configs[perm], s.p_world_goal,
                               s.labels[np.ix_(perm, perm)], s.meta)
    norm = fit_normalisation([s])
    model = _model()
    (Ec, Ex), = embed_all(model, prepare([s], norm))
    (Pc, Px), = embed_all(model, prepare([shuffled], norm))
    A = Ec @ Ex.T
    B = Pc @ Px.T
    np.testing.assert_allclose(B, A[np.ix_(perm, perm)], atol=1e-5)


def _reference_loss(items, weights, model, tau):
    """Eq. (5) one sample and one center at a time, each sample embedded alone (no padding)."""
    total, positives = 0.0, 0.0
    for p, (w_pos, w_neg) in zip(items, weights):
        with torch.no_grad():
            E_c, E_x = model(*collate([p]).inputs())
        E_c, E_x = E_c[0].double(), E_x[0].double()
        for i in range(p.m):
            dc = [j for j in range(p.m) if w_pos[i, j] > 0]
            neg = [j for j in range(p.m) if w_neg[i, j] > 0]
            for j in dc:
                total += math.log(1 / (1 + math.exp(-float(E_c[i] @ E_x[j]) / tau)))
                positives += 1
            for j in neg:
                assert w_neg[i, j] == pytest.approx(len(dc) / len(neg))
                total += len(dc) / len(neg) * math.log(1 - 1 / (1 + math.exp(-float(E_c[i] @ E_x[j]) / tau)))
    return -total / positives


def test_loss_equals_per_sample_reference():
    samples = [s for s in lab_samples(10) if s.solvable][:3]
    items = _items(samples)
    model = _model(3)
    rng = np.random.default_rng(5)
    m = max(p.m for p in items)
    W_pos, W_neg = batch_weights([p.labels for p in items], m, 1.1, rng)
    with torch.no_grad():
        E_c, E_x = model(*collate(items).inputs())
        loss = float(ce_loss(affinity(E_c, E_x), W_pos, W_neg, 0.0615))
    weights = [(W_pos[b, : p.m, : p.m].numpy(), W_neg[b, : p.m, : p.m].numpy()) for b, p in enumerate(items)]
    assert loss == pytest.approx(_reference_loss(items, weights, model, 0.0615), rel=1e-4)


def test_searched_first_negatives_take_the_searched_partners_before_the_others():
    m = 12
    labels = np.zeros((m, m), np.int8)
    np.fill_diagonal(labels, -1)
    for i, j in [(0, 1), (0, 2), (0, 3), (0, 4), (0, 5), (0, 6), (0, 7), (1, 2), (3, 4)]:
        labels[i, j] = labels[j, i] = 1
    labels[5, 9] = labels[9, 5] = -1  # unknown: never drawn
    searched = np.zeros((m, m), bool)
    for i, j in [(0, 8), (1, 9), (1, 10), (1, 11), (3, 11)]:
        searched[i, j] = searched[j, i] = True
    K = math.ceil(1.1 * 7)  # center 0 has 7 positives
    for seed in range(20):
        w_pos, w_neg = pair_weights(labels, 1.1, np.random.default_rng(seed), searched)
        assert np.flatnonzero(w_neg[0]).tolist() == [8]  # one negative: its only searched partner
        drawn1 = set(np.flatnonzero(w_neg[1]).tolist())   # 2 positives, 6 negatives: the 3 searched, 3 others
        assert len(drawn1) == K - 2 and {9, 10, 11} <= drawn1
        assert 11 in np.flatnonzero(w_neg[3])
        for i in range(m):
            assert np.all(labels[i][w_neg[i] > 0] == 0)  # labelled infeasible only
            assert w_neg[i].sum() == pytest.approx(w_pos[i].sum())
    uniform = [np.flatnonzero(pair_weights(labels, 1.1, np.random.default_rng(s))[1][0]).tolist() for s in range(20)]
    assert any(u != [8] for u in uniform), "uniform draws ignore the searched mark"


def test_negative_sampling_sizes():
    labels = np.array([[-1, 1, 1, 0, 0, 0], [1, -1, 0, 0, 0, -1], [1, 0, -1, 0, 0, 0],
                       [0, 0, 0, -1, 0, 0], [0, 0, 0, 0, -1, 0], [0, -1, 0, 0, 0, -1]], dtype=np.int8)
    w_pos, w_neg = pair_weights(labels, 1.1, np.random.default_rng(0))
    K = math.ceil(1.1 * 2)  # max |DC| = 2 (center 0)
    for i in range(6):
        n_pos = int(w_pos[i].sum())
        n_neg = int(np.count_nonzero(w_neg[i]))
        if n_pos == 0:
            assert n_neg == 0  # eq. (5): nothing to weigh negatives by
        else:
            assert n_pos + n_neg == K
            assert np.all(labels[i][w_neg[i] > 0] == 0)  # only labelled infeasible partners, never unknown
            assert w_neg[i].sum() == pytest.approx(n_pos)


def test_n3_affinity_matches_brute_force():
    rng = np.random.default_rng(2)
    m, d = 9, 6
    E_c = F.normalize(torch.from_numpy(rng.standard_normal((m, d))), dim=-1).numpy()
    E_x = F.normalize(torch.from_numpy(rng.standard_normal((m, d))), dim=-1).numpy()
    same = np.eye(m, dtype=bool)
    same[0, 1] = same[1, 0] = True  # candidates 0 and 1 share a grasp point
    brute = {}
    for c in range(m):
        for j, k in itertools.combinations([x for x in range(m) if x != c], 2):
            if same[c, j] or same[c, k] or same[j, k]:
                continue
            score = float(E_c[c] @ (E_x[j] + E_x[k]) / 2)
            assert score == pytest.approx(float(tuple_affinity(torch.from_numpy(E_c), torch.from_numpy(E_x), c,
                                                               (j, k))))
            key = tuple(sorted((c, j, k)))
            if score > brute.get(key, (-np.inf,))[0]:
                brute[key] = (score, (c, j, k))
    best = sorted(brute.values(), key=lambda v: -v[0])[:10]
    r = top_tuples(E_c, E_x, 3, 10, same)
    assert r.complete
    np.testing.assert_allclose(r.scores, [b[0] for b in best], atol=1e-12)
    assert [tuple(t) for t in r.tuples] == [b[1] for b in best]
    bounded = top_tuples(E_c, E_x, 3, 10, same, max_expansions=3)
    assert not bounded.complete and len(bounded.tuples) <= 3


def test_resnet18_has_torchvision_layer_names_and_freezes(tmp_path):
    from cograsp.learning.model.map_encoder import ResNetMapEncoder
    from cograsp.learning.model.resnet import ResNet18

    net = ResNet18()
    keys = set(net.state_dict())
    for k in ("conv1.weight", "bn1.running_mean", "layer1.0.conv1.weight", "layer2.0.downsample.0.weight",
              "layer2.0.downsample.1.running_var", "layer4.1.bn2.weight", "fc.weight", "fc.bias"):
        assert k in keys
    assert len([k for k in keys if k.endswith("num_batches_tracked")]) == 20
    torch.save(net.state_dict(), tmp_path / "imagenet.pt")
    enc = ResNetMapEncoder(32, str(tmp_path / "imagenet.pt"))
    trainable = {n for n, p in enc.named_parameters() if p.requires_grad}
    assert trainable == {"net.fc.weight", "net.fc.bias"}
    assert torch.equal(enc.net.layer3[1].conv2.weight, net.layer3[1].conv2.weight)
    enc.train()
    assert not enc.net.bn1.training  # frozen batch-norm statistics
    assert enc(torch.rand(2, 1, 64, 128)).shape == (2, 32)


def test_config_errors_name_field_and_allowed_values(tmp_path):
    with pytest.raises(ConfigError, match=r"model\.map_encoder: 'vgg' is not allowed \(allowed: small_cnn, resnet18\)"):
        parse_experiment({"name": "x", "model": {"map_encoder": "vgg"}, "train": {}}, "m.yaml")
    with pytest.raises(ConfigError, match=r"train\.alpha: must be at least 1"):
        parse_experiment({"name": "x", "model": {}, "train": {"alpha": 0.5}}, "m.yaml")
    with pytest.raises(ConfigError, match=r"model\.map_weights: weights can only be loaded into resnet18"):
        parse_experiment({"name": "x", "model": {"map_weights": "w.pt"}, "train": {}}, "m.yaml")
    with pytest.raises(ConfigError, match=r"train\.negatives: 'hard' is not allowed \(allowed: uniform,"
                       r" searched_first\)"):
        parse_experiment({"name": "x", "model": {}, "train": {"negatives": "hard"}}, "m.yaml")


def test_paper_config_is_table_one():
    from cograsp.learning.model.config import load_experiment
    from tests.model_helpers import ROOT

    cfg = load_experiment(ROOT / "configs" / "model" / "paper.yaml")
    t = cfg.train
    assert (cfg.model.embedding_size, t.batch_size, t.epochs, t.alpha, t.tau) == (44, 37, 83, 1.10, 6.15e-2)
    assert (t.learning_rate, t.weight_decay, t.scheduler_factor, t.scheduler_patience) == (2.61e-4, 1e-4, 0.3741, 3)
