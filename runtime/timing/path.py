"""The planner's trajectory as a geometric path q(s): the nominal chain time s in [0, S] is the path parameter."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cograsp.runtime.errors import TimingError
from cograsp.runtime.planning.bezier import Chain, basis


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


class ArcPath:
    """The same path by (weighted) arc length sigma: q'(sigma) has unit weighted norm, so q''(sigma) is the path's
    curvature alone. The planner's nominal timing (how fast its chain runs along the path) no longer looks like
    curvature to the speed bound, which it does in q''(s).

    ``weights`` (D,) scale each axis in the length (the object's yaw counts as an arc at ``weights[6]`` metres).
    """

    def __init__(self, path: ChainPath, weights: np.ndarray, per_segment: int = 200):
        self.path = path
        self.w = np.asarray(weights, dtype=float)
        pts = path.grid(per_segment)
        speed = np.linalg.norm(pts.dq * self.w, axis=1)  # d sigma / ds
        sigma = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(pts.s))])
        self.s_table, self.sigma_table = pts.s, sigma
        self.length = float(sigma[-1])

    def s_of(self, sigma: np.ndarray) -> np.ndarray:
        """Chain parameter s at arc lengths sigma (n,)."""
        return np.interp(sigma, self.sigma_table, self.s_table)

    def at(self, sigma: np.ndarray, eps: float = 1e-6) -> tuple[PathPoints, np.ndarray]:
        """Points with derivatives by sigma, and a mask (n,) of the points where the chain stands still (ds/dsigma
        undefined: their derivatives are NaN)."""
        sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
        p = self.path.at(self.s_of(sigma))
        speed = np.linalg.norm(p.dq * self.w, axis=1)
        still = speed < eps
        sp = np.where(still, 1.0, speed)[:, None]
        accel = (((p.dq * self.w) * (p.ddq * self.w)).sum(axis=1) / sp[:, 0])[:, None]  # d speed / ds
        dq = p.dq / sp
        ddq = (p.ddq - p.dq * accel / sp) / sp**2
        dq[still], ddq[still] = np.nan, np.nan
        return PathPoints(sigma, p.q, dq, ddq, p.dddq), still
