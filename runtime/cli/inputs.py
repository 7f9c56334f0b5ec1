"""What a CLI argument names: a task (one situation) or a scene (a map alone)."""

from __future__ import annotations

from pathlib import Path

from cograsp.runtime.config.reader import load_yaml
from cograsp.runtime.config.scenes import SceneConfig, parse_scene
from cograsp.runtime.errors import ConfigError
from cograsp.runtime.scene.situation import Situation
from cograsp.runtime.scene.tasks import parse_task


def load_task_or_scene(path: str | Path) -> Situation | SceneConfig:
    """A task file gives its situation; a scene file (it has ``bounds``) gives the scene."""
    data = load_yaml(path)
    if "bounds" in data:
        return parse_scene(data, path)
    if "scene" in data:
        return parse_task(data, path).situation
    raise ConfigError(path, "", "is neither a task (keys scene, object, start, goal) nor a scene (keys name, bounds,"
                      " ...)")
