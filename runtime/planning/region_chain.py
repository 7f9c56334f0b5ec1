"""The region stage of the planner (paper App. B): convex regions along a pair's corridor, and the Bezier segments
they give the NLP.

``RegionChain(situation)`` holds what the pairs of one situation share: the region builders and the libraries of
base and object regions (the scene's base cover and the cache file of the (scene, object) when ``use_cache``).
``RegionChain.build(formation, corridor, budget)`` moves the corridor's points clear of obstacles, finds a run of
regions along it for each robot's base and for the object (growing regions where the corridor leaves them, within
the pair's :class:`RegionBudget`, and inserting points where two neighbours share no region), and cuts it into
segments: (the regions of each segment, warm-start control points (M, 4, 7)). It raises :class:`NoRegionChain`
when no chain is found.
"""

from __future__ import annotations

import logging
import math
import time
from functools import cached_property

import numpy as np

from cograsp.runtime.planning.fields import base_clear_places
from cograsp.runtime.planning.formation import PairFormation
from cograsp.runtime.planning.nlp import SegmentRegions
from cograsp.runtime.planning.prefilter import configurations_along
from cograsp.runtime.planning.regions import (
    BLOCKED_DEPTH,
    BaseRegionBuilder,
    ObjectRegionBuilder,
    RegionLibrary,
    RegionSet,
    base_regions,
    object_library_path,
)
from cograsp.runtime.scene.situation import Situation

log = logging.getLogger(__name__)

MAX_BASE_GROWTH_PER_PAIR = 30   # Iris calls one pair may make (a few ms each)
MAX_OBJECT_GROWTH_PER_PAIR = 8  # IrisZo calls one pair may make (about 0.5 s each); regions are kept for later pairs
MAX_GROWN_PER_PATH = 24      # regions one corridor may add before the pair is given up
MAX_INSERTED_POINTS = 20      # corridor points the region chain may insert
MIN_GAP = 0.005                # [m] closer neighbours that share no region are given up
MAX_POINTS_PER_SEGMENT = 8     # corridor points (5 cm apart) one Bezier segment may span
BASE_SHIFT_FRACTION = 0.8    # warm-start bases move at most this fraction of their formation radius
BASE_PATH_CLEARANCE = 0.025  # [m] warm-start base paths keep this far from obstacles where the map allows
BASE_PATH_RESOLUTION = 0.01   # [m] of the raster those paths are found on


class NoRegionChain(Exception):
    """No chain of convex regions was found along the corridor (the message says where and why)."""


class RegionBudget:
    """The new regions one pair may grow (base and object counts) and the clock time by which it must stop.

    Attributes:
        left: {"base": Iris calls left, "object": IrisZo calls left}.
        deadline: ``time.perf_counter()`` value after which no region is grown.
        time_limit: [s] the seconds the deadline stands for (for messages).
    """

    def __init__(self, base: int, object: int, deadline: float, time_limit: float):
        self.left = {"base": int(base), "object": int(object)}
        self.deadline = float(deadline)
        self.time_limit = float(time_limit)

    @classmethod
    def for_pair(cls, time_limit: float, deadline: float = math.inf) -> RegionBudget:
        """The per-pair caps (``MAX_BASE_GROWTH_PER_PAIR``, ``MAX_OBJECT_GROWTH_PER_PAIR``) and ``time_limit`` [s]
        from now, or ``deadline`` (a ``time.perf_counter()`` value) if that comes first."""
        return cls(MAX_BASE_GROWTH_PER_PAIR, MAX_OBJECT_GROWTH_PER_PAIR,
                   min(time.perf_counter() + time_limit, deadline), time_limit)

    def spend(self, what: str) -> None:
        """Take one region of kind ``what`` ("base" or "object"); raises ``NoRegionChain`` when none is left or the
        deadline has passed."""
        # the verdict stays no_region_chain: infeasible as far as the search went, which the text says it cut short
        if self.left[what] <= 0:
            raise NoRegionChain(f"{what} regions: this pair's budget of new regions is spent before a chain joined"
                                " start and goal (not searched further, so not proved infeasible)")
        if time.perf_counter() > self.deadline:
            raise NoRegionChain(f"regions: this pair's {self.time_limit:.0f} s for growing regions ran out before a"
                                " chain joined start and goal (not searched further, so not proved infeasible)")
        self.left[what] -= 1


