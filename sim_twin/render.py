"""Headless pictures of a replay: PyBullet's TinyRenderer (no display needed), a view from above of the whole map
beside a view at an angle that follows the object, written as an animated GIF."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.sim_twin.world import TwinWorld


class GifRecorder:
    """``on_frame(world, t)`` for :func:`cograsp.sim_twin.replay.replay`; ``save(path)`` writes the GIF.

    Args:
        width, height: pixels of each of the two views.
        fps: frames per second of the GIF (use the replay's ``frame_hz`` for real time).
    """

    def __init__(self, width: int = 360, height: int = 270, fps: float = 10.0):
        self.width, self.height, self.fps = width, height, fps
        self.frames: list[np.ndarray] = []

    def __call__(self, world: TwinWorld, t: float) -> None:
        top = self._view(world, *self._top_camera(world))
        angled = self._view(world, *self._angled_camera(world))
        self.frames.append(np.concatenate([top, angled], axis=1))

    def _top_camera(self, world: TwinWorld):
        lo, hi = world.situation.scene.lower, world.situation.scene.upper
        center = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0]
        span = max(hi[0] - lo[0], (hi[1] - lo[1]) * self.width / self.height)
        fov = 40.0
        dist = 0.5 * span / math.tan(math.radians(fov / 2)) * 1.05 * self.height / self.width
        view = world.p.computeViewMatrix([center[0], center[1], dist], center, [0, 1, 0])
        return view, fov

    def _angled_camera(self, world: TwinWorld):
        pos, _ = world.p.getBasePositionAndOrientation(world.object)
        view = world.p.computeViewMatrixFromYawPitchRoll(pos, 3.2, -30.0, -35.0, 0.0, 2)
        return view, 60.0

    def _view(self, world: TwinWorld, view, fov: float) -> np.ndarray:
        proj = world.p.computeProjectionMatrixFOV(fov, self.width / self.height, 0.05, 60.0)
        _, _, rgba, _, _ = world.p.getCameraImage(self.width, self.height, view, proj,
                                                  renderer=world.pb.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[:, :, :3]

    def save(self, path: str | Path) -> Path:
        """Write the frames as an animated GIF (atomically)."""
        from PIL import Image

        if not self.frames:
            raise ValueError("no frames recorded")
        images = [Image.fromarray(f) for f in self.frames]
        buf = io.BytesIO()
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:],
                       duration=int(round(1000.0 / self.fps)), loop=0)
        return atomic_write_bytes(path, buf.getvalue())
