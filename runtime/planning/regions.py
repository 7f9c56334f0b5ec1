"""Convex collision-free regions (paper App. B) with Drake, cached on disk by content hash.

* Base regions in R^2: ``pydrake.geometry.optimization.Iris`` against the bases' configuration-space obstacles
  (obstacle (+) footprint + margin, grown by ``REGION_MARGIN``), a few ms each.
* Object regions in (x, y, yaw): ``pydrake.planning.IrisZo`` on a plant with the object on a planar joint, the object
  as welded convex prisms at the grasp height and the walls (obstacles taller than its underside) as boxes.

Seeds are chosen automatically. Base regions: a greedy cover per scene (the uncovered free grid point farthest from
obstacles seeds the next region, until almost all free grid points are covered). Object regions: grown along the
corridors the planner meets, seeded at the first corridor point no region holds, with its predecessor as a
containment point so that consecutive regions intersect. Both kinds are kept in a ``RegionLibrary`` that saves
every new region to the cache.
"""

from __future__ import annotations

import fcntl
import hashlib
import io
import json
import logging
import math
import os
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cograsp.runtime.config.objects import ObjectConfig
from cograsp.runtime.config.reader import atomic_write_bytes
from cograsp.runtime.config.scenes import SceneConfig
from cograsp.runtime.drake_log import drake_errors_only
from cograsp.runtime.errors import CograspError
from cograsp.runtime.geometry.convex import ConvexPolygon
from cograsp.runtime.scene.world import scene_geometry

log = logging.getLogger(__name__)

REGION_MARGIN = 0.01                 # [m] object regions keep this far from walls
BASE_REGION_MARGIN = 0.005           # [m] base regions keep this far from the grown footprint (3 cm margin already)
BASE_COVER_STEP = 0.05               # [m] grid of the base cover
BASE_COVER_TARGET = 0.98             # fraction of free grid points to cover
BASE_MAX_REGIONS = 120
BLOCKED_DEPTH = 1e-5                 # [m] a base point this deep in a grown obstacle lies in no base region
OBJECT_REGION_REACH = np.array([1.5, 1.5, math.pi])  # half-size of the box an object region may grow in
YAW_DOMAIN = (-math.pi - 0.6, math.pi + 0.6)  # [rad] object regions may overlap the yaw wrap
REGIONS_VERSION = 3
OBJECT_REGIONS_VERSION = 4            # object regions: IrisZo's options below
VERIFY_SAMPLES = 1500                # uniform samples that check every IrisZo region
# IrisZo's statistical test: at most OBJECT_EPSILON of a region's volume in (padded) collision, with OBJECT_PARTICLES
# particles and at most OBJECT_PLANE_ROUNDS rounds of separating planes per iteration. Drake's defaults (0.01, 1000,
# 20) cost 0.5-6 s a region here; these cost a quarter and gave the same verdicts on the bench pairs (docs/planner.md),
# and every region still has to pass VERIFY_SAMPLES exact samples.
OBJECT_EPSILON = 0.02
OBJECT_PARTICLES = 500
OBJECT_PLANE_ROUNDS = 8
CUT_ROUNDS = 3       # sampled collisions of a region are cut off by planes and the region sampled again, this often
CUT_STEPS = 20       # poses tested along the ray from the seed to a colliding sample
CUT_GAP = 1e-3       # the plane stays this far before the first colliding pose on the ray
SEED_MARGIN = 0.015  # [m, rad] seeds keep this far from collisions: more than IrisZo's margin (0.01)
_MARGIN_DIRECTIONS = np.concatenate([np.vstack([np.eye(3), -np.eye(3)]),
                                     np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
                                     / math.sqrt(3.0)])
JUMP_COST = 3  # a change of region between two intersecting regions that share no corridor point


def cache_dir() -> Path:
    """Where regions are cached: ``$COGRASP_CACHE`` or ``~/.cache/cograsp``."""
    return Path(os.environ.get("COGRASP_CACHE", Path.home() / ".cache" / "cograsp")) / "regions"


