"""Training loop: seeded and deterministic on CPU, resumable, a progress bar, self-describing checkpoints.

A run directory holds ``last.pt`` (every epoch: model, optimiser, scheduler, history; ``--resume`` continues from
it) and ``checkpoint.pt`` (the epoch with the lowest validation loss, plus the F1 threshold chosen on validation).
Every checkpoint carries the experiment config, the input normalisation, the dataset id, the split and the code
version.
"""

from __future__ import annotations

import io
import logging
import math
import subprocess
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from cograsp.learning.model.ce_model import CEModel, affinity
from cograsp.learning.model.config import ExperimentConfig
from cograsp.learning.train.augment import mirror_y
from cograsp.learning.train.batching import Prepared, collate, prepare
from cograsp.learning.train.loss import batch_weights, ce_loss
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.errors import CograspError
from cograsp.runtime.progress import Progress
from cograsp.runtime.ranking.features import CANVAS_RESOLUTION, CANVAS_SHAPE, Normalisation, fit_normalisation

CHECKPOINT_FORMAT = "cograsp-ce-checkpoint/1"
VALIDATION_SEED = 1_000_003  # negatives of the validation loss are the same every epoch
log = logging.getLogger(__name__)


class Split(NamedTuple):
    train: list[int]
    validation: list[int]
    test: list[int]


def split_indices(n: int, fractions: tuple[float, float, float], seed: int) -> Split:
    """Situations (not rows) shuffled with ``seed`` and cut into train / validation / test."""
    perm = np.random.default_rng([seed, 7]).permutation(n)
    n_train = int(round(fractions[0] * n))
    n_val = int(round(fractions[1] * n))
    n_train = min(max(n_train, 1), n - 1)
    n_val = min(max(n_val, 1), n - n_train)
    return Split(sorted(perm[:n_train].tolist()), sorted(perm[n_train:n_train + n_val].tolist()),
                 sorted(perm[n_train + n_val:].tolist()))


def dataset_split(samples) -> Split | None:
    """The split a generated dataset's index assigned (``meta["split"]``: train / val / test per situation), or
    None when the samples carry none."""
    names = [s.meta.get("split") for s in samples]
    if any(n not in ("train", "val", "test") for n in names):
        return None
    pick = {n: [k for k, v in enumerate(names) if v == n] for n in ("train", "val", "test")}
    if not pick["train"] or not pick["val"]:
        raise CograspError(f"the dataset's split has {len(pick['train'])} training and {len(pick['val'])}"
                           " validation situations: both need at least one")
    return Split(pick["train"], pick["val"], pick["test"])


def code_version() -> str:
    root = Path(__file__).resolve().parents[2]
    try:
        rev = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=root, capture_output=True, text=True,
                             timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return (rev or "unknown") + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def set_determinism(seed: int, threads: int) -> None:
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True)


def batches(items: list[Prepared], size: int, rng: np.random.Generator | None):
    idx = np.arange(len(items)) if rng is None else rng.permutation(len(items))
    for k in range(0, len(idx), size):
        yield [items[i] for i in idx[k:k + size]]


def batch_loss(model: CEModel, items: list[Prepared], alpha: float, tau: float, rng,
               negatives: str = "uniform") -> torch.Tensor:
    b = collate(items)
    E_c, E_x = model(*b.inputs())
    searched = [p.searched for p in items] if negatives == "searched_first" else None
    W_pos, W_neg = batch_weights([p.labels for p in items], b.candidates.shape[1], alpha, rng, searched)
    return ce_loss(affinity(E_c, E_x), W_pos, W_neg, tau)


def evaluate_loss(model: CEModel, items: list[Prepared], cfg: ExperimentConfig) -> float:
    model.eval()
    rng = np.random.default_rng([cfg.train.seed, VALIDATION_SEED])
    total, n = 0.0, 0
    with torch.no_grad():
        for chunk in batches(items, cfg.train.batch_size, None):
            w = sum(int((p.labels == 1).sum()) for p in chunk)
            loss = batch_loss(model, chunk, cfg.train.alpha, cfg.train.tau, rng, cfg.train.negatives)
            total += float(loss) * max(w, 1)
            n += max(w, 1)
    return total / max(n, 1)


