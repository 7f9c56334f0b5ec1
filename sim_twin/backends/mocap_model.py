"""Simulated motion capture: what a camera system makes of the true poses (noise, dropouts).

Dropouts come in bursts, as occlusions do: each body follows a two-state Markov chain per frame, entering a dropout
with a probability chosen so that the long-run share of invalid samples is ``dropout`` and staying in it for
``dropout_length`` frames on average. A dropped body is published as an invalid sample with a NaN pose
(``messages.mocap_body``), never as its last pose.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cograsp.runtime.geometry.rotations import quaternion_multiply, rotation_vector_quaternion


class MocapNoise(NamedTuple):
    """Attributes:
        position: standard deviation of the position noise per axis [m].
        angle: standard deviation of the orientation noise per axis (a small rotation) [rad].
        dropout: long-run share of invalid samples per body, in [0, 1).
        dropout_length: mean length of a dropout [frames], >= 1.
    """

    position: float = 0.0005
    angle: float = 0.002
    dropout: float = 0.0
    dropout_length: float = 3.0


class MocapModel:
    """Noise and dropouts of the bodies ``bodies``; ``rng`` seeded by ``seed`` (reproducible runs)."""

    def __init__(self, bodies: tuple[str, ...], noise: MocapNoise, seed: int = 0):
        if not 0.0 <= noise.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {noise.dropout}")
        if noise.dropout_length < 1.0:
            raise ValueError(f"dropout_length must be >= 1 frame, got {noise.dropout_length}")
        if noise.position < 0.0 or noise.angle < 0.0:
            raise ValueError("noise standard deviations must be >= 0")
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self._leave = 1.0 / noise.dropout_length
        self._enter = noise.dropout * self._leave / (1.0 - noise.dropout)
        self.dropped = {b: False for b in bodies}
        self.samples = 0
        self.invalid = 0

    def observe(self, body: str, position: np.ndarray, quaternion_xyzw: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, bool]:
        """(position (3,), quaternion (4,), valid) as the camera system reports the true pose of ``body``."""
        self.samples += 1
        if self._enter > 0.0:
            u = self.rng.random()
            self.dropped[body] = u >= self._leave if self.dropped[body] else u < self._enter
        if self.dropped[body]:
            self.invalid += 1
            return np.full(3, math.nan), np.full(4, math.nan), False
        n = self.noise
        p = np.asarray(position, dtype=float)
        q = np.asarray(quaternion_xyzw, dtype=float)
        if n.position > 0.0:
            p = p + self.rng.normal(0.0, n.position, 3)
        if n.angle > 0.0:
            q = quaternion_multiply(rotation_vector_quaternion(self.rng.normal(0.0, n.angle, 3)), q)
            q /= np.linalg.norm(q)
        return p, q, True