@dataclass(frozen=True, eq=False)
class RegionSet:
    """Convex regions ``A_k x <= b_k``; every row of A_k has unit norm (so ``b - A x`` is a distance in R^2)."""

    A: tuple[np.ndarray, ...]
    b: tuple[np.ndarray, ...]
    seeds: np.ndarray

    def __len__(self) -> int:
        return len(self.A)

    def contains(self, points: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """(n_regions, n_points) bool."""
        p = np.atleast_2d(points)
        return np.array([np.all(p @ A.T <= b + tol, axis=1) for A, b in zip(self.A, self.b)]).reshape(len(self), -1)

    def with_region(self, A: np.ndarray, b: np.ndarray, seed: np.ndarray) -> RegionSet:
        return RegionSet(self.A + (A,), self.b + (b,), np.vstack([self.seeds, seed[None, :]]))

    def to_bytes(self) -> bytes:
        import io
        buf = io.BytesIO()
        arrays = {f"A{k}": a for k, a in enumerate(self.A)} | {f"b{k}": b for k, b in enumerate(self.b)}
        np.savez_compressed(buf, n=np.array(len(self)), seeds=self.seeds, **arrays)
        return buf.getvalue()

    @classmethod
    def load(cls, path: Path) -> RegionSet:
        """The regions saved at ``path``; :class:`DamagedCache` if the file cannot be read whole (truncated, a bit
        flipped: every member carries a CRC-32), lacks a member or holds arrays of the wrong shape or NaN."""
        try:
            with np.load(path, allow_pickle=False) as z:
                n = int(z["n"])
                regions = cls(tuple(z[f"A{k}"] for k in range(n)), tuple(z[f"b{k}"] for k in range(n)), z["seeds"])
        except Exception as exc:  # zipfile, numpy and the OS raise a dozen types for a damaged file
            raise DamagedCache(f"{path}: damaged region cache ({type(exc).__name__}: {exc})") from None
        dim = regions.seeds.shape[1] if regions.seeds.ndim == 2 else -1
        for A, b in zip(regions.A, regions.b):
            if A.ndim != 2 or A.shape[1] != dim or b.shape != (len(A),) or not (np.isfinite(A).all()
                                                                              and np.isfinite(b).all()):
                raise DamagedCache(f"{path}: damaged region cache (a region's arrays do not fit its seeds)")
        if len(regions.seeds) != n:
            raise DamagedCache(f"{path}: damaged region cache ({len(regions.seeds)} seeds for {n} regions)")
        return regions


class DamagedCache(CograspError):
    """A region cache file that cannot be used; the caller rebuilds it (and says so in a warning)."""


def _normalise(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.linalg.norm(A, axis=1)
    keep = norm > 1e-12
    return A[keep] / norm[keep, None], b[keep] / norm[keep]


def _hash(payload) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=float).encode()).hexdigest()[:16]


def _scene_payload(scene: SceneConfig) -> dict:
    return {"bounds": scene.bounds, "obstacles": [(o.kind, o.center, o.size, o.yaw, o.height) for o in scene.obstacles]}


# -- base regions ----------------------------------------------------------------------------------------------------


def base_region_key(scene: SceneConfig) -> str:
    base = scene.robots.base
    return "base-" + _hash({"v": REGIONS_VERSION, "scene": _scene_payload(scene), "footprint": base.footprint,
                            "yaw": base.yaw, "margin": base.margin, "region_margin": BASE_REGION_MARGIN,
                            "step": BASE_COVER_STEP, "target": BASE_COVER_TARGET})


