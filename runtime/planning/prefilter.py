"""A sound, cheap necessary condition for a grasp pair: can the formation reach the goal at all?

The formation's state is the object pose (x, y, yaw); the bases follow it within their formation radii (6d). We
grid that space (``CELL_XY`` x ``CELL_YAW`` cells, yaw measured from the start yaw) and mark a cell *possible*
unless every pose in it is certainly infeasible:

* the object: some point of it lies deeper inside a wall (or outside the map) than any pose of the cell can move
  that point;
* a robot: its nominal place (``x_o + R(yaw) p_object_base``) is farther from the bases' free space than its
  formation radius plus the cell's motion of that place.

Both tests use distance fields with their lookup error subtracted, so a feasible trajectory's object path runs
through possible cells only, and consecutive cells along it touch (26-neighbourhood). No such chain of possible
cells from the start cell to a goal cell therefore proves the pair infeasible; the chain, when there is one, is the
NLP's warm start. Yaw wraps around only when the pair may turn the object by a full turn.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import NamedTuple

import numpy as np
from scipy.ndimage import label
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from cograsp.runtime.geometry.polygon import points_in_polygon
from cograsp.runtime.geometry.transforms import rotate_points
from cograsp.runtime.planning.fields import (
    FIELD_RESOLUTION,
    DistanceField,
    any_above_on_grid,
    base_clearance,
    base_free_distance,
    lookup_on_grid,
    wall_clearance_field,
    wall_depth,
)
from cograsp.runtime.planning.formation import PairFormation
from cograsp.runtime.scene.situation import Situation

try:  # connected-components-3d: the same components as scipy.ndimage.label, about 6x cheaper on these grids
    import cc3d
except ImportError:  # pragma: no cover - the fallback gives the same components
    cc3d = None

CELL_XY = 0.1                   # [m]
CELL_YAW = math.radians(10.0)   # [rad]
OBJECT_SAMPLE_SPACING = 0.04    # [m] spacing of the object points tested against the walls
LIKELY_SHIFT = 0.7              # warm path: bases at most this fraction of their formation radius from free space
CLEARANCE_WANTED = 0.15         # [m] the warm path keeps this much room where it can
CLEARANCE_PENALTY = 10.0        # cost factor of a step with no room at all
_NEIGHBOURS = np.ones((3, 3, 3), dtype=bool)


class PrefilterResult(NamedTuple):
    """Attributes:
        possible: False only if no trajectory can exist.
        reason: why not (``no_corridor``, ``goal_yaw_outside_window``), "" if possible.
        detail: a sentence for people.
        warm_path: (n, 7) configurations along a chain of possible cells from start to goal, when possible.
    """

    possible: bool
    reason: str
    detail: str
    warm_path: np.ndarray | None


def object_sample_points(situation: Situation, spacing: float = OBJECT_SAMPLE_SPACING,
                         interior: bool = True) -> np.ndarray:
    """(k, 2) points of the object (object frame): its boundary every ``spacing`` and (``interior``) an interior
    grid."""
    poly = situation.object.polygon
    pts = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing)))
        t = np.arange(n)[:, None] / n
        pts.append(a + t * (b - a))
    if not interior:
        return np.concatenate(pts)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    g = np.stack(np.meshgrid(np.arange(lo[0], hi[0], 2.5 * spacing), np.arange(lo[1], hi[1], 2.5 * spacing)),
                 -1).reshape(-1, 2)
    pts.append(g[points_in_polygon(poly, g)])
    return np.concatenate(pts)


class FormationGrid:
    """The per-situation part of the prefilter: cells, and which cells the object alone rules out."""

    def __init__(self, situation: Situation, cell_xy: float = CELL_XY, cell_yaw: float = CELL_YAW,
                 field_resolution: float = FIELD_RESOLUTION, object_spacing: float = OBJECT_SAMPLE_SPACING):
        self.situation = situation
        self.object_spacing = float(object_spacing)
        self.cell_xy, self.cell_yaw = float(cell_xy), float(cell_yaw)
        self.field_resolution = float(field_resolution)
        sc = situation.scene
        self.nx = int(math.ceil((sc.upper[0] - sc.lower[0]) / self.cell_xy))
        self.ny = int(math.ceil((sc.upper[1] - sc.lower[1]) / self.cell_xy))
        xs = sc.lower[0] + (np.arange(self.nx) + 0.5) * self.cell_xy
        ys = sc.lower[1] + (np.arange(self.ny) + 0.5) * self.cell_xy
        gx, gy = np.meshgrid(xs, ys)
        self.centers = np.stack([gx, gy], axis=-1)  # (ny, nx, 2)
        self.n_half = int(round(math.pi / self.cell_yaw))  # layers l = -n_half .. n_half - 1 cover a full turn
        self.yaw0 = situation.T_world_object_start.yaw
        self.cell_reach = self.cell_xy / math.sqrt(2.0)  # [m] farthest a cell centre is from a point of its cell
        # object layers, filled on first use (object_possible_layers)
        self._object_layers = np.zeros((2 * self.n_half, self.ny, self.nx), dtype=bool)
        self._object_done = np.zeros(2 * self.n_half, dtype=bool)
        # the object's wall clearance per layer, likewise (object_clearance_layers)
        self._clearance_layers = np.zeros((2 * self.n_half, self.ny, self.nx))
        self._clearance_done = np.zeros(2 * self.n_half, dtype=bool)
        # the components of the last pair checked, by its formation object
        self._last_labels: tuple[PairFormation, np.ndarray] | None = None

    @cached_property
    def base_field(self) -> DistanceField:
        return base_free_distance(self.situation.scene, self.field_resolution)

    @cached_property
    def wall_field(self) -> DistanceField:
        return wall_depth(self.situation.scene, self.situation.object.underside_height, self.field_resolution)

    @property
    def object_possible(self) -> np.ndarray:
        """(L, ny, nx) bool over a full turn: False where the object certainly hits a wall."""
        return self.object_possible_layers(np.arange(2 * self.n_half))

    def object_possible_layers(self, index: np.ndarray) -> np.ndarray:
        """(len(index), ny, nx) bool for layer indices ``index`` (0 .. L - 1; layer l has yaw
        ``yaw0 + (l - n_half) cell_yaw``), each computed on first use: pairs with a small yaw window need few."""
        index = np.asarray(index, dtype=np.int64)
        todo = index[~self._object_done[index]]
        if len(todo):
            pts = self._object_points
            rho = np.linalg.norm(pts, axis=1)
            # a point moves at most this far between the cell centre pose and any pose in the cell
            slack = self.cell_reach + rho * (self.cell_yaw / 2) + self.wall_field.error
            for k in np.unique(todo):
                too_deep = any_above_on_grid(self.wall_field, self.centers[0, 0], self.cell_xy, (self.ny, self.nx),
                                             self._object_offsets(pts, k), slack)
                self._object_layers[k] = ~too_deep
                self._object_done[k] = True
        return self._object_layers[index]

    @cached_property
    def _object_points(self) -> np.ndarray:
        """Object points tested against the walls: fewer points only weaken the test, so it stays sound."""
        return object_sample_points(self.situation, self.object_spacing)

    @cached_property
    def _clearance_points(self) -> np.ndarray:
        return object_sample_points(self.situation)

    @cached_property
    def _wall_clearance(self) -> DistanceField:
        return wall_clearance_field(self.situation.scene, self.situation.object.underside_height)

    def object_clearance_layers(self, index: np.ndarray) -> np.ndarray:
        """(len(index), ny, nx) [m]: the object's clearance from the walls at the cell's centre pose (0 in
        collision) for layer indices ``index``, each computed on first use: the warm path prefers cells with room
        to spare."""
        index = np.asarray(index, dtype=np.int64)
        for k in np.unique(index[~self._clearance_done[index]]):
            clear = self._object_lookup(self._wall_clearance, self._clearance_points, k)
            self._clearance_layers[k] = clear.min(axis=0)
            self._clearance_done[k] = True
        return self._clearance_layers[index]

    def _object_lookup(self, field: DistanceField, points: np.ndarray, k: int) -> np.ndarray:
        """(len(points), ny, nx): ``field`` at object points ``points`` (object frame) with the object at every
        cell centre of layer index ``k`` (yaw ``yaw0 + (k - n_half) cell_yaw``)."""
        return lookup_on_grid(field, self.centers[0, 0], self.cell_xy, (self.ny, self.nx),
                              self._object_offsets(points, k))

    def _object_offsets(self, points: np.ndarray, k: int) -> np.ndarray:
        """(len(points), 2) [m]: object points (object frame) turned to the yaw of layer index ``k``."""
        yaw = self.yaw0 + (k - self.n_half) * self.cell_yaw
        c, s = math.cos(yaw), math.sin(yaw)
        return points @ np.array([[c, s], [-s, c]])

    @cached_property
    def base_clearance(self) -> DistanceField:
        return base_clearance(self.situation.scene)

    def robot_clearance(self, formation: PairFormation, robot: int, layers: np.ndarray) -> np.ndarray:
        """(len(layers), ny, nx) [m]: clearance of robot ``robot``'s nominal place at the cell centres."""
        return self._at_nominal_places(self.base_clearance, formation, robot, layers)

    def _at_nominal_places(self, field: DistanceField, formation: PairFormation, robot: int,
                           layers: np.ndarray) -> np.ndarray:
        """(len(layers), ny, nx): ``field`` at robot ``robot``'s nominal place ``x_o + R(yaw) p_object_base``
        with the object at each cell centre of each layer."""
        offsets = rotate_points(formation.p_object_base[robot][None, :], self.yaw0 + layers * self.cell_yaw)[:, 0]
        return lookup_on_grid(field, self.centers[0, 0], self.cell_xy, (self.ny, self.nx), offsets)

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        sc = self.situation.scene
        col = min(self.nx - 1, max(0, int((x - sc.lower[0]) // self.cell_xy)))
        row = min(self.ny - 1, max(0, int((y - sc.lower[1]) // self.cell_xy)))
        return row, col

    def robot_possible(self, formation: PairFormation, robot: int, layers: np.ndarray) -> np.ndarray:
        """(len(layers), ny, nx) bool: False where robot ``robot``'s nominal place is certainly too far from free
        base space."""
        p_b = formation.p_object_base[robot]
        slack = (formation.formation_radius[robot] + self.cell_reach + np.linalg.norm(p_b) * (self.cell_yaw / 2)
                 + self.base_field.error)
        return self._at_nominal_places(self.base_field, formation, robot, layers) <= slack

    def check(self, formation: PairFormation, want_path: bool = True) -> PrefilterResult:
        """The prefilter for one pair (see the module docstring)."""
        situation = self.situation
        lo, hi = formation.yaw_range
        full_turn = formation.turns_freely
        # a layer is kept when its cell (+-half a layer) meets the range: sound
        n_lo = min(self.n_half, int(math.floor(-lo / self.cell_yaw + 0.5)))
        n_hi = min(self.n_half - 1, int(math.floor(hi / self.cell_yaw + 0.5)))
        layers = np.arange(-self.n_half, self.n_half) if full_turn else np.arange(-n_lo, n_hi + 1)
        if situation.goal_yaw is not None:
            dyaw = (situation.goal_yaw - self.yaw0 + math.pi) % (2 * math.pi) - math.pi
            if not full_turn and not lo - self.cell_yaw / 2 <= dyaw <= hi + self.cell_yaw / 2:
                return PrefilterResult(False, "goal_yaw_outside_window",
                                       f"goal yaw needs a turn of {dyaw:.2f} rad; the pair allows"
                                       f" [{lo:.2f}, {hi:.2f}]", None)
        start_layer = int(np.flatnonzero(layers == 0)[0])
        r0, c0 = self.cell_of(formation.q0[4], formation.q0[5])
        if self._last_labels is not None and self._last_labels[0] is formation:
            labels = self._last_labels[1]  # the same pair again (first without, then with the warm path)
        else:
            possible = self.object_possible_layers(layers + self.n_half)
            for robot in range(2):
                possible = possible & self.robot_possible(formation, robot, layers)
            possible[start_layer, r0, c0] = True  # the start is feasible by construction
            labels = _components(possible)
            if full_turn:
                labels = _merge_wrapped_labels(labels)
            self._last_labels = (formation, labels)
        start_label = labels[start_layer, r0, c0]
        gr, gc = self.cell_of(*situation.p_world_goal)
        goal_layers = self._goal_layers(layers)
        goal_labels = labels[goal_layers, gr, gc]
        if not np.any(goal_labels == start_label):
            reach = labels == start_label
            rows, cols = np.nonzero(reach.any(axis=0))
            d = np.hypot(self.centers[rows, cols, 0] - situation.p_world_goal[0],
                         self.centers[rows, cols, 1] - situation.p_world_goal[1])
            k = int(np.argmin(d))
            return PrefilterResult(False, "no_corridor",
                                   f"the formation cannot get closer than {d[k]:.2f} m to the goal (stuck near"
                                   f" x={self.centers[rows[k], cols[k], 0]:.1f},"
                                   f" y={self.centers[rows[k], cols[k], 1]:.1f})",
                                   None)
        if want_path:
            clearance = self.object_clearance_layers(layers + self.n_half)
            for robot in range(2):
                clearance = np.minimum(clearance, self.robot_clearance(formation, robot, layers))
            mask = self._likely_cells(formation, layers, labels == start_label, full_turn,
                                      (start_layer, r0, c0), goal_layers, (gr, gc))
            path = self._path(formation, mask, clearance, layers, (start_layer, r0, c0), goal_layers, (gr, gc),
                              full_turn)
        else:
            path = None
        return PrefilterResult(True, "", "", path)

    def _likely_cells(self, formation, layers, possible, full_turn, start, goal_layers, goal_rc) -> np.ndarray:
        """The cells the warm path should use: where the object at the cell centre is clear of the walls and each
        nominal base is within ``LIKELY_SHIFT`` of its formation radius from free space, if those cells still join
        start and goal; otherwise all possible cells."""
        likely = possible & (self.object_clearance_layers(layers + self.n_half) > 0)
        for robot in range(2):
            shift = self._at_nominal_places(self.base_field, formation, robot, layers)
            likely &= shift <= LIKELY_SHIFT * formation.formation_radius[robot]
        likely[start] = True
        labels = _components(likely)
        if full_turn:
            labels = _merge_wrapped_labels(labels)
        if labels[start] > 0 and np.any(labels[goal_layers, goal_rc[0], goal_rc[1]] == labels[start]):
            return labels == labels[start]
        return possible

    def _goal_layers(self, layers: np.ndarray) -> np.ndarray:
        goal_yaw = self.situation.goal_yaw
        if goal_yaw is None:
            return np.arange(len(layers))
        dyaw = (goal_yaw - self.yaw0 + math.pi) % (2 * math.pi) - math.pi
        return np.array([int(np.argmin(np.abs(layers * self.cell_yaw - dyaw)))])

    def _path(self, formation, mask, clearance, layers, start, goal_layers, goal_rc, full_turn) -> np.ndarray:
        """Shortest chain of cells in ``mask`` from ``start`` to a goal cell, as (n, 7) configurations; a step
        costs up to ``1 + CLEARANCE_PENALTY`` times its length where the formation's ``clearance`` [m] at the cell
        centre falls short of ``CLEARANCE_WANTED``."""
        idx = np.flatnonzero(mask.ravel())
        L, ny, nx = mask.shape
        lookup = np.full(mask.size, -1, dtype=np.int64)
        lookup[idx] = np.arange(len(idx))
        l, r, c = np.unravel_index(idx, mask.shape)
        shortfall = np.clip(1.0 - clearance.ravel()[idx] / CLEARANCE_WANTED, 0.0, 1.0)
        node_cost = 1.0 + CLEARANCE_PENALTY * shortfall
        rho = turning_radius(self.situation, formation)  # [m] makes a yaw step comparable to a step in x, y
        # node ids on the grid padded by one cell on every side (-1: no node), the yaw layers wrapped around
        # for a full turn: a neighbour's id is one lookup at a fixed offset from the cell's padded index
        padded = np.full((L + 2, ny + 2, nx + 2), -1, dtype=np.int64)
        padded[1:-1, 1:-1, 1:-1] = lookup.reshape(L, ny, nx)
        if full_turn:
            padded[0], padded[-1] = padded[-2], padded[1]
        padded = padded.ravel()
        at = np.ravel_multi_index((l + 1, r + 1, c + 1), (L + 2, ny + 2, nx + 2))
        # each undirected edge once: the 13 neighbour offsets after (0, 0, 0), in the order that sorts a row's
        # neighbours by id; the rows come out as the canonical CSR (sorted indices) that coo_matrix.tocsr gives
        ahead = [(dl, dr, dc) for dl in (-1, 0, 1) for dr in (-1, 0, 1) for dc in (-1, 0, 1)
                 if (dl, dr, dc) > (0, 0, 0)]
        shift = np.array([(dl * (ny + 2) + dr) * (nx + 2) + dc for dl, dr, dc in ahead])
        half_step = np.array([math.sqrt((dr * self.cell_xy) ** 2 + (dc * self.cell_xy) ** 2
                                        + (dl * self.cell_yaw * rho) ** 2) for dl, dr, dc in ahead]) * 0.5
        nb = padded[at[:, None] + shift[None, :]]                                     # (nodes, 13)
        if full_turn:  # the last layer: its 9 offsets into the next layer (the first) have the smaller ids
            last = l == L - 1
            nb[last] = np.roll(nb[last], -4, axis=1)   # after its 4 offsets within the layer
            half_step = np.where(last[:, None], np.roll(half_step, -4), half_step[None, :])
        good = nb >= 0
        w = (half_step * (node_cost[:, None] + node_cost[nb]))[good]
        indptr = np.zeros(len(idx) + 1, dtype=np.int32)
        np.cumsum(good.sum(axis=1), out=indptr[1:])
        graph = csr_matrix((w, nb[good].astype(np.int32), indptr), shape=(len(idx), len(idx)))
        s_node = lookup[np.ravel_multi_index(start, mask.shape)]
        dist, pred = dijkstra(graph, directed=False, indices=s_node, return_predecessors=True)
        goals = lookup[np.ravel_multi_index((goal_layers, np.full(len(goal_layers), goal_rc[0]),
                                             np.full(len(goal_layers), goal_rc[1])), mask.shape)]
        goals = goals[goals >= 0]
        g_node = goals[int(np.argmin(dist[goals]))]
        chain = [g_node]
        while chain[-1] != s_node:
            chain.append(pred[chain[-1]])
        chain = np.array(chain[::-1])
        yaw_steps = layers[l[chain]].astype(float)
        if full_turn:  # unwrap the layer index along the chain
            yaw_steps = np.concatenate([[yaw_steps[0]], yaw_steps[0] + np.cumsum(
                (np.diff(yaw_steps) + L / 2) % L - L / 2)])
        xy = self.centers[r[chain], c[chain]]
        yaw = self.yaw0 + yaw_steps * self.cell_yaw
        xy[0] = formation.q0[4:6]
        xy[-1] = self.situation.p_world_goal
        return configurations_along(formation, xy, yaw)


def turning_radius(situation: Situation, formation: PairFormation) -> float:
    """[m] the farthest a base or object point is from the object frame: turning by dyaw moves it rho * dyaw."""
    return max(0.2, float(np.linalg.norm(situation.object.polygon, axis=1).max()),
               float(np.linalg.norm(formation.p_object_base, axis=1).max()))


def configurations_along(formation: PairFormation, p_world_object: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(n, 7) configurations with both bases at their nominal places for object poses (n, 2), (n,)."""
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.empty((len(yaw), 7))
    for k in range(2):
        pb = formation.p_object_base[k]
        out[:, 2 * k] = p_world_object[:, 0] + c * pb[0] - s * pb[1]
        out[:, 2 * k + 1] = p_world_object[:, 1] + s * pb[0] + c * pb[1]
    out[:, 4:6] = p_world_object
    out[:, 6] = yaw
    return out


def _components(mask: np.ndarray) -> np.ndarray:
    """Labels (the shape of ``mask`` (L, ny, nx) bool): 0 outside ``mask``, one positive label per
    26-connected component of it. Only which cells share a component is used, never the label values."""
    if cc3d is not None:
        return cc3d.connected_components(mask, connectivity=26)
    return label(mask, structure=_NEIGHBOURS)[0]


def _merge_wrapped_labels(labels: np.ndarray) -> np.ndarray:
    """Join components that touch across the yaw wrap (last layer next to the first)."""
    first, last = labels[0], labels[-1]
    parent: dict[int, int] = {}

    def find(a: int) -> int:
        while parent.get(a, a) != a:
            a = parent.get(a, a)
        return a

    ny, nx = first.shape
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            a = first[max(0, dr):ny + min(0, dr), max(0, dc):nx + min(0, dc)]
            b = last[max(0, -dr):ny + min(0, -dr), max(0, -dc):nx + min(0, -dc)]
            both = (a > 0) & (b > 0)
            for u, v in set(zip(a[both].tolist(), b[both].tolist())):
                ru, rv = find(u), find(v)
                if ru != rv:
                    parent[max(ru, rv)] = min(ru, rv)
    if not parent:
        return labels
    mapping = np.arange(int(labels.max()) + 1)
    for k in range(len(mapping)):
        mapping[k] = find(k)
    return mapping[labels]