def save(path: Path, payload: dict) -> Path:
    buf = io.BytesIO()
    torch.save(payload, buf)
    return atomic_write_bytes(path, buf.getvalue())


class TrainResult(NamedTuple):
    checkpoint: Path
    epochs: int
    best_epoch: int
    best_validation_loss: float
    seconds: float
    f1_threshold: float


def train(cfg: ExperimentConfig, samples, dataset_id: str, out: str | Path, *, resume: bool = False,
          epochs: int | None = None, quiet: bool = False, sample_keys: list[str] | None = None) -> TrainResult:
    """Train a CE model on labelled ``samples`` (a list of SituationSample) into the run directory ``out``."""
    from cograsp.learning.evaluate.metrics import choose_threshold, pair_table

    out = Path(out)
    t = cfg.train
    n_epochs = epochs or t.epochs
    set_determinism(t.seed, t.threads)
    split = dataset_split(samples) or split_indices(len(samples), (t.split_train, t.split_validation, t.split_test),
                                                    t.seed)
    train_samples = [samples[i] for i in split.train]
    if not any(s.solvable for s in train_samples):
        raise CograspError("the training split holds no feasible pair: nothing to learn")
    norm = fit_normalisation(train_samples)
    items = prepare(samples, norm)
    train_items = [items[i] for i in split.train]
    val_items = [items[i] for i in split.validation]
    # mirror_y: each epoch takes each training situation as it is or mirrored, a coin toss apiece (validation and
    # test stay as they are)
    mirrored = prepare([mirror_y(samples[i]) for i in split.train], norm) if t.augment == "mirror_y" else None

    model = CEModel(cfg.model)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=t.learning_rate, weight_decay=t.weight_decay)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, mode="min", factor=t.scheduler_factor,
                                                       patience=t.scheduler_patience)
    history: list[dict] = []
    start = 0
    best = (math.inf, -1)
    keys = sample_keys or [str(s.meta.get("shard") or s.meta.get("hash") or k) for k, s in enumerate(samples)]
    meta = {"format": CHECKPOINT_FORMAT, "config": cfg.to_dict(), "normalisation": norm.to_dict(),
            "dataset_id": dataset_id, "code_version": code_version(),
            "canvas": {"shape": list(CANVAS_SHAPE), "resolution": CANVAS_RESOLUTION},
            "split": {"train": [keys[i] for i in split.train], "validation": [keys[i] for i in split.validation],
                      "test": [keys[i] for i in split.test]},
            "labels": sorted({str(s.meta.get("labels", "planner")) for s in samples})}
    last = out / "last.pt"
    if resume and last.is_file():
        state = read_checkpoint_state(last)
        # through from_dict: a run saved before a config field existed has that field at its default
        if state["dataset_id"] != dataset_id or ExperimentConfig.from_dict(state["config"]).to_dict() != meta["config"]:
            raise CograspError(f"{last}: cannot resume: it was trained on dataset {state['dataset_id']} with another"
                               f" config (now dataset {dataset_id})")
        model.load_state_dict(state["state_dict"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        history, start = state["history"], state["epoch"]
        best = (state["best_validation_loss"], state["best_epoch"])
        log.info("resumed %s at epoch %d", last, start)

    n_batches = math.ceil(len(train_items) / t.batch_size)
    t0 = time.perf_counter() - sum(h["seconds"] for h in history)
    stream = open("/dev/null", "w") if quiet else None  # noqa: SIM115
    try:
        with Progress((n_epochs - start) * n_batches, "batches", stream=stream) as bar:
            for epoch in range(start, n_epochs):
                te = time.perf_counter()
                model.train()
                rng = np.random.default_rng([t.seed, epoch])
                losses = []
                epoch_items = train_items
                if mirrored is not None:
                    coins = np.random.default_rng([t.seed, epoch, 1]).random(len(train_items)) < 0.5
                    epoch_items = [m if c else o for o, m, c in zip(train_items, mirrored, coins)]
                for chunk in batches(epoch_items, t.batch_size, rng):
                    loss = batch_loss(model, chunk, t.alpha, t.tau, rng, t.negatives)
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    losses.append(float(loss.detach()))
                    bar.update(1, note=f"epoch {epoch + 1}/{n_epochs} loss {np.mean(losses):.4f}")
                val = evaluate_loss(model, val_items, cfg)
                sched.step(val)
                history.append({"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "validation_loss": val,
                                "lr": opt.param_groups[0]["lr"], "seconds": time.perf_counter() - te})
                bar.note = f"epoch {epoch + 1}/{n_epochs} loss {np.mean(losses):.4f} val {val:.4f}"
                if val < best[0]:
                    best = (val, epoch + 1)
                    save(out / "best_state.pt", {"state_dict": model.state_dict(), "epoch": epoch + 1})
                save(last, dict(meta, state_dict=model.state_dict(), optimizer=opt.state_dict(),
                                scheduler=sched.state_dict(), history=history, epoch=epoch + 1,
                                best_validation_loss=best[0], best_epoch=best[1]))
    finally:
        if stream is not None:
            stream.close()
    seconds = time.perf_counter() - t0
    best_state = torch.load(out / "best_state.pt", map_location="cpu", weights_only=True)
    model.load_state_dict(best_state["state_dict"])
    from cograsp.learning.evaluate.inference import embed_all

    val_scores = pair_table(embed_all(model, val_items), [p.sample for p in val_items], cfg.train.tau)
    threshold = choose_threshold(val_scores.labels, val_scores.probabilities)
    feasible_threshold = choose_threshold(val_scores.labels, val_scores.probabilities, "feasible")
    ckpt = save(out / "checkpoint.pt", dict(meta, state_dict=model.state_dict(), history=history,
                                            epoch=best[1], best_validation_loss=best[0], f1_threshold=threshold,
                                            feasible_f1_threshold=feasible_threshold,
                                            train_seconds=seconds, epochs_run=len(history)))
    return TrainResult(ckpt, len(history), best[1], best[0], seconds, threshold)


def read_checkpoint_state(path: str | Path) -> dict:
    """The entries of a checkpoint file, read with ``weights_only=True`` (tensors, numbers, strings, lists and
    dicts only: a checkpoint cannot run code on load); a file torch cannot read is a CograspError naming it."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises RuntimeError, UnpicklingError, EOFError, zipfile errors ...
        raise CograspError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {str(exc)[:200]})") from None
    if not isinstance(state, dict):
        raise CograspError(f"{path}: not a CE checkpoint (holds {type(state).__name__}, expected a dict)")
    return state


def load_checkpoint(path: str | Path) -> tuple[CEModel, dict]:
    """(model in eval mode, the checkpoint's other entries)."""
    path = Path(path)
    if not path.is_file():
        raise CograspError(f"{path}: checkpoint not found")
    state = read_checkpoint_state(path)
    if state.get("format") != CHECKPOINT_FORMAT:
        raise CograspError(f"{path}: not a CE checkpoint (format {state.get('format')!r}, expected"
                           f" {CHECKPOINT_FORMAT!r})")
    cfg = ExperimentConfig.from_dict(state["config"])
    model_cfg = cfg.model.__class__(**dict(cfg.model.__dict__, map_weights=None))  # weights are in the state dict
    model = CEModel(model_cfg)
    model.load_state_dict(state["state_dict"])
    model.eval()
    return model, state


def normalisation_of(state: dict) -> Normalisation:
    return Normalisation.from_dict(state["normalisation"])
