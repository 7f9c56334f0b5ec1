"""The NLP's warm start: the prefilter's chain of cells, resampled and pushed away from obstacles.

The chain runs through cell centres and may graze walls (cells are only *possible*). Here the object poses are
moved, a few millimetres at a time, to where the formation has more room: each waypoint tries small steps in
(x, y, yaw) and keeps the one that best raises the formation's clearance (object from walls, both nominal bases
from obstacles) while staying near the midpoint of its neighbours. The bases ride along at their nominal places.
"""

from __future__ import annotations

import math

import numpy as np

from cograsp.runtime.planning.formation import PairFormation
from cograsp.runtime.planning.prefilter import FormationGrid, configurations_along, object_sample_points, turning_radius

RESAMPLE_STEP = 0.05                 # [m] between waypoints (yaw counts as its arc at the object's radius)
RELAX_ITERATIONS = 25
RELAX_STEPS = (0.02, 0.02, math.radians(2.0))
RELAX_POINT_SPACING = 0.06           # [m] object boundary points whose clearance the relaxation raises
CLEARANCE_CAP = 0.15                 # [m] more room than this earns nothing
SMOOTHNESS = 2.0                     # weight of the pull towards the neighbours' midpoint [1/m]
YAW_WINDOW_MARGIN = 0.01             # [rad] the corridor stays this far inside the formation's yaw window
GROUP_CELL = 0.4                     # [m] object points grouped by cells this big (object frame) ...
GROUP_SLACK = 1e-9                   # [m] ... and a group's bound kept this far from rounding


def resample(path: np.ndarray, rho: float, step: float = RESAMPLE_STEP) -> np.ndarray:
    """(n', 7) path with waypoints about ``step`` apart in (x, y, rho * yaw) of the object."""
    key = np.column_stack([path[:, 4:6], rho * path[:, 6]])
    seg = np.linalg.norm(np.diff(key, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return path[[0, -1]]
    n = max(2, int(math.ceil(s[-1] / step)) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, path[:, d]) for d in range(path.shape[1])])


