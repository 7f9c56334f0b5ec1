"""Embeddings of prepared samples with a torch CE model, mapped back to each sample's own candidate order."""

from __future__ import annotations

import numpy as np
import torch

from cograsp.learning.model.ce_model import CEModel
from cograsp.learning.train.batching import Prepared, collate


def embed_all(model: CEModel, items: list[Prepared], batch_size: int = 16) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(E_center (m, d), E_context (m, d))] per item, rows in the sample's candidate order."""
    model.eval()
    out = []
    with torch.no_grad():
        for k in range(0, len(items), batch_size):
            chunk = items[k:k + batch_size]
            E_c, E_x = model(*collate(chunk).inputs())
            for b, p in enumerate(chunk):
                inv = np.empty(p.m, dtype=int)
                inv[p.order] = np.arange(p.m)
                out.append((E_c[b, : p.m].numpy()[inv], E_x[b, : p.m].numpy()[inv]))
    return out
