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


@pytest.fixture(autouse=True, scope="session")
def _isolated_region_cache(tmp_path_factory):
    """Planner regions go to a fresh cache for the test session, never to the user's ~/.cache."""
    import os

    old = os.environ.get("COGRASP_CACHE")
    os.environ["COGRASP_CACHE"] = str(tmp_path_factory.mktemp("cograsp-cache"))
    yield
    if old is None:
        os.environ.pop("COGRASP_CACHE", None)
    else:
        os.environ["COGRASP_CACHE"] = old
