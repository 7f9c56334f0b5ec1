"""Small real situations with synthetic labels, a tiny CE config, and a trained + exported tiny model (cached)."""

from __future__ import annotations

import functools
import itertools
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def tiny_config(epochs: int = 2, **train):
    from cograsp.learning.model.config import ExperimentConfig, ModelConfig, TrainConfig

    t = dict(batch_size=4, epochs=epochs, threads=1, learning_rate=3e-3)
    t.update(train)
    return ExperimentConfig("tiny", ModelConfig(embedding_size=8, hidden=16, set_features=16, map_features=16),
                            TrainConfig(**t))


@functools.lru_cache(maxsize=4)
def lab_samples(count: int = 10, dataset: str = "lab"):
    """``count`` situations of configs/datasets/DATASET.yaml spread over its yaws, labelled by the synthetic rule."""
    from cograsp.learning.train.synthetic import synthetic_samples
    from cograsp.runtime.scene.datasets import load_dataset

    sits = list(load_dataset(ROOT / "configs" / "datasets" / f"{dataset}.yaml").situations())
    step = max(1, len(sits) // count)
    return tuple(synthetic_samples(itertools.islice(sits, 0, None, step))[:count])


@functools.lru_cache(maxsize=1)
def tiny_model() -> tuple[Path, Path]:
    """(checkpoint.pt, model.onnx) of a tiny model trained for 2 epochs on 10 lab situations."""
    from cograsp.export.onnx_export import export_checkpoint
    from cograsp.learning.train.trainer import train

    out = Path(tempfile.mkdtemp(prefix="cograsp-tiny-model-"))
    samples = list(lab_samples(10))
    r = train(tiny_config(), samples, "tiny-test", out / "run", quiet=True)
    onnx_path = out / "tiny.onnx"
    export_checkpoint(r.checkpoint, onnx_path, samples[:2])
    return r.checkpoint, onnx_path
