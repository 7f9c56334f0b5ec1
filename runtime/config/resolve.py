"""Where a named config lives.

A name (``scene: lab``) resolves first in the sibling folder of the file that names it (a task in
``some/dir/tasks/`` finds ``some/dir/scenes/lab.yaml``), then in the project's ``configs/`` (or the folder in
``$COGRASP_CONFIGS``), so users can keep their own scenes and objects outside the repository.
"""

from __future__ import annotations

import os
from pathlib import Path

from cograsp.runtime.config.reader import Where

KINDS = ("objects", "robots", "scenes", "tasks", "datasets", "model", "deploy", "mission")


def project_configs_dir() -> Path:
    """The configs/ folder shipped with cograsp (override with ``$COGRASP_CONFIGS``)."""
    env = os.environ.get("COGRASP_CONFIGS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "configs"


def search_dirs(kind: str, referrer: str | Path | None) -> list[Path]:
    """Folders searched for a config of ``kind`` named from the file ``referrer``, in order."""
    dirs: list[Path] = []
    if referrer is not None:
        dirs.append(Path(referrer).resolve().parent.parent / kind)
    project = (project_configs_dir() / kind).resolve()
    if project not in dirs:
        dirs.append(project)
    return dirs


def available(kind: str, referrer: str | Path | None = None) -> list[str]:
    """Names of every config of ``kind`` visible from ``referrer``."""
    names: set[str] = set()
    for d in search_dirs(kind, referrer):
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.yaml"))
    return sorted(names)


def resolve_name(kind: str, name: str, where: Where, key: str) -> Path:
    """Path of the config ``name`` of ``kind`` named by field ``key`` of ``where``; a clear error if none."""
    if "/" in name or name.endswith(".yaml"):
        # an explicit path, relative to the file that names it
        base = Path(where.source).resolve().parent if where.source else Path.cwd()
        path = (base / name).resolve()
        if path.is_file():
            return path
        raise where.error(f"file {name!r} not found (looked at {path})", key)
    for d in search_dirs(kind, where.source):
        path = d / f"{name}.yaml"
        if path.is_file():
            return path
    names = available(kind, where.source)
    looked = ", ".join(str(d) for d in search_dirs(kind, where.source))
    raise where.error(
        f"unknown {kind[:-1] if kind.endswith('s') else kind} {name!r} (available: {', '.join(names) or 'none'};"
        f" looked in {looked})",
        key,
    )