class CorridorRelaxer:
    """Clearance of the formation at object poses, and the relaxation of a corridor."""

    def __init__(self, grid: FormationGrid):
        from cograsp.runtime.planning.fields import DistanceField, wall_clearance_field

        self.grid = grid
        situation = grid.situation
        self.object_field = wall_clearance_field(situation.scene, situation.object.underside_height)
        # the object's clearance from the walls is reached on its boundary (inside a wall it is 0 either way)
        self.points = object_sample_points(situation, RELAX_POINT_SPACING, interior=False)
        # signed base room: clearance in free space minus the distance to free space, one field when the two
        # share their cells (the same values as two lookups)
        room, away = grid.base_clearance, grid.base_field
        self.base_room = None
        if (room.values.shape == away.values.shape and room.resolution == away.resolution
                and np.array_equal(room.origin, away.origin)):
            self.base_room = DistanceField(room.values - away.values, room.origin, room.resolution,
                                           room.outside - away.outside)
        self._groups = _point_groups(self.points, GROUP_CELL)
        self._reach = float(np.hypot(self.points[:, 0], self.points[:, 1]).max())

    def _object_clearance(self, poses: np.ndarray, c: np.ndarray, s: np.ndarray, cap: float | None) -> np.ndarray:
        """(n,) [m] the object's clearance from the walls at poses (n, 3): the least field value over its points;
        ``cap``: values at or above ``cap`` may come out as +inf instead (``min(value, cap)`` is exact).

        The field is a distance transform, so its lookups are 1-Lipschitz up to ``error`` (nearest cell at each
        end): a group of points within ``r`` of its centre all read at least ``cap`` when the centre reads more
        than ``cap + r + error``; their lookups are skipped. (A point off the grid reads 0, but the grid's frame is
        wall, so a centre that near it reads less than ``r + error`` and its group is looked up.) ``c``, ``s``
        (n, 1): the poses' cos and sin of yaw."""
        if cap is None:
            px, py = self.points[None, :, 0], self.points[None, :, 1]
            x = (c * px - s * py) + poses[:, 0, None]
            y = (s * px + c * py) + poses[:, 1, None]
            return self.object_field.lookup_xy(x, y).min(axis=1)
        field = self.object_field
        bound = cap + field.error + GROUP_SLACK
        out = np.full(len(poses), np.inf)
        # the whole object first (its origin within ``reach`` of every point), then groups of points
        todo = np.flatnonzero(field.lookup_xy(poses[:, 0], poses[:, 1]) <= bound + self._reach)
        if not len(todo):
            return out
        c, s, x0, y0 = c[todo], s[todo], poses[todo, 0, None], poses[todo, 1, None]
        centres, radii, px, py = self._groups
        gx = (c * centres[None, :, 0] - s * centres[None, :, 1]) + x0
        gy = (s * centres[None, :, 0] + c * centres[None, :, 1]) + y0
        pose, group = np.nonzero(field.lookup_xy(gx, gy) <= bound + radii[None, :])   # (n, groups)
        groups = np.full((len(todo), len(radii)), np.inf)
        if len(pose):
            # px, py (groups, k): a group's points, its own repeated to one length (the same minimum)
            qx, qy, cp, sp = px[group], py[group], c[pose], s[pose]
            x = (cp * qx - sp * qy) + x0[pose]
            y = (sp * qx + cp * qy) + y0[pose]
            groups[pose, group] = field.lookup_xy(x, y).min(axis=1)
        out[todo] = groups.min(axis=1)
        return out

    def clearance(self, formation: PairFormation, poses: np.ndarray, cap: float | None = None) -> np.ndarray:
        """(n,) [m] smallest of: the object's clearance from the walls, each nominal base's clearance; with ``cap``,
        that value's minimum with ``cap`` [m] (the same numbers, with fewer lookups)."""
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        clear = self._object_clearance(poses, c, s, cap)
        for k in range(2):
            bx, by = formation.p_object_base[k]
            nx, ny = (c[:, 0] * bx - s[:, 0] * by) + poses[:, 0], (s[:, 0] * bx + c[:, 0] * by) + poses[:, 1]
            # signed: how far the base could stay from obstacles within its formation radius of the nominal place
            if self.base_room is not None:
                signed = self.base_room.lookup_xy(nx, ny)
            else:
                signed = self.grid.base_clearance.lookup_xy(nx, ny) - self.grid.base_field.lookup_xy(nx, ny)
            clear = np.minimum(clear, signed + formation.formation_radius[k])
        return clear if cap is None else np.minimum(clear, cap)

    def relax(self, formation: PairFormation, path: np.ndarray) -> np.ndarray:
        """(n, 7) relaxed corridor from the prefilter's chain (n0, 7); start and goal stay where they are."""
        rho = turning_radius(self.grid.situation, formation)
        path = resample(path, rho)
        poses = path[:, 4:7].copy()
        if len(poses) <= 2:
            return configurations_along(formation, poses[:, :2], poses[:, 2])
        steps = np.array([[dx, dy, dt] for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dt in (-1, 0, 1)],
                         dtype=float) * RELAX_STEPS
        stay = 13  # the zero step
        scale = np.array([1.0, 1.0, rho])
        fixed_yaw_goal = self.grid.situation.goal_yaw is not None
        lo, hi = formation.yaw_range
        yaw_range = None
        if not formation.turns_freely:
            # cells reach half a layer past the window, and a cubic through poses on its edge overshoots it
            yaw_range = (formation.q0[6] + lo + min(YAW_WINDOW_MARGIN, -0.5 * lo),
                         formation.q0[6] + hi - min(YAW_WINDOW_MARGIN, 0.5 * hi))
            last = len(poses) - 1 if self.grid.situation.goal_yaw is not None else len(poses)
            poses[1:last, 2] = np.clip(poses[1:last, 2], *yaw_range)
        active = np.ones(len(poses) - 2, dtype=bool)
        # a waypoint's trials depend on its own pose only: their clearance is kept until the waypoint moves
        known = np.zeros(len(poses) - 2, dtype=bool)
        trial_clear = np.empty((len(poses) - 2, len(steps)))
        for _ in range(RELAX_ITERATIONS):
            # only waypoints that moved, or whose neighbours moved, can still improve
            idx = np.flatnonzero(active)
            if not len(idx):
                break
            inner = poses[idx + 1]
            mid = 0.5 * (poses[idx] + poses[idx + 2])
            trials = inner[:, None, :] + steps[None, :, :]             # (k, 27, 3)
            if yaw_range is not None:
                trials[..., 2] = np.clip(trials[..., 2], *yaw_range)
            new = ~known[idx]
            if new.any():
                fresh = trials[new]
                trial_clear[idx[new]] = self.clearance(formation, fresh.reshape(-1, 3),
                                                       CLEARANCE_CAP).reshape(fresh.shape[:2])
                known[idx[new]] = True
            clear = trial_clear[idx]
            pull = np.linalg.norm((trials - mid[:, None, :]) * scale, axis=2)
            score = clear - SMOOTHNESS * pull**2
            best = np.argmax(score, axis=1)
            best = np.where(score[np.arange(len(idx)), best] > score[:, stay] + 1e-9, best, stay)
            poses[idx + 1] = trials[np.arange(len(idx)), best]
            moved = np.zeros(len(active) + 2, dtype=bool)
            moved[idx + 1] = best != stay
            known[idx[best != stay]] = False
            active = (moved[:-2] | moved[1:-1] | moved[2:])
        if not fixed_yaw_goal:
            # a free goal yaw: let the last pose turn as its neighbour does
            poses[-1, 2] = poses[-2, 2]
        return configurations_along(formation, poses[:, :2], poses[:, 2])


def _point_groups(points: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The points (k, 2) grouped by square cells of ``cell`` [m]: (centres (g, 2), radii (g,) [m]: the farthest
    member from its centre, x and y (g, n) of the members, each group's own repeated to the largest group's
    size)."""
    keys = np.floor(points / cell).astype(np.int64)
    _, group = np.unique(keys, axis=0, return_inverse=True)
    group = group.ravel()
    n = np.bincount(group).max()
    centres, radii, members = [], [], []
    for g in range(group.max() + 1):
        idx = np.flatnonzero(group == g)
        centre = 0.5 * (points[idx].min(axis=0) + points[idx].max(axis=0))
        centres.append(centre)
        radii.append(float(np.hypot(*(points[idx] - centre).T).max()))
        members.append(np.resize(idx, n))
    members = np.array(members)
    return np.array(centres), np.array(radii), points[members, 0], points[members, 1]