class BaseRegionBuilder:
    """Iris in R^2 for one scene's bases."""

    def __init__(self, scene: SceneConfig):
        from pydrake.geometry.optimization import HPolyhedron, VPolytope

        self.scene = scene
        geom = scene_geometry(scene)
        grown = geom.base_clearance.minkowski_sum(ConvexPolygon.box((0, 0), (2 * BASE_REGION_MARGIN,
                                                                               2 * BASE_REGION_MARGIN)))
        self.obstacle_polygons = [o.polygon.minkowski_sum(grown) for o in scene.obstacles]
        self.obstacles = [HPolyhedron(VPolytope(p.vertices.T)) for p in self.obstacle_polygons]
        self._obstacle_interiors = [HPolyhedron(o.A(), o.b() - 1e-6 * np.linalg.norm(o.A(), axis=1))
                                    for o in self.obstacles]
        lo, hi = geom.base_center_bounds
        self.lo, self.hi = lo + BASE_REGION_MARGIN, hi - BASE_REGION_MARGIN
        self.domain = HPolyhedron.MakeBox(self.lo, self.hi)

    def is_free(self, points: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(points)
        free = np.all((p >= self.lo) & (p <= self.hi), axis=1)
        for poly in self.obstacle_polygons:
            free &= poly.signed_distance_bound(p) > 0
        return free

    def blocked_depth(self, points: np.ndarray) -> np.ndarray:
        """(n,) [m]: how far base points (n, 2) lie inside a grown obstacle or outside the domain (<= 0: neither).
        No base region holds a point deeper than ``BLOCKED_DEPTH``: every region meets no obstacle shrunk by a
        micrometre and lies in the domain, so such a point can never join a region chain."""
        p = np.atleast_2d(points)
        depth = np.maximum(self.lo - p, p - self.hi).max(axis=1)
        for poly in self.obstacle_polygons:
            depth = np.maximum(depth, -poly.signed_distance_bound(p))
        return depth

    def is_collision_free(self, A: np.ndarray, b: np.ndarray) -> bool:
        """Exact: the region {A x <= b} is not empty and meets no (grown) obstacle."""
        from pydrake.geometry.optimization import HPolyhedron

        region = HPolyhedron(A, b)
        # faces of Iris regions lie on the obstacles: test against obstacles shrunk by a micrometre
        return not region.IsEmpty() and all(region.Intersection(o).IsEmpty() for o in self._obstacle_interiors)

    def grow(self, seed: np.ndarray, containment: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """An Iris region from ``seed``; with ``containment`` (k, 2) points, one that holds them all (Iris starts
        from a thin ellipse around their segment and stops early enough to keep them), or None. Every region is
        checked exactly against the obstacles."""
        from pydrake.geometry.optimization import Hyperellipsoid, Iris, IrisOptions

        if containment is None or len(containment) < 2:
            options = IrisOptions()
            options.require_sample_point_is_contained = True
            region = Iris(self.obstacles, np.asarray(seed, dtype=float), self.domain, options)
            A, b = _normalise(region.A(), region.b())
            return (A, b) if self.is_collision_free(A, b) else None
        p, q = containment[0], containment[-1]
        d = q - p
        length = float(np.linalg.norm(d))
        if length < 1e-9:
            return self.grow(p)
        u = d / length
        frame = np.stack([u, [-u[1], u[0]]])
        ellipse = Hyperellipsoid(np.diag([1.0 / (0.5 * length + 1e-3), 1e3]) @ frame, 0.5 * (p + q))
        for iterations in (3, 1):
            options = IrisOptions()
            options.require_sample_point_is_contained = True
            options.starting_ellipse = ellipse
            options.iteration_limit = iterations
            region = Iris(self.obstacles, 0.5 * (p + q), self.domain, options)
            A, b = _normalise(region.A(), region.b())
            if np.all(containment @ A.T <= b[None, :] + 1e-9) and self.is_collision_free(A, b):
                return A, b
        return None

    def cover(self) -> RegionSet:
        from scipy.ndimage import distance_transform_edt

        xs = np.arange(self.lo[0], self.hi[0], BASE_COVER_STEP)
        ys = np.arange(self.lo[1], self.hi[1], BASE_COVER_STEP)
        grid = np.stack(np.meshgrid(xs, ys), -1)
        free = self.is_free(grid.reshape(-1, 2)).reshape(grid.shape[:2])
        clearance = distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1].ravel()  # the domain edge is an obstacle
        pts = grid.reshape(-1, 2)
        uncovered = free.ravel().copy()
        n_free = int(uncovered.sum())
        regions = RegionSet((), (), np.zeros((0, 2)))
        while uncovered.sum() > (1 - BASE_COVER_TARGET) * n_free and len(regions) < BASE_MAX_REGIONS:
            k = int(np.argmax(np.where(uncovered, clearance, -1)))
            grown = self.grow(pts[k])
            if grown is None:
                uncovered[k] = False
                continue
            A, b = grown
            regions = regions.with_region(A, b, pts[k])
            inside = np.all(pts @ A.T <= b, axis=1)
            inside[k] = True
            uncovered &= ~inside
        log.info("base regions for %s: %d regions cover %.1f%% of free space", self.scene.name, len(regions),
                 100 * (1 - uncovered.sum() / max(n_free, 1)))
        return regions


def base_regions(scene: SceneConfig, use_cache: bool = True) -> RegionSet:
    """The base region cover of ``scene``, from the disk cache when there is one."""
    path = cache_dir() / f"{base_region_key(scene)}.npz"
    if use_cache and path.is_file():
        try:
            return RegionSet.load(path)
        except DamagedCache as exc:
            log.warning("%s; rebuilding it", exc)
    regions = BaseRegionBuilder(scene).cover()
    if use_cache:
        atomic_write_bytes(path, regions.to_bytes())
    return regions


# -- object regions --------------------------------------------------------------------------------------------------


def object_region_key(scene: SceneConfig, obj: ObjectConfig) -> str:
    return "object-" + _hash({"v": OBJECT_REGIONS_VERSION, "scene": _scene_payload(scene),
                              "polygon": obj.polygon.tolist(),
                              "underside": obj.underside_height, "thickness": obj.thickness,
                              "grasp_height": obj.grasp_height, "margin": REGION_MARGIN,
                              "reach": OBJECT_REGION_REACH.tolist(), "verify": VERIFY_SAMPLES})


def _prism_obj(vertices: np.ndarray, thickness: float) -> str:
    lines = [f"v {x:.9f} {y:.9f} {-thickness / 2:.9f}" for x, y in vertices]
    lines += [f"v {x:.9f} {y:.9f} {thickness / 2:.9f}" for x, y in vertices]
    n = len(vertices)
    lines.append("f " + " ".join(str(k + 1) for k in range(n)))
    lines.append("f " + " ".join(str(n + k + 1) for k in reversed(range(n))))
    return "\n".join(lines) + "\n"


class ObjectRegionBuilder:
    """IrisZo in (x, y, yaw) for one object among one scene's walls."""

    def __init__(self, scene: SceneConfig, obj: ObjectConfig):
        from pydrake.common import MemoryFile, Parallelism
        from pydrake.geometry import Box, Convex, InMemoryMesh
        from pydrake.geometry.optimization import HPolyhedron
        from pydrake.math import RigidTransform, RollPitchYaw
        from pydrake.multibody.plant import CoulombFriction
        from pydrake.multibody.tree import PlanarJoint, SpatialInertia
        from pydrake.planning import (
            CollisionCheckerParams,
            IrisZoOptions,
            RobotDiagramBuilder,
            SceneGraphCollisionChecker,
        )

        self.scene, self.object = scene, obj
        builder = RobotDiagramBuilder(time_step=0.0)
        plant = builder.plant()
        body = plant.AddRigidBody("object", SpatialInertia.SolidBoxWithMass(1.0, 1.0, 1.0, obj.thickness))
        joint = plant.AddJoint(PlanarJoint("object_planar", plant.world_frame(), body.body_frame(), np.zeros(3)))
        friction = CoulombFriction(0.5, 0.5)
        for k, piece in enumerate(obj.convex_pieces):
            mesh = InMemoryMesh(mesh_file=MemoryFile(_prism_obj(piece.vertices, obj.thickness), ".obj", f"p{k}.obj"))
            plant.RegisterCollisionGeometry(body, RigidTransform([0.0, 0.0, obj.grasp_height]), Convex(mesh),
                                            f"piece_{k}", friction)
        lo, hi = scene.lower, scene.upper
        walls = list(scene.obstacles_taller_than(obj.underside_height))
        for o in walls:
            X = RigidTransform(RollPitchYaw(0.0, 0.0, o.yaw), [o.center[0], o.center[1], 0.5 * o.height])
            plant.RegisterCollisionGeometry(plant.world_body(), X, Box(o.size[0], o.size[1], o.height), o.name,
                                            friction)
        # the map edge as walls, so that regions keep the whole object inside the map
        span = hi - lo
        for name, center, size in [("edge_w", (lo[0] - 0.5, lo[1] + span[1] / 2), (1.0, span[1] + 2)),
                                   ("edge_e", (hi[0] + 0.5, lo[1] + span[1] / 2), (1.0, span[1] + 2)),
                                   ("edge_s", (lo[0] + span[0] / 2, lo[1] - 0.5), (span[0] + 2, 1.0)),
                                   ("edge_n", (lo[0] + span[0] / 2, hi[1] + 0.5), (span[0] + 2, 1.0))]:
            plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([center[0], center[1], 1.0]),
                                            Box(size[0], size[1], 2.0), name, friction)
        self.lower = np.array([lo[0], lo[1], YAW_DOMAIN[0]])
        self.upper = np.array([hi[0], hi[1], YAW_DOMAIN[1]])
        joint.set_position_limits(self.lower, self.upper)
        plant.Finalize()
        params = CollisionCheckerParams()
        params.model = builder.Build()
        params.robot_model_instances = [body.model_instance()]
        params.edge_step_size = 0.02
        params.env_collision_padding = REGION_MARGIN
        params.configuration_distance_function = lambda q1, q2: float(np.linalg.norm(q1 - q2))
        self.checker = SceneGraphCollisionChecker(params)
        self.domain = HPolyhedron.MakeBox(self.lower, self.upper)
        self.options = IrisZoOptions()
        self.options.sampled_iris_options.parallelism = Parallelism(1)
        self.options.sampled_iris_options.random_seed = 0
        self.options.sampled_iris_options.max_iterations_separating_planes = OBJECT_PLANE_ROUNDS
        #: grows that failed, by their exact input (IrisZo is deterministic, so a repeat would fail again)
        self._failed: dict[bytes, str] = {}

    def is_free(self, q: np.ndarray) -> np.ndarray:
        """(n,) bool for object configurations (n, 3)."""
        q = np.atleast_2d(q)
        return np.array(self.checker.CheckConfigsCollisionFree(list(q)), dtype=bool) if len(q) else np.zeros(0, bool)

    def has_margin(self, q: np.ndarray, radius: float = SEED_MARGIN) -> np.ndarray:
        """(n,) bool: object configurations (n, 3) that are free and stay free when moved by ``radius`` along each
        axis and each diagonal of (x [m], y [m], yaw [rad]). IrisZo refuses a seed within its configuration-space
        margin of a collision (after a costly first round), so seeds and corridor poses are kept this far."""
        q = np.atleast_2d(q)
        if not len(q):
            return np.zeros(0, dtype=bool)
        probes = q[:, None, :] + radius * _MARGIN_DIRECTIONS[None, :, :]
        free = self.is_free(np.concatenate([q[:, None, :], probes], axis=1).reshape(-1, 3))
        return free.reshape(len(q), -1).all(axis=1)

    def nearest_with_margin(self, candidates: np.ndarray, radius: float = SEED_MARGIN) -> np.ndarray | None:
        """The first of ``candidates`` (n, 3), nearest first, that ``has_margin``, or None. They are tested eight at a
        time, since the test costs 15 collision checks a pose and the nearest usually pass."""
        for chunk in np.array_split(candidates, max(1, len(candidates) // 8)):
            ok = self.has_margin(chunk, radius)
            if ok.any():
                return chunk[int(np.argmax(ok))]
        return None

    def collides_exactly(self, q: np.ndarray, tol: float = 1e-4) -> np.ndarray:
        """(n,) bool: the object at poses (n, 3) overlaps a wall by more than ``tol`` [m] or leaves the map
        (exact polygons, no padding; independent of Drake's checker)."""
        overlaps = scene_geometry(self.scene).object_overlaps(self.object, q)
        return np.max(np.stack(list(overlaps.values())), axis=0) > tol

    def colliding_samples(self, A: np.ndarray, b: np.ndarray, samples: int = VERIFY_SAMPLES) -> np.ndarray:
        """(k, 3): those of ``samples`` uniform samples of the region {A x <= b} that truly collide (IrisZo may leave
        a small fraction of its region inside the 1 cm padding; the exact test allows that, not a real overlap)."""
        from pydrake.common import RandomGenerator
        from pydrake.geometry.optimization import HPolyhedron

        region = HPolyhedron(A, b)
        rng = RandomGenerator(7)
        x = region.ChebyshevCenter()
        pts = np.empty((samples, 3))
        for k in range(samples):
            x = region.UniformSample(rng, x, 3)
            pts[k] = x
        return pts[self.collides_exactly(pts)]

    def sampled_collisions(self, A: np.ndarray, b: np.ndarray, samples: int = VERIFY_SAMPLES) -> int:
        """How many of ``samples`` uniform samples of the region truly collide (see ``colliding_samples``)."""
        return len(self.colliding_samples(A, b, samples))

    def cut_off(self, A: np.ndarray, b: np.ndarray, seed: np.ndarray, bad: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """The region with colliding points ``bad`` (k, 3) cut off, nearest to the seed first: along the ray from the
        seed to a point still inside, a plane normal to the ray just before the first colliding pose on it."""
        s = np.linspace(0.0, 1.0, CUT_STEPS + 1)[1:]
        rows, offsets = [A], [b]
        for c in bad[np.argsort(np.linalg.norm(bad - seed, axis=1))]:
            if np.any(np.concatenate(rows) @ c > np.concatenate(offsets) + 1e-12):
                continue  # an earlier cut removed it
            ray = c - seed
            length = float(np.linalg.norm(ray))
            if length < 1e-9:
                raise RuntimeError(f"the object region's seed {np.round(seed, 3).tolist()} collides")
            hit = s[int(np.argmax(self.collides_exactly(seed + s[:, None] * ray)))]
            normal = ray / length
            rows.append(normal[None])
            offsets.append(np.array([normal @ (seed + hit * ray) - CUT_GAP]))
        return np.concatenate(rows), np.concatenate(offsets)

    def grow(self, seed: np.ndarray, containment: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """An IrisZo region from ``seed`` (holding ``containment`` (k, 3) when given), checked by sampling, since
        IrisZo's guarantee is only probabilistic: sampled collisions are cut off (``cut_off``) and the region sampled
        again; a region that still has one after ``CUT_ROUNDS`` is given up (RuntimeError). The caller checks that
        the containment points survived the cuts."""
        seed = np.asarray(seed, dtype=float)
        # a seed that failed alone fails with more points to contain as well (nearly always: the region is then
        # grown under more constraints), so neither is tried again
        keys = [seed.tobytes()]
        if containment is not None:
            keys.append(keys[0] + np.asarray(containment, dtype=float).tobytes())
        for key in keys:
            if key in self._failed:
                raise RuntimeError(self._failed[key] + " (failed before)")
        try:
            A, b = self._grow(seed, containment, OBJECT_EPSILON, OBJECT_PARTICLES)
            for _ in range(CUT_ROUNDS):
                bad = self.colliding_samples(A, b)
                if not len(bad):
                    break
                A, b = self.cut_off(A, b, seed, bad)
            else:
                hits = self.sampled_collisions(A, b)
                if hits:
                    raise RuntimeError(f"the IrisZo region at {np.round(seed, 3).tolist()} still has {hits} of"
                                       f" {VERIFY_SAMPLES} samples in collision after {CUT_ROUNDS} rounds of cuts")
        except RuntimeError as exc:
            self._failed[keys[-1]] = str(exc)
            raise
        return A, b

    def _grow(self, seed, containment, epsilon: float, particles: int) -> tuple[np.ndarray, np.ndarray]:
        from pydrake.geometry.optimization import HPolyhedron, Hyperellipsoid
        from pydrake.planning import IrisZo

        options = self.options
        options.sampled_iris_options.epsilon = epsilon
        options.sampled_iris_options.num_particles = particles
        if containment is not None and len(containment):
            options.sampled_iris_options.containment_points = np.asarray(containment, dtype=float).T
        else:
            options.sampled_iris_options.containment_points = None
        seed = np.asarray(seed, dtype=float)
        lo = np.maximum(self.lower, seed - OBJECT_REGION_REACH)
        hi = np.minimum(self.upper, seed + OBJECT_REGION_REACH)
        # IrisZo warns when its plane rounds run out before its statistical test passes; every region is sampled
        # and cut against the exact geometry afterwards (grow), so that warning is not passed on
        try:
            with drake_errors_only():
                region = IrisZo(self.checker, Hyperellipsoid.MakeHypersphere(1e-3, seed),
                                HPolyhedron.MakeBox(lo, hi), options)
        finally:
            options.sampled_iris_options.containment_points = None
        return region.A().copy(), region.b().copy()


def _bounding_box(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of the polytope {A x <= b}, grown by 1e-6 against the LP's tolerance; unbounded or failed
    directions stay infinite (they only make the box test keep a pair for the exact LP)."""
    from scipy.optimize import linprog

    dim = A.shape[1]
    lo, hi = np.full(dim, -np.inf), np.full(dim, np.inf)
    for d in range(dim):
        for sign, out in ((1.0, lo), (-1.0, hi)):
            c = np.zeros(dim)
            c[d] = sign
            res = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * dim, method="highs")
            if res.status == 0:
                out[d] = res.x[d] - sign * 1e-6
    return lo, hi


def _file_stamp(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_mtime_ns, st.st_size


def _region_key(A: np.ndarray, b: np.ndarray) -> bytes:
    return hashlib.sha1(np.ascontiguousarray(A).tobytes() + np.ascontiguousarray(b).tobytes()).digest()


@contextmanager
def _file_lock(path: Path):
    """An exclusive lock beside ``path`` for read-merge-write of a cache shared by processes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "a+b") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def object_library_path(scene: SceneConfig, obj: ObjectConfig) -> Path:
    """The disk cache of object regions grown for (scene, object)."""
    return cache_dir() / f"{object_region_key(scene, obj)}-grown.npz"


class RegionLibrary:
    """A growing set of regions with their intersection graph; object regions get copies shifted by a full turn
    in yaw (``yaw_axis``), so that an unwrapped yaw path finds them. With ``path``, every region added is saved
    there (atomically), and the next planner of the same (scene, object) starts from them."""

    def __init__(self, regions: RegionSet, yaw_axis: int | None = None, path: Path | None = None):
        self.path = path
        self._stamp = None
        if path is not None and path.is_file():
            try:
                loaded = RegionSet.load(path)
                self._stamp = _file_stamp(path)
                regions = loaded
            except DamagedCache as exc:   # started again from ``regions``; the next save replaces the file
                log.warning("%s; starting again from %d regions", exc, len(regions))
        self.base = regions
        self.yaw_axis = yaw_axis
        self._A: list[np.ndarray] = []
        self._b: list[np.ndarray] = []
        self._adj = np.zeros((0, 0), dtype=bool)
        self._stacked: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._boxes: list[tuple[np.ndarray, np.ndarray]] = []
        self._boxes_stacked: np.ndarray | None = None
        # the intersection graph costs one LP per pair of regions (seconds for a few hundred): it is saved beside
        # the regions and used when it matches them
        cached = self._load_adjacency()
        if cached is not None:
            for A, b in zip(regions.A, regions.b):
                for Ak, bk in self._copies(A, b):
                    self._A.append(Ak)
                    self._b.append(bk)
            self._adj = cached
        else:
            for A, b in zip(regions.A, regions.b):
                self._append(A, b)
            self._save_adjacency()

    @property
    def _adjacency_path(self) -> Path | None:
        return None if self.path is None else self.path.with_name(self.path.stem + "-graph.npy")

    def _load_adjacency(self) -> np.ndarray | None:
        p = self._adjacency_path
        if p is None or not p.is_file():
            return None
        try:
            adj = np.load(p)
        except (OSError, ValueError):
            return None
        n = len(self.base.A) * (1 if self.yaw_axis is None else 3)
        if adj.shape != (n, n) or adj.dtype != bool:
            return None  # written for another set of regions (another process added one since)
        return adj

    def _save_adjacency(self) -> None:
        p = self._adjacency_path
        if p is None or not len(self._A):
            return
        buf = io.BytesIO()
        np.save(buf, self._adj)
        atomic_write_bytes(p, buf.getvalue())

    def __len__(self) -> int:
        return len(self._A)

    @property
    def _shifts(self) -> tuple[float, ...]:
        """Yaw shifts of the stored copies of every region (the first copy is the region itself)."""
        return (0.0,) if self.yaw_axis is None else (0.0, -2 * math.pi, 2 * math.pi)

    def _copies(self, A: np.ndarray, b: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        if self.yaw_axis is None:
            return [(A, b)]
        return [(A, b + A[:, self.yaw_axis] * s) for s in self._shifts]

    def _shifted_box(self, box: tuple[np.ndarray, np.ndarray], shift: float) -> tuple[np.ndarray, np.ndarray]:
        """The bounding box of a copy: the region's box moved by the copy's yaw shift (A x <= b + A_yaw s holds
        x - s e_yaw in the region)."""
        if self.yaw_axis is None or shift == 0.0:
            return box
        move = np.zeros(len(box[0]))
        move[self.yaw_axis] = shift
        return box[0] + move, box[1] + move

    def _append(self, A: np.ndarray, b: np.ndarray) -> None:
        from pydrake.geometry.optimization import HPolyhedron

        box = _bounding_box(A, b)   # once per region: its copies' boxes are shifted
        for shift, (Ak, bk) in zip(self._shifts, self._copies(A, b)):
            n = len(self._A)
            row = np.zeros(n + 1, dtype=bool)
            row[n] = True
            new = HPolyhedron(Ak, bk)
            # regions whose bounding boxes are apart do not intersect: the LP only for the others
            lo, hi = self._shifted_box(box, shift)
            if n:
                boxes = self._boxes_array()
                candidates = np.flatnonzero(np.all(boxes[:, 0] <= hi, axis=1) & np.all(boxes[:, 1] >= lo, axis=1))
            else:
                candidates = np.zeros(0, dtype=np.int64)
            self._boxes.append((lo, hi))
            for k in candidates:
                row[k] = not new.Intersection(HPolyhedron(self._A[k], self._b[k])).IsEmpty()
            adj = np.zeros((n + 1, n + 1), dtype=bool)
            adj[:n, :n] = self._adj
            adj[n, :] = row
            adj[:, n] = row
            self._adj = adj
            self._A.append(Ak)
            self._b.append(bk)

    def _boxes_array(self) -> np.ndarray:
        """(n, 2, dim) lower and upper corners of every stored region's bounding box, computed on first use."""
        m = len(self._shifts)
        while len(self._boxes) < len(self._A):   # regions whose graph came from the cache: copies come in runs of m
            k = len(self._boxes)
            first = k - k % m
            box = _bounding_box(self._A[first], self._b[first]) if k == first else self._boxes[first]
            self._boxes.append(self._shifted_box(box, self._shifts[k % m]))
        # boxes are only ever appended: a stack of another length is stale
        if self._boxes_stacked is None or len(self._boxes_stacked) != len(self._boxes):
            self._boxes_stacked = np.array([np.stack(box) for box in self._boxes])
        return self._boxes_stacked

    def add(self, A: np.ndarray, b: np.ndarray, seed: np.ndarray) -> None:
        """Add a region; with a path, merge in what other processes saved meanwhile and save the union."""
        if self.path is None:
            self.base = self.base.with_region(A, b, seed)
            self._append(A, b)
            return
        with _file_lock(self.path):
            self._merge_from_disk()
            self.base = self.base.with_region(A, b, seed)
            self._append(A, b)
            atomic_write_bytes(self.path, self.base.to_bytes())
            self._stamp = _file_stamp(self.path)
            self._save_adjacency()

    def refresh(self) -> int:
        """Take in the regions other processes of the same (scene, object) saved since this library last read or
        wrote its file (planners in parallel workers then grow each region once). Returns how many were added;
        a stat call when nothing changed."""
        if self.path is None or not self.path.is_file() or _file_stamp(self.path) == self._stamp:
            return 0
        with _file_lock(self.path):
            return self._merge_from_disk()

    def _merge_from_disk(self) -> int:
        if not self.path.is_file():
            return 0
        stamp = _file_stamp(self.path)
        if stamp == self._stamp:
            return 0
        try:
            disk = RegionSet.load(self.path)
        except DamagedCache:
            return 0   # a damaged cache is overwritten by the next save
        known = {_region_key(A, b) for A, b in zip(self.base.A, self.base.b)}
        added = 0
        for A, b, seed in zip(disk.A, disk.b, disk.seeds):
            if _region_key(A, b) not in known:
                self.base = self.base.with_region(A, b, seed)
                self._append(A, b)
                added += 1
        self._stamp = stamp
        return added

    def region(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self._A[k], self._b[k]

    def contains(self, points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """(len, n) bool."""
        p = np.atleast_2d(points)
        if not self._A:
            return np.zeros((0, len(p)), dtype=bool)
        if self._stacked is None or len(self._stacked[2]) != len(self._A):
            # all half-planes in one matrix: one product for every region (rebuilt after regions were added)
            sizes = np.array([len(b) for b in self._b])
            self._stacked = (np.vstack(self._A), np.concatenate(self._b), np.r_[0, np.cumsum(sizes)[:-1]])
        A, b, starts = self._stacked
        outside = np.logical_or.reduceat(p @ A.T > b + tol, starts, axis=1)   # (n, regions)
        return ~outside.T

    def runs(self, points: np.ndarray) -> tuple[list[tuple[int, int, int]] | None, int]:
        """Cover a path with runs ``(first, last, region)``: every point of a run lies in its region, and a run
        ends at the point where the next begins (that point lies in both regions, so the two regions meet
        there). Fewest runs. Returns (runs, -1), or (None, t) when no run reaches point t."""
        inside = self.contains(points)
        K, n = inside.shape
        self._jumps: dict[int, np.ndarray] = {}
        if K == 0 or not inside[:, 0].any():
            return None, 0
        INF = 10**9
        hop = np.where(self._adj, JUMP_COST, INF)  # between intersecting regions, off the path
        np.fill_diagonal(hop, INF)
        cost = np.where(inside[:, 0], 0, INF)
        switched_from = np.zeros((n, K), dtype=np.int64)   # region held before the switch at point t
        for t in range(n):
            avail = inside[:, t]
            best = int(np.argmin(np.where(avail, cost, INF)))
            after = np.where(avail & (cost > cost[best] + 1), cost[best] + 1, cost)
            switched_from[t] = np.where(after < cost, best, np.arange(K))
            cost = np.where(avail, after, INF)
            if t + 1 < n:
                stay = np.where(inside[:, t + 1], cost, INF)
                # jump from a region holding t to one holding t + 1: only the few regions with a finite cost can
                # give a finite jump, so only their rows of the hop matrix are read (the same minima)
                finite = np.flatnonzero(cost < INF)
                if len(finite):
                    via = cost[finite, None] + hop[finite]
                    row = np.argmin(via, axis=0)
                    jump_from = finite[row]
                    jump = np.where(inside[:, t + 1], via[row, np.arange(K)], INF)
                else:
                    jump_from = np.zeros(K, dtype=np.int64)
                    jump = np.full(K, INF)
                use_jump = jump < stay
                cost = np.where(use_jump, jump, stay)
                if use_jump.any():
                    self._jumps[(t + 1)] = np.where(use_jump, jump_from, -1)
                if cost.min() >= INF:
                    return None, t + 1
        region = int(np.argmin(cost))
        runs: list[tuple[int, int, int]] = []
        end = n - 1
        for t in range(n - 1, -1, -1):
            before = int(switched_from[t, region])
            if before != region:
                runs.append((t, end, region))
                end, region = t, before
            jumps = self._jumps.get(t)
            if t > 0 and jumps is not None and jumps[region] >= 0:
                # reached t by a jump from a region holding t - 1: the junction lies off the path, between them
                runs.append((t, end, region))
                end, region = t, int(jumps[region])
        runs.append((0, end, region))
        return runs[::-1], -1
