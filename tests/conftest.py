"""Shared fixtures: the project's config folder and a writable user config tree."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


@pytest.fixture
def user_configs(tmp_path: Path) -> Path:
    """A copy of configs/ outside the repository, as a user would keep their own scenes and objects."""
    dst = tmp_path / "my_configs"
    shutil.copytree(CONFIGS, dst)
    return dst
