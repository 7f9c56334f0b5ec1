"""The negative-sampling objective of paper eq. (5).

For each center i of a situation: its dynamic context DC(i) = {j : S(i, j) = 1} and negatives N(i) drawn
uniformly without replacement from the labelled infeasible partners, so that |DC(i)| + |N(i)| = K with
K = ceil(alpha * max_i |DC(i)|) (fewer when not enough infeasible partners exist); each negative weighs
|DC(i)| / |N(i)|. With p = sigmoid(A / tau):

    loss = -( sum_i sum_{j in DC(i)} log p_ij + sum_i |DC(i)|/|N(i)| sum_{j in N(i)} log(1 - p_ij) ) / sum_i |DC(i)|

Centers without a feasible partner add nothing (their negative weight is 0), as in eq. (5). Unknown labels are
never drawn.

``negatives="searched_first"`` (config ``train.negatives``; the paper's is ``uniform``) fills each center's
negatives first with its *searched* infeasible partners (pairs the planner searched and rejected, not those the
start checks or prefilter proved infeasible in milliseconds), drawn uniformly among them, then uniformly from the
other infeasible ones; weights as above. The mission skips proven pairs without counting them, so its ranking is
decided among the searched kind, which uniform draws almost never pick (0.7 % of the labelled negatives of
``data/training_planner7``).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from cograsp.runtime.ranking.sample import LABEL_FEASIBLE, LABEL_INFEASIBLE


def pair_weights(labels: np.ndarray, alpha: float, rng: np.random.Generator, searched: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(W_pos, W_neg), each (m, m) float32, for one situation's labels (m, m) (1 / 0 / -1). ``searched`` (m, m)
    bool marks the searched infeasible pairs to draw first (``negatives="searched_first"``), None for uniform."""
    m = len(labels)
    pos = labels == LABEL_FEASIBLE
    np.fill_diagonal(pos, False)
    w_pos = pos.astype(np.float32)
    w_neg = np.zeros((m, m), np.float32)
    n_pos = pos.sum(1)
    if n_pos.max(initial=0) == 0:
        return w_pos, w_neg
    K = math.ceil(alpha * int(n_pos.max()) - 1e-9)
    for i in range(m):
        if n_pos[i] == 0:
            continue
        pool = np.flatnonzero(labels[i] == LABEL_INFEASIBLE)
        pool = pool[pool != i]
        n = min(K - int(n_pos[i]), len(pool))
        if n <= 0:
            continue
        if searched is None:
            w_neg[i, rng.choice(pool, size=n, replace=False)] = n_pos[i] / n
            continue
        first = pool[searched[i, pool]]
        rest = pool[~searched[i, pool]]
        n_first = min(n, len(first))
        w_neg[i, rng.choice(first, size=n_first, replace=False)] = n_pos[i] / n
        if n > n_first:
            w_neg[i, rng.choice(rest, size=n - n_first, replace=False)] = n_pos[i] / n
    return w_pos, w_neg


def batch_weights(label_list, m: int, alpha: float, rng, searched_list=None) -> tuple[torch.Tensor, torch.Tensor]:
    """Padded (B, m, m) weights for a batch of label matrices (and searched masks, for ``searched_first``)."""
    W_pos = np.zeros((len(label_list), m, m), np.float32)
    W_neg = np.zeros_like(W_pos)
    for b, labels in enumerate(label_list):
        k = len(labels)
        searched = None if searched_list is None else searched_list[b]
        W_pos[b, :k, :k], W_neg[b, :k, :k] = pair_weights(labels, alpha, rng, searched)
    return torch.from_numpy(W_pos), torch.from_numpy(W_neg)


def ce_loss(A: torch.Tensor, W_pos: torch.Tensor, W_neg: torch.Tensor, tau: float) -> torch.Tensor:
    """Eq. (5) on affinities A (B, m, m), normalised by the number of positives."""
    logits = A / tau
    total = (W_pos * F.logsigmoid(logits)).sum() + (W_neg * F.logsigmoid(-logits)).sum()
    return -total / W_pos.sum().clamp(min=1.0)
