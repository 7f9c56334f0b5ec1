"""NLP inputs of the NLP benchmark (bench/nlp.py): built by the planner's own stages
(``CooperativePlanner.nlp_problem``) and kept in one .npz file, so the NLP stage can be timed on the same inputs
later."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.planning.formation import PairFormation
from cograsp.runtime.planning.nlp import SegmentRegions
from cograsp.runtime.planning.nlp_stage import NlpProblem


def save_problems(path: Path, problems: dict[tuple[int, int], NlpProblem]) -> None:
    """Write problems to one .npz file (atomically)."""
    arrays: dict[str, np.ndarray] = {}
    for (i, j), p in problems.items():
        key = f"{i}_{j}"
        f = p.formation
        arrays[f"{key}/formation"] = np.concatenate([
            [f.i, f.j], f.p_object_grasp.ravel(), f.p_object_base.ravel(), f.formation_radius, [f.max_yaw_change],
            f.q0, f.base_box, f.reach, f.yaw_range, f.bearing_range.ravel()])
        arrays[f"{key}/warm"] = p.warm
        arrays[f"{key}/goal"] = np.array([*p.goal_xy, np.nan if p.goal_yaw is None else p.goal_yaw, p.seconds])
        arrays[f"{key}/M"] = np.array(len(p.segments))
        for k, seg in enumerate(p.segments):
            for name, (A, b) in (("r0", seg.robots[0]), ("r1", seg.robots[1]), ("o", seg.object)):
                arrays[f"{key}/{k}/{name}A"] = A
                arrays[f"{key}/{k}/{name}b"] = b
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(Path(path), buf.getvalue())


def load_problems(path: Path) -> dict[tuple[int, int], NlpProblem]:
    """Read what ``save_problems`` wrote."""
    data = np.load(Path(path))
    keys = sorted({name.split("/")[0] for name in data.files}, key=lambda s: tuple(int(v) for v in s.split("_")))
    out = {}
    for key in keys:
        v = data[f"{key}/formation"]
        formation = PairFormation(
            i=int(v[0]), j=int(v[1]), p_object_grasp=v[2:6].reshape(2, 2), p_object_base=v[6:10].reshape(2, 2),
            formation_radius=v[10:12].copy(), max_yaw_change=float(v[12]), q0=v[13:20].copy(),
            base_box=v[20:22].copy(), reach=(float(v[22]), float(v[23])),
            **({} if len(v) < 30 else {"yaw_range": (float(v[24]), float(v[25])),
                                       "bearing_range": v[26:30].reshape(2, 2).copy()}))
        segments = []
        for k in range(int(data[f"{key}/M"])):
            r0, r1, o = ((data[f"{key}/{k}/{name}A"], data[f"{key}/{k}/{name}b"]) for name in ("r0", "r1", "o"))
            segments.append(SegmentRegions((r0, r1), o))
        goal = data[f"{key}/goal"]
        goal_yaw = None if np.isnan(goal[2]) else float(goal[2])
        i, j = (int(s) for s in key.split("_"))
        out[(i, j)] = NlpProblem(formation, segments, data[f"{key}/warm"], (float(goal[0]), float(goal[1])),
                                 goal_yaw, float(goal[3]))
    return out
