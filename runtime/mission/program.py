"""A ``Program``: the setpoints of every device of the fleet over one phase, sampled at the setpoint rate.

Per robot the program may drive the base (target positions and feed-forward velocities, world frame) and the arm
(tool targets in the arm base frame, gripper command). A device the program leaves out keeps its last setpoint:
bases hold their position, arms their tool pose. ``object_xy`` is where the object should be (transport only), for
the supervisor's tracking check.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cograsp.runtime.mission.errors import MissionError


class BaseTrack(NamedTuple):
    """One base over a program: p (n, 2) target positions [m] and v (n, 2) feed-forward velocities [m/s]."""

    p: np.ndarray
    v: np.ndarray


class ArmTrack(NamedTuple):
    """One arm over a program: tool positions p (n, 3) [m] and orientations quat (n, 4) (x, y, z, w) in the arm
    base frame, and gripper (n,) in 0 (open) .. 1 (closed), NaN to leave it."""

    p: np.ndarray
    quat: np.ndarray
    gripper: np.ndarray


class Program(NamedTuple):
    """Attributes:
        name: the phase (for logs and the report).
        rate: samples per second [Hz]; the program lasts (n - 1) / rate.
        bases: robot name -> BaseTrack, for the bases it drives.
        arms: robot name -> ArmTrack, for the arms it drives.
        object_xy: (n, 2) the object's planned position [m], or None.
    """

    name: str
    rate: float
    bases: dict[str, BaseTrack]
    arms: dict[str, ArmTrack]
    object_xy: np.ndarray | None = None

    @property
    def samples(self) -> int:
        tracks = [t.p for t in self.bases.values()] + [t.p for t in self.arms.values()]
        return len(tracks[0]) if tracks else 1

    @property
    def duration(self) -> float:
        return (self.samples - 1) / self.rate

    def check(self) -> Program:
        """Raise MissionError unless every track has the same number of finite samples."""
        n = self.samples
        for kind, tracks in (("base", self.bases), ("arm", self.arms)):
            for robot, track in tracks.items():
                for field, arr in zip(track._fields, track):
                    arr = np.asarray(arr)
                    if len(arr) != n:
                        raise MissionError(f"program {self.name}: {robot} {kind} {field} has {len(arr)} samples, "
                                           f"the program {n}")
                    if field != "gripper" and not np.isfinite(arr).all():
                        raise MissionError(f"program {self.name}: {robot} {kind} {field} holds non-finite values")
        if self.object_xy is not None and len(self.object_xy) != n:
            raise MissionError(f"program {self.name}: object_xy has {len(self.object_xy)} samples, the program {n}")
        return self


def index_at(program: Program, tau: float) -> tuple[int, int, float]:
    """Samples (k, k + 1) around program time ``tau`` [s] and the fraction between them."""
    n = program.samples
    x = min(max(tau * program.rate, 0.0), n - 1)
    k = min(int(x), n - 2) if n > 1 else 0
    return k, min(k + 1, n - 1), x - k


def hold_base(p: np.ndarray, n: int = 1) -> BaseTrack:
    """A base standing at ``p`` (2,) for ``n`` samples."""
    p = np.asarray(p, dtype=float)
    return BaseTrack(np.repeat(p[None], n, axis=0), np.zeros((n, 2)))
