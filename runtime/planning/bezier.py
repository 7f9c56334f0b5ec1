"""Cubic Bezier chains: q(t) on segment k is sum_j B_j(s) c_j^(k), s = (t - t_k) / h in [0, 1].

Control points of the whole chain are an array (M, 4, D). Every function here is linear in the control points,
so the planner's constraints and costs get exact Jacobians from these matrices.
"""

from __future__ import annotations

from math import comb
from typing import NamedTuple

import numpy as np


def bernstein(s: np.ndarray, degree: int = 3) -> np.ndarray:
    """(n, degree + 1) Bernstein basis values at s (n,)."""
    s = np.asarray(s, dtype=float)[:, None]
    j = np.arange(degree + 1)[None, :]
    binom = np.array([comb(degree, k) for k in range(degree + 1)])[None, :]
    return binom * s**j * (1 - s) ** (degree - j)


def basis(s: np.ndarray, h: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(B, dB, ddB), each (n, 4): position, velocity and acceleration weights of the 4 control points at s (n,)
    for a segment of duration h [s]."""
    B = bernstein(s, 3)
    b2 = bernstein(s, 2)  # derivative of a cubic: 3 * sum_j (c_{j+1} - c_j) b2_j
    dB = np.zeros_like(B)
    for j in range(3):
        dB[:, j] -= 3 * b2[:, j]
        dB[:, j + 1] += 3 * b2[:, j]
    b1 = bernstein(s, 1)  # second derivative: 6 * sum_j (c_{j+2} - 2 c_{j+1} + c_j) b1_j
    ddB = np.zeros_like(B)
    for j in range(2):
        ddB[:, j] += 6 * b1[:, j]
        ddB[:, j + 1] -= 12 * b1[:, j]
        ddB[:, j + 2] += 6 * b1[:, j]
    return B, dB / h, ddB / h**2


class Chain(NamedTuple):
    """A Bezier chain: control points (M, 4, D) and segment duration h [s] (all segments equally long)."""

    control_points: np.ndarray
    h: float = 1.0

    @property
    def segments(self) -> int:
        return len(self.control_points)

    @property
    def duration(self) -> float:
        return self.segments * self.h

    def sample(self, per_segment: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, q, dq, ddq): ``per_segment`` samples per segment including both ends, shapes (n,), (n, D) x 3."""
        t, q, dq = self.sample_motion(per_segment)
        ddB = basis(np.linspace(0.0, 1.0, per_segment), self.h)[2]
        C = self.control_points
        return t, q, dq, np.einsum("nj,mjd->mnd", ddB, C).reshape(-1, C.shape[2])

    def sample_motion(self, per_segment: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, q, dq) as ``sample`` gives them, without the accelerations."""
        s = np.linspace(0.0, 1.0, per_segment)
        B, dB, _ = basis(s, self.h)
        C = self.control_points
        q = np.einsum("nj,mjd->mnd", B, C).reshape(-1, C.shape[2])
        dq = np.einsum("nj,mjd->mnd", dB, C).reshape(-1, C.shape[2])
        t = (np.arange(self.segments)[:, None] + s[None, :]).ravel() * self.h
        return t, q, dq

    def at(self, t: np.ndarray) -> np.ndarray:
        """(n, D) positions at times t (n,) [s]."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        k = np.minimum((t // self.h).astype(int), self.segments - 1)
        s = (t - k * self.h) / self.h
        B = bernstein(s, 3)
        return np.einsum("nj,njd->nd", B, self.control_points[k])


def quadratic_energy(h: float, derivative: int, quadrature: int = 8) -> np.ndarray:
    """(4, 4) matrix Q with int_0^h ||d^r q / dt^r||^2 dt = sum_d c[:, d]^T Q c[:, d] for one segment."""
    s, w = np.polynomial.legendre.leggauss(quadrature)
    s = 0.5 * (s + 1.0)
    w = 0.5 * w * h
    W = basis(s, h)[derivative]
    return W.T @ (w[:, None] * W)