class _Gap(Exception):
    """Corridor points ``index - 1`` and ``index`` share no region."""

    def __init__(self, index: int):
        super().__init__(index)
        self.index = index


class RegionChain:
    """Regions along the corridors of one situation's pairs; regions grown for one pair serve the next."""

    def __init__(self, situation: Situation, use_cache: bool = True):
        self.situation = situation
        self.use_cache = use_cache

    @cached_property
    def base_builder(self) -> BaseRegionBuilder:
        return BaseRegionBuilder(self.situation.scene)

    @cached_property
    def base_regions(self) -> RegionSet:
        return base_regions(self.situation.scene, use_cache=self.use_cache)

    @cached_property
    def object_builder(self) -> ObjectRegionBuilder:
        return ObjectRegionBuilder(self.situation.scene, self.situation.object)

    @cached_property
    def base_library(self) -> RegionLibrary:
        """The scene's base cover plus the regions grown for this situation's pairs."""
        return RegionLibrary(self.base_regions)

    @cached_property
    def object_library(self) -> RegionLibrary:
        """Object regions grown along the corridors of this situation's pairs."""
        path = object_library_path(self.situation.scene, self.situation.object) if self.use_cache else None
        return RegionLibrary(RegionSet((), (), np.zeros((0, 3))), yaw_axis=2, path=path)

    @property
    def object_regions(self) -> RegionSet:
        return self.object_library.base

    def build(self, formation: PairFormation, corridor: np.ndarray, budget: RegionBudget
              ) -> tuple[list[SegmentRegions], np.ndarray]:
        """(the regions of each Bezier segment along ``corridor`` (n, 7), warm-start control points (M, 4, 7));
        raises ``NoRegionChain``."""
        path, runs = self.assign(formation, corridor, budget)
        return self.segments(path, runs)

    def assign(self, formation: PairFormation, path: np.ndarray, budget: RegionBudget
               ) -> tuple[np.ndarray, list[list[tuple[int, int, int]]]]:
        """(the corridor with its base points moved clear of obstacles and points inserted where two neighbours
        share no region, the region runs of robot 1, robot 2 and the object)."""
        path = path.copy()
        # the object first (the bases' formation places follow from it), then the bases near those places
        path[1:-1, 4:7] = self.free_object_poses(path[1:-1, 4:7])
        path[1:] = configurations_along(formation, path[1:, 4:6], path[1:, 6])
        for k in range(2):
            reach = BASE_SHIFT_FRACTION * formation.formation_radius[k]
            path[1:, 2 * k:2 * k + 2] = self.free_base_points(path[1:, 2 * k:2 * k + 2], reach)  # the start stays
        self._refuse_blocked_bases(path, "corridor point {t}")

        def grow_base(seed, contain):
            return self._grow_base(seed, contain, budget)

        def grow_object(seed, contain):
            return self._grow_object(seed, contain, budget)

        for _ in range(MAX_INSERTED_POINTS + 1):
            try:
                runs = [self._sequence(self.base_library, path[:, 0:2], grow_base, "base"),
                        self._sequence(self.base_library, path[:, 2:4], grow_base, "base"),
                        self._sequence(self.object_library, path[:, 4:7], grow_object, "object")]
                return path, runs
            except _Gap as gap:
                path = self._insert_between(path, gap.index, formation)
        raise NoRegionChain(f"regions: the corridor still has gaps after inserting {MAX_INSERTED_POINTS} points")

    def _insert_between(self, path: np.ndarray, t: int, formation: PairFormation) -> np.ndarray:
        """A new corridor point between t - 1 and t: the object halfway, the bases near their formation places."""
        mid = 0.5 * (path[t - 1] + path[t])
        mid = configurations_along(formation, mid[None, 4:6], mid[None, 6])[0]
        for k in range(2):
            reach = BASE_SHIFT_FRACTION * formation.formation_radius[k]
            mid[2 * k:2 * k + 2] = self.free_base_points(mid[None, 2 * k:2 * k + 2], reach)[0]
        self._refuse_blocked_bases(mid[None], f"the point inserted between corridor points {t - 1} and {t}")
        return np.insert(path, t, mid, axis=0)

    def _refuse_blocked_bases(self, path: np.ndarray, where: str) -> None:
        """Raise ``NoRegionChain`` if a base point of ``path`` (n, 7) lies in an obstacle, where no base region can
        hold it: corridor points are only ever added, so no region chain could then be found (before this check,
        such pairs inserted points beside the blocked one until the insertion budget ran out)."""
        for k in range(2):
            depth = self.base_builder.blocked_depth(path[:, 2 * k:2 * k + 2])
            t = int(np.argmax(depth))
            if depth[t] > BLOCKED_DEPTH:
                raise NoRegionChain(f"the base of robot {k + 1} at {where.format(t=t)} stays {depth[t]:.3f} m inside"
                                    " an obstacle, where no base region can hold it")

    def _sequence(self, library: RegionLibrary, pts: np.ndarray, grow, what: str) -> list[tuple[int, int, int]]:
        """Runs of regions along ``pts`` (see ``RegionLibrary.runs``), growing regions where the path leaves them;
        raises ``_Gap`` where two neighbours cannot share a region."""
        for _ in range(MAX_GROWN_PER_PATH):
            runs, t = library.runs(pts)
            if runs is not None:
                return runs
            if library.refresh():
                continue  # another process saved regions of this (scene, object): look again before growing
            log.debug("%s regions: no region holds corridor point %d of %d %s", what, t, len(pts),
                      np.round(pts[t], 3))
            if t == 0:
                if not grow(pts[0], pts[[0]]):
                    raise NoRegionChain(f"no {what} region holds the start {np.round(pts[0], 3).tolist()}")
                continue
            if not grow(pts[t], pts[[t - 1, t]]) and not grow(pts[t], pts[[t]]):
                if np.linalg.norm(pts[t] - pts[t - 1]) < MIN_GAP:
                    raise NoRegionChain(f"no {what} region holds the corridor near {np.round(pts[t], 3).tolist()}")
                raise _Gap(t)
        raise NoRegionChain(f"{what} regions: gave up after growing {MAX_GROWN_PER_PATH} for one corridor")

    def _grow_base(self, seed: np.ndarray, contain: np.ndarray, budget: RegionBudget) -> bool:
        if not self.base_builder.is_free(contain).all():
            return False
        budget.spend("base")
        grown = self.base_builder.grow(seed, contain)
        if grown is None:
            return False
        self.base_library.add(grown[0], grown[1], seed)
        return True

    def _grow_object(self, seed: np.ndarray, contain: np.ndarray, budget: RegionBudget) -> bool:
        if not self.object_builder.is_free(contain).all():
            return False
        budget.spend("object")
        # grow in the principal yaw branch; the library adds the copies a full turn away
        shift = 2 * math.pi * round(seed[2] / (2 * math.pi))
        seed, contain = seed - [0, 0, shift], contain - [0, 0, shift]
        try:
            A, b = self.object_builder.grow(seed, contain if len(contain) > 1 else None)
        except RuntimeError as exc:
            log.debug("IrisZo failed at %s: %s", seed, exc)
            return False
        if not np.all(contain @ A.T <= b + 1e-6):
            return False
        self.object_library.add(A, b, seed)
        return True

    @cached_property
    def _base_places(self):
        return base_clear_places(self.situation.scene, BASE_PATH_CLEARANCE, resolution=BASE_PATH_RESOLUTION)

    def free_base_points(self, pts: np.ndarray, reach: float) -> np.ndarray:
        """Move base path points that come closer than ``BASE_PATH_CLEARANCE`` to an obstacle towards the
        nearest place that keeps it, but by at most ``reach`` [m] (the base must stay near its formation place)."""
        near = self._base_places.lookup(pts) > 0
        out = pts.copy()
        if near.any():
            target = self._base_places.nearest_zero(pts[near])
            step = target - pts[near]
            length = np.linalg.norm(step, axis=1, keepdims=True)
            out[near] = pts[near] + step * np.minimum(1.0, reach / np.maximum(length, 1e-12))
        still = ~self.base_builder.is_free(out)
        for k in np.flatnonzero(still):
            out[k] = _search_free(self.base_builder.is_free, out[k], radius=reach)
        return out

    def free_object_poses(self, poses: np.ndarray) -> np.ndarray:
        """Move object poses of the corridor that touch a wall, or come within ``SEED_MARGIN`` of one in
        configuration space, to the nearest of some sampled poses that keep that margin (the corridor is only a
        relaxation, and its poses seed the object regions); a pose with no such sample nearby moves to the nearest
        free one if it touched a wall."""
        builder = self.object_builder
        out = poses.copy()
        rng = np.random.default_rng(0)
        lacking = np.flatnonzero(~builder.has_margin(poses))
        for k, free in zip(lacking, builder.is_free(poses[lacking])):   # has_margin checked every pose; few lack it
            fallback = None
            for scale in (0.02, 0.05, 0.1):
                trial = poses[k] + rng.uniform(-1, 1, (64, 3)) * [scale, scale, scale * 2]
                cand = trial[builder.is_free(trial)]
                cand = cand[np.argsort(np.linalg.norm(cand - poses[k], axis=1), kind="stable")]   # nearest first
                if fallback is None and not free and len(cand):
                    fallback = cand[0]
                found = builder.nearest_with_margin(cand)
                if found is not None:
                    out[k] = found
                    break
            else:
                if fallback is not None:
                    out[k] = fallback
        return out

    def segments(self, path: np.ndarray, runs: list[list[tuple[int, int, int]]]
                 ) -> tuple[list[SegmentRegions], np.ndarray]:
        """One Bezier segment between consecutive junctions of any component (and at most
        ``MAX_POINTS_PER_SEGMENT`` corridor points long), with its regions and warm-start control points
        (M, 4, 7) along the path."""
        n = len(path)
        junctions = sorted({0, n - 1} | {r[0] for comp in runs for r in comp})
        cuts = [0]
        for t in junctions[1:]:
            while t - cuts[-1] > MAX_POINTS_PER_SEGMENT:  # a cubic follows a short stretch only
                cuts.append(cuts[-1] + MAX_POINTS_PER_SEGMENT)
            if t > cuts[-1]:
                cuts.append(t)
        libraries = (self.base_library, self.base_library, self.object_library)
        segments, warm = [], []
        for a, b in zip(cuts[:-1], cuts[1:]):
            regions = []
            for comp, lib in zip(runs, libraries):
                k = next(r for (first, last, r) in comp if first <= a and b <= last)
                regions.append(lib.region(k))
            segments.append(SegmentRegions((regions[0], regions[1]), regions[2]))
            p0, p3 = path[a], path[b]
            warm.append(np.stack([p0, p0 + (p3 - p0) / 3, p0 + 2 * (p3 - p0) / 3, p3]))
        warm = np.array(warm)
        warm[0, 1] = warm[0, 0]          # at rest at the start
        warm[-1, 2] = warm[-1, 3]        # and at the end
        return segments, warm


def _search_free(is_free, p: np.ndarray, radius: float) -> np.ndarray:
    for r in np.linspace(0.005, radius, 12):
        ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        ring = p + r * np.stack([np.cos(ang), np.sin(ang)], -1)
        ok = is_free(ring)
        if ok.any():
            return ring[int(np.argmax(ok))]
    return p
