"""The planner's trajectory as a geometric path q(s): the nominal chain time s in [0, S] is the path parameter."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from runtime.errors import TimingError
from runtime.planning.bezier import Chain, basis


class PathPoints(NamedTuple):
    """Path samples at parameters s (n,): q (n, D), dq = dq/ds, ddq = d^2q/ds^2, dddq = d^3q/ds^3 (each (n, D))."""

    s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    dddq: np.ndarray


class ChainPath:
    """Evaluates a Bezier chain (control points (M, 4, D), segment length h) at any path parameter."""

    def __init__(self, chain: Chain):
        C = np.asarray(chain.control_points, dtype=float)
        if C.ndim != 3 or C.shape[1] != 4 or len(C) == 0:
            raise TimingError(f"chain.control_points: needs shape (M, 4, D) with M >= 1, got {C.shape}")
        if not np.isfinite(C).all():
            bad = np.argwhere(~np.isfinite(C))[0]
            raise TimingError(f"chain.control_points[{bad[0]}, {bad[1]}, {bad[2]}]: {C[tuple(bad)]} is not finite "
                              "(every control point must be a finite number)")
        h = float(chain.h)
        if not np.isfinite(h) or h <= 0:
            raise TimingError(f"chain.h: {h:g} is not allowed (segment duration must be finite and > 0 s)")
        self.C = C
        self.h = h
        self.length = len(C) * h
        # a cubic's third derivative is constant on its segment
        self._dddq = 6.0 * (C[:, 3] - 3 * C[:, 2] + 3 * C[:, 1] - C[:, 0]) / h**3

    @property
    def dofs(self) -> int:
        return self.C.shape[2]

    def at(self, s: np.ndarray) -> PathPoints:
        """Path points at s (n,), clipped to [0, S]."""
        s = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length)
        k = np.minimum((s // self.h).astype(int), len(self.C) - 1)
        u = (s - k * self.h) / self.h
        B, dB, ddB = basis(u, self.h)
        Ck = self.C[k]
        return PathPoints(s, np.einsum("nj,njd->nd", B, Ck), np.einsum("nj,njd->nd", dB, Ck),
                          np.einsum("nj,njd->nd", ddB, Ck), self._dddq[k])

    def grid(self, per_segment: int) -> PathPoints:
        """Points at ``per_segment`` parameters per segment (segment starts), plus the path's end."""
        s = np.concatenate([np.arange(len(self.C) * per_segment) * (self.h / per_segment), [self.length]])
        return self.at(s)
