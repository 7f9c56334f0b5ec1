"""One situation as the CE model sees it (paper Phi = (M, V, G)), plus pair labels when they are known.

The same type feeds training (learning/ builds it from dataset shards), evaluation and the onboard ranker, so all
three see identical inputs. Torch-free.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cograsp.runtime.geometry.raster import OccupancyRaster

LABEL_FEASIBLE = 1
LABEL_INFEASIBLE = 0
LABEL_UNKNOWN = -1


@dataclass(frozen=True, eq=False)
class SituationSample:
    """Attributes:
        raster: the scene's occupancy raster (walls and tables), world frame.
        p_world_vertices: (n, 2) object polygon at the start pose [m].
        configs: (m, 4) grasp configurations G = (x_r, y_r, x_g, y_g) [m], world frame.
        p_world_goal: (2,) goal of the object frame [m].
        labels: (m, m) int8, symmetric: 1 feasible, 0 infeasible, -1 unknown (diagonal -1); None when unlabelled.
        meta: free-form facts (situation name, scene, object, table, yaw, hash) for reports.
    """

    raster: OccupancyRaster
    p_world_vertices: np.ndarray
    configs: np.ndarray
    p_world_goal: np.ndarray
    labels: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def m(self) -> int:
        return len(self.configs)

    @property
    def n_feasible_pairs(self) -> int:
        """Unordered feasible pairs (0 when unlabelled)."""
        return 0 if self.labels is None else int(np.count_nonzero(np.triu(self.labels == LABEL_FEASIBLE, 1)))

    @property
    def solvable(self) -> bool:
        return self.n_feasible_pairs > 0


def labels_from_pairs(m: int, pairs: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(m, m) int8 symmetric label matrix from unordered pairs (P, 2) and their labels (P,) (1/0/-1)."""
    labels = np.full((m, m), LABEL_UNKNOWN, dtype=np.int8)
    pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
    values = np.asarray(values, dtype=np.int8).reshape(-1)
    labels[pairs[:, 0], pairs[:, 1]] = values
    labels[pairs[:, 1], pairs[:, 0]] = values
    np.fill_diagonal(labels, LABEL_UNKNOWN)
    return labels


def sample_from_situation(situation, candidates=None, labels: np.ndarray | None = None) -> SituationSample:
    """The sample of a :class:`~cograsp.runtime.scene.situation.Situation` (candidates sampled when not given)."""
    if candidates is None:
        from cograsp.runtime.grasping.candidates import sample_grasp_candidates

        candidates = sample_grasp_candidates(situation)
    meta = {"situation": situation.name, "scene": situation.scene.name, "object": situation.object.name,
            "table": situation.start_table, "yaw": float(situation.T_world_object_start.yaw),
            "hash": situation.content_hash()}
    return SituationSample(situation.geometry.raster, situation.object_outline_start, np.asarray(candidates.configs),
                           np.asarray(situation.p_world_goal, dtype=float), labels, meta)
