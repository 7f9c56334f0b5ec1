"""Approach and retreat paths for one base: single-base planning in R^2, timed with Ruckig.

Before the cooperative transport each robot drives from where it stands to its grasp base position; after release
it backs off. The base keeps its constant world yaw (docs/architecture.md), so its configuration space is R^2 and it
collides exactly where its centre lies in a C-space obstacle: obstacle (+) footprint grown by the margin. Obstacles are
every obstacle of the scene (tables too), the object's convex pieces at its pose on the table, and the other
robot standing still (its grown footprint (+) this one's).

Planning, the cheapest route that works first, every step counted against an ``ApproachBudget`` (grid cells,
regions grown, convex solves; a time limit as a safety net), over it a ``BudgetExceeded`` of stage
``approach_planning``: a straight Ruckig move (``cograsp.runtime.timing.point_to_point.move``) when the straight
segment is free; otherwise a 2 cm grid path (Dijkstra, kept off the obstacles: ``approach_regions.coarse_path``)
gives (1) its line-of-sight polyline, timed by 2-DoF Ruckig pieces that pass its corners at speed where the dense
check allows (stop-and-go otherwise), and (2) the few convex free regions that hold it (the scene's cover cut
around the object and the other robot, Iris grown where it leaves a gap: ``approach_regions``), along which
``GcsTrajectoryOptimization``'s convex restriction gives a smooth cubic path (path-continuous to second order where
it can, first order otherwise) whose control points, so whole segments, lie in the regions, timed along its arc
length within 90 % of the limits (``_time_chain``); the one that ends sooner is used. Only where (2) finds nothing
does GCS search its graph (``SolvePath``), over at most ``ApproachBudget.graph_regions`` regions along the grid
path: a solve cannot be interrupted, so it is bounded by the size of what it is given and by iterations.

Check: every 50 Hz setpoint is tested against the exact C-space obstacles (no region margin) and the map bounds,
and so is every chord between two consecutive setpoints (segment-polygon test): what a base fed those setpoints
sweeps stays free. The plan reports the smallest clearance bound found.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from cograsp.runtime.errors import TimingError
from cograsp.runtime.geometry.convex import ConvexPolygon
from cograsp.runtime.geometry.transforms import Pose2
from cograsp.runtime.mission.budget import Budget
from cograsp.runtime.mission.errors import BudgetExceeded, Stage, StageError
from cograsp.runtime.scene.situation import Situation
from cograsp.runtime.scene.world import object_pieces_in_world
from cograsp.runtime.timing.limits import USAGE, AxisLimits, LimitUsage, axis_limits, base_limits, limit_usage

RETREAT_DISTANCE = 0.6     # [m] how far a base backs off from the placed object
PARKING_CLEARANCE = 0.8    # [m] gap between a parking base's footprint and the table, the object, the other base
PARKING_STEP = 0.05        # [m] grid of parking candidates
ALPHAS = (0.3, 0.5, 0.7, 0.85)  # splits of the acceleration limit tried by the constant-bound timing
ROUNDED_PATHS = 5          # GCS rounding tries (with 3, a 1.4 m approach took a 3.2 m detour; 10: no better)
SHORTCUT_MARGIN = 0.005     # [m] a shortcut of the polyline keeps this far from the C-space obstacles
BOUND_GRID = 40             # path points per chain segment where the uniform timing's bounds are taken
JERK_ATTEMPTS = 4          # slower timings tried when the curvature makes the axis jerk exceed its share


GRAPH_SOLVER_ITERATIONS = 100   # Clarabel's interior-point iterations per convex solve of the capped graph


class ApproachError(StageError):
    """An approach cannot be planned: start or goal in collision, no path, bad limits. The message names the robot,
    the point and what is in the way."""

    stage = Stage.APPROACH_PLANNING


class StartPlacesError(ApproachError):
    """No start places for the robots (``parking_places``): too few free places, or its budget spent."""

    stage = Stage.START_PLACES


class ApproachBudget(NamedTuple):
    """What one approach may spend (``cograsp.runtime.mission.budget``; over it: ``BudgetExceeded``, stage
    ``approach_planning``). The work limits bound every step; the time limit is a wall-clock safety net.

    Attributes:
        grid_cells: cells of the 2 cm grid the coarse path searches (the map's area / 4 cm^2; 2e6: 28 x 28 m).
        regions_grown: Iris regions grown along the coarse path.
        solves: convex programs solved (each restriction along a few regions; a graph solve counts its roundings).
        graph_regions: the most regions GCS's graph search (``SolvePath``) is given, only where the few-region route
            found nothing; its size bounds the solve, which cannot be interrupted.
        time_limit: [s] checked between the steps.
    """

    grid_cells: int = 2_000_000
    regions_grown: int = 40
    solves: int = 8
    graph_regions: int = 16
    time_limit: float = 60.0

    def start(self, what: str) -> Budget:
        return Budget(Stage.APPROACH_PLANNING, what, {"grid_cells": self.grid_cells,
                                                      "regions_grown": self.regions_grown, "solves": self.solves},
                      self.time_limit)


class PathCheck(NamedTuple):
    """Attributes:
        setpoints: how many timed setpoints were tested; chords: how many segments between consecutive ones.
        clearance: smallest signed clearance bound [m] of a setpoint from the C-space obstacles and map bounds
            (> 0 free; a lower bound on the distance, exact depth inside).
        collisions: setpoints or chords found in collision (0 for every plan returned).
    """

    setpoints: int
    chords: int
    clearance: float
    collisions: int


class ApproachPlan(NamedTuple):
    """A timed approach of one base.

    Attributes:
        times: (n,) [s] every 1 / rate from 0; p: (n, 2) positions [m]; v: (n, 2) velocities [m/s].
        duration: [s]; length: path length [m] (sum of the chords).
        compute_time: planning and timing [s]; method: "straight" (one Ruckig move where the segment is free),
            "polyline" (the coarse grid path, shortcut by line of sight, one Ruckig piece per straight run, through
            the corners at speed where the check allows and at rest where it does not), "gcs" (GCS's smooth cubic
            path through the few regions that hold the grid path, timed along its arc length) or "gcs-graph" (the
            same from GCS's graph search over at most ``ApproachBudget.graph_regions`` regions, where the few-region
            route found nothing), whichever ends soonest.
        regions: convex regions the GCS used (0 for a straight move or a polyline alone); grown: regions grown by
            Iris for it.
        usage: largest share of the velocity, acceleration and jerk limits (finite differences at the rate).
        check: the collision check of the timed setpoints and chords.
        work: what it spent of its ``ApproachBudget`` (grid_cells, regions_grown, solves, s).
    """

    times: np.ndarray
    p: np.ndarray
    v: np.ndarray
    duration: float
    length: float
    compute_time: float
    method: str
    regions: int
    grown: int
    usage: LimitUsage
    check: PathCheck
    work: dict = {}


class Obstacle(NamedTuple):
    """A C-space obstacle for one base centre, with the name used in messages."""

    name: str
    cspace: ConvexPolygon


def approach_obstacles(situation: Situation, *, other_base=None, T_world_object: Pose2 | None = None,
                       other_name: str = "the other robot") -> list[Obstacle]:
    """Every C-space obstacle of one base: the scene's obstacles, the object's pieces at ``T_world_object``
    (default: its start pose; ``situation.T_world_object_start``) and the other robot at ``other_base`` (2,)."""
    geom = situation.geometry
    clear = geom.base_clearance
    out = [Obstacle(o.name, c) for o, c in zip(situation.scene.obstacles, geom.base_cspace_obstacles)]
    T = situation.T_world_object_start if T_world_object is None else T_world_object
    for k, piece in enumerate(object_pieces_in_world(situation.object, T)):
        out.append(Obstacle(f"the object {situation.object.name!r}" + (f" (piece {k})" if k else ""),
                            piece.minkowski_sum(clear)))
    if other_base is not None:
        p = _point("other_base", other_base)
        out.append(Obstacle(f"{other_name} at ({p[0]:.3f}, {p[1]:.3f})",
                            situation.robots.base.clearance_polygon(p).minkowski_sum(clear)))
    return out


def _point(name: str, value) -> np.ndarray:
    p = np.asarray(value, dtype=float).reshape(-1)
    if p.shape != (2,) or not np.isfinite(p).all():
        raise ApproachError(f"{name}: needs a finite (x, y) position [m], got {np.asarray(value).tolist()}")
    return p


def _check_limits(limits: AxisLimits | None, situation: Situation) -> AxisLimits:
    if limits is None:
        return base_limits(situation.robots)
    try:
        checked = axis_limits(limits.velocity, limits.acceleration, limits.jerk, 2, allow_unlimited=False)
    except TimingError as exc:
        raise ApproachError(f"limits: {exc} (a base needs 2 axes, x and y, each finite and > 0)") from None
    except (AttributeError, TypeError):
        raise ApproachError("limits: needs an AxisLimits (velocity, acceleration, jerk) with 2 axes, e.g. "
                            "cograsp.runtime.timing.limits.base_limits(robots)") from None
    return checked


def _collision_report(situation: Situation, obstacles: list[Obstacle], p: np.ndarray) -> str | None:
    """What a base at ``p`` overlaps and by how much, or None when it is free."""
    lo, hi = situation.geometry.base_center_bounds
    hits = []
    out_of_map = float(np.max(np.r_[lo - p, p - hi]))
    if out_of_map > 0:
        hits.append(f"leaves the map by {out_of_map:.3f} m (centres within [{lo[0]:.3f}, {hi[0]:.3f}] x "
                    f"[{lo[1]:.3f}, {hi[1]:.3f}])")
    for ob in obstacles:
        depth = -float(ob.cspace.signed_distance_bound(p)[0])
        if depth >= 0:
            hits.append(f"overlaps {ob.name} by {depth:.3f} m")
    return "; ".join(hits) or None


def check_path(situation: Situation, obstacles: list[Obstacle], p: np.ndarray) -> PathCheck:
    """Test setpoints (n, 2) and the chords between consecutive ones against ``obstacles`` and the map."""
    lo, hi = situation.geometry.base_center_bounds
    clearance = np.min(np.c_[p - lo, hi - p], axis=1)
    hit = clearance < 0
    chord_hit = np.zeros(max(len(p) - 1, 0), dtype=bool)
    for ob in obstacles:
        clearance = np.minimum(clearance, ob.cspace.signed_distance_bound(p))
        hit |= ob.cspace.contains(p)
        if len(p) > 1:
            chord_hit |= ob.cspace.intersects_segments(p[:-1], p[1:])
    return PathCheck(len(p), len(chord_hit), float(clearance.min()), int(hit.sum() + chord_hit.sum()))


def _straight_free(obstacles: list[Obstacle], p0: np.ndarray, p1: np.ndarray, margin: float) -> bool:
    """Whether the segment p0 -> p1 keeps ``margin`` [m] from every obstacle (the map is convex: no test)."""
    return not any(poly.intersects_segments(p0[None], p1[None])[0] for poly in _grown(obstacles, margin))


def _gcs_chain(regions: list, p_start: np.ndarray, p_goal: np.ndarray, limits: AxisLimits, continuity: int,
               order: int = 3, sequence: list[int] | None = None, time_limit: float | None = None):
    """Control points (M, order + 1, 2) of GCS's path of Bezier curves through ``regions`` (HPolyhedra), or None.
    With ``sequence`` (region indices from the start's to the goal's), the convex problem along those regions."""
    from pydrake.geometry.optimization import GraphOfConvexSetsOptions, Point
    from pydrake.planning import GcsTrajectoryOptimization
    from pydrake.solvers import ClarabelSolver, SolverOptions

    gcs = GcsTrajectoryOptimization(2)
    main = gcs.AddRegions(regions, order=order)
    source = gcs.AddRegions([Point(p_start)], order=0)
    target = gcs.AddRegions([Point(p_goal)], order=0)
    gcs.AddEdges(source, main)
    gcs.AddEdges(main, target)
    gcs.AddPathLengthCost()
    gcs.AddTimeCost()
    main.AddVelocityBounds(-USAGE * limits.velocity, USAGE * limits.velocity)
    for derivative in range(1, continuity + 1):
        gcs.AddPathContinuityConstraints(derivative)
    options = GraphOfConvexSetsOptions()
    options.solver = ClarabelSolver()  # Mosek is installed without a licence: name an open solver
    options.max_rounded_paths = ROUNDED_PATHS
    options.max_rounding_trials = 4 * ROUNDED_PATHS
    # every convex solve bounded in iterations (work) and, as a safety net, in seconds: a solve cannot be interrupted
    solver_options = SolverOptions()
    solver_options.SetOption(ClarabelSolver.id(), "max_iter", GRAPH_SOLVER_ITERATIONS)
    if time_limit is not None:
        solver_options.SetOption(ClarabelSolver.id(), "time_limit", max(float(time_limit), 0.1))
    options.solver_options = solver_options
    options.restriction_solver_options = solver_options
    if sequence is None:
        traj, result = gcs.SolvePath(source, target, options)
    else:
        vertices = main.Vertices()
        active = [source.Vertices()[0]] + [vertices[k] for k in sequence] + [target.Vertices()[0]]
        traj, result = gcs.SolveConvexRestriction(active, options)
    if not result.is_success():
        return None
    segments = [traj.segment(k).control_points().T for k in range(traj.get_number_of_segments())]
    kept = [c for c in segments if c.shape == (order + 1, 2)]
    return np.array(kept) if kept else None


def _time_chain(C: np.ndarray, limits: AxisLimits, rate: float):
    """(times, p, v, usage) of the path through control points (M, 4, 2), within ``USAGE`` of every limit: the
    quickest of the timings that pass the finite-difference check at ``rate``.

    * ``cograsp.runtime.timing.time_path``: a speed bound that follows the curvature (its online speed cap can chatter
      and break the jerk share; then it is not used);
    * ``approach_timing.time_arc``: piecewise offline Ruckig on the arc length, for three splits of the
      acceleration limit, slowed until the axis jerk from the curvature fits;
    * ``_time_uniform``: one offline Ruckig on the chain parameter with constant bounds (the fallback)."""
    from cograsp.runtime.mission.approach_timing import time_arc
    from cograsp.runtime.planning.bezier import Chain
    from cograsp.runtime.timing.path_following import time_path

    found = []
    try:
        timed = time_path(Chain(C, 1.0), limits, rate)
        used = limit_usage(timed.q, 1.0 / rate, limits)
        if max(used) <= USAGE:
            found.append((timed.times, timed.q, timed.dq, used))
    except TimingError:
        pass
    for alpha in (0.5, 0.3, 0.7):
        scale = 1.0
        for _ in range(JERK_ATTEMPTS):
            timed = time_arc(C, limits.scaled(USAGE * scale), rate, alpha)
            if timed is None:
                break
            used = limit_usage(timed[1], 1.0 / rate, limits)
            if max(used) <= USAGE:
                found.append((*timed, used))
                break
            scale *= min(0.95, (USAGE / max(used)) ** (1 / 3))
    scale = 1.0
    for _ in range(JERK_ATTEMPTS):
        times, q, dq = _time_uniform(C, limits.scaled(USAGE * scale), rate)
        used = limit_usage(q, 1.0 / rate, limits)
        if max(used) <= USAGE:
            found.append((times, q, dq, used))
            break
        # the curvature's share of the jerk grows with the third power of the speed
        scale *= min(0.9, (USAGE / max(used)) ** (1 / 3))
    if not found:
        raise ApproachError(f"timing: the path's limit usage stays at {max(used):.2f} after {JERK_ATTEMPTS} slower "
                            f"timings (allowed {USAGE:.2f}; velocity {used.velocity:.2f}, acceleration "
                            f"{used.acceleration:.2f}, jerk {used.jerk:.2f})")
    return min(found, key=lambda f: f[0][-1])


def _time_uniform(C: np.ndarray, limits: AxisLimits, rate: float):
    """(times, q, dq): one offline 1-DoF Ruckig on the chain parameter s in [0, M] with constant bounds, so that
    every axis keeps |q_s s_dot| <= V, |q_ss| s_dot^2 <= (1 - alpha) A, |q_s s_ddot| <= alpha A and
    |q_s s_dddot| <= what the curvature terms leave of J, with the split alpha of ``ALPHAS`` that ends soonest.
    The chain is C2 in s and evaluated exactly (no arc-length table, whose linear interpolation shows up as
    jerk)."""
    import ruckig

    from cograsp.runtime.planning.bezier import Chain
    from cograsp.runtime.timing.path import ChainPath
    path = ChainPath(Chain(C, 1.0))
    points = path.at(np.linspace(0.0, path.length, len(C) * BOUND_GRID + 1))
    d1 = np.maximum(np.abs(points.dq).max(axis=0), 1e-9)
    d2 = np.maximum(np.abs(points.ddq).max(axis=0), 1e-12)
    d3 = np.maximum(np.abs(points.dddq).max(axis=0), 1e-12)
    best = None
    for alpha in ALPHAS:  # the share of the acceleration left to s_ddot (the rest bounds the curvature term)
        v_cap = float(min(np.min(limits.velocity / d1), np.min(np.sqrt((1 - alpha) * limits.acceleration / d2)),
                          np.min(np.cbrt(0.25 * limits.jerk / d3))))
        a_cap = float(np.min(alpha * limits.acceleration / d1))
        # what is left of the jerk after the q_sss s_dot^3 and 3 q_ss s_dot s_ddot terms
        j_left = limits.jerk - d3 * v_cap**3 - 3 * d2 * v_cap * a_cap
        j_cap = float(np.min(np.maximum(j_left, 0.05 * limits.jerk) / d1))
        inp = ruckig.InputParameter(1)
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
        inp.target_position, inp.target_velocity, inp.target_acceleration = [path.length], [0.0], [0.0]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v_cap], [a_cap], [j_cap]
        traj = ruckig.Trajectory(1)
        try:
            ruckig.Ruckig(1).calculate(inp, traj)
        except ruckig.RuckigError as exc:
            raise ApproachError(f"timing: Ruckig could not time the path: {exc}") from exc
        if best is None or traj.duration < best.duration:
            best = traj
    traj = best
    times = np.arange(int(np.ceil(traj.duration * rate - 1e-9)) + 1) / rate
    s, s_dot = np.zeros(len(times)), np.zeros(len(times))
    for k, t in enumerate(times):
        p, v, _ = traj.at_time(min(t, traj.duration))
        s[k], s_dot[k] = p[0], v[0]
    at = path.at(np.clip(s, 0.0, path.length))
    return times, at.q, at.dq * s_dot[:, None]


def plan_approach(situation: Situation, p_start, p_goal, *, other_base=None, limits: AxisLimits | None = None,
                  rate: float = 50.0, T_world_object: Pose2 | None = None, robot: str = "robot",
                  other_name: str = "the other robot", budget: ApproachBudget | None = None) -> ApproachPlan:
    """A collision-free, timed path of one base from rest at ``p_start`` (2,) [m] to rest at ``p_goal`` (2,) [m].

    The cheapest route that works first: a straight move where the segment is free; else the coarse grid path
    (Dijkstra on 2 cm cells, off the obstacles), which gives (1) its line-of-sight polyline, timed through its
    corners, and (2) the few regions that hold it (grown by Iris where the cover leaves a gap), along which GCS's
    convex restriction gives a smooth cubic path; the timed path that ends sooner is used. Only where neither gives
    a path does GCS search its graph, over at most ``budget.graph_regions`` regions along the grid path, each solve
    bounded in iterations.

    Args:
        other_base: (2,) the other robot's base centre [m] (it stands still), or None.
        limits: per-axis (x, y) limits [m/s, m/s^2, m/s^3]; default the robots config's (what the drivers clamp
            to) with ``DEFAULT_BASE_JERK``. The timing uses 90 % of each.
        rate: setpoint rate [Hz].
        T_world_object: the object's pose (default its start pose on the table).
        robot, other_name: names used in error messages.
        budget: what the planning may spend (default ``ApproachBudget()``).
    Raises:
        ApproachError: start or goal in collision (what it overlaps and by how much), no path, bad limits.
        BudgetExceeded: over ``budget`` (stage ``approach_planning``, the unit and the numbers in the message).
    """
    from cograsp.runtime.mission.approach_regions import (
        ApproachRegionBuilder,
        ApproachRegions,
        coarse_path,
        grid_cells,
    )
    from cograsp.runtime.timing.point_to_point import move

    t0 = time.perf_counter()
    work = (budget or ApproachBudget()).start(f"approach {robot}")
    p_start, p_goal = _point("p_start", p_start), _point("p_goal", p_goal)
    limits = _check_limits(limits, situation)
    if not np.isfinite(rate) or not 1.0 <= rate <= 1000.0:
        raise ApproachError(f"rate: {rate:g} Hz is not allowed (must be within [1, 1000] Hz)")
    obstacles = approach_obstacles(situation, other_base=other_base, T_world_object=T_world_object,
                                   other_name=other_name)
    base = situation.robots.base
    for what, p in (("start", p_start), ("goal", p_goal)):
        report = _collision_report(situation, obstacles, p)
        if report:
            raise ApproachError(f"{robot}: {what} ({p[0]:.3f}, {p[1]:.3f}) is in collision: the base (footprint "
                                f"{base.footprint[0]:.3f} x {base.footprint[1]:.3f} m + {base.margin:.3f} m margin) "
                                f"{report}")
    n_regions = grown = 0
    route = f"from ({p_start[0]:.3f}, {p_start[1]:.3f}) to ({p_goal[0]:.3f}, {p_goal[1]:.3f})"
    if _straight_free(obstacles, p_start, p_goal, 1e-3):
        method = "straight"
        timed = move(p_start, p_goal, limits, rate=rate)
        times, p, v, used = timed.times, timed.q, timed.dq, timed.usage
        check = check_path(situation, obstacles, p)
    else:
        extras = [ob.cspace for ob in obstacles[len(situation.scene.obstacles):]]
        builder = ApproachRegionBuilder(situation.scene, extras)
        work.spend("grid_cells", grid_cells(builder), "the coarse grid path")
        coarse = coarse_path(builder, p_start, p_goal)
        if coarse.points is None:
            raise ApproachError(f"{robot}: no path {route}: {coarse.reason}")
        work.check("the grid path found")
        regions = ApproachRegions(situation.scene, extras, near=coarse.points)
        grown_obstacles = _grown(obstacles, SHORTCUT_MARGIN)
        timings = []
        # (1) the grid path's line of sight: no regions, no solver
        timings.append(("polyline", _time_polyline(_shortcut(coarse.points, grown_obstacles), limits, rate,
                                                   situation, obstacles)))
        # (2) the few regions that hold the grid path, and the smooth path along them
        why = regions.grow_along(coarse.points, work)
        C = None
        if not why:
            runs, _ = regions.library.runs(coarse.points)
            polys = regions.polyhedra([r[2] for r in runs])
            C = _smooth(polys, p_start, p_goal, limits, work, list(range(len(polys))))
            n_regions = len(polys)
            if C is not None:
                timings.append(("gcs", _time_chain(C, limits, rate)))
        grown = regions.grown
        found = _checked(timings, situation, obstacles, p_start, p_goal)
        # (3) only where (1) and (2) found nothing: GCS's graph search over a capped set of regions along the path
        if not found and len(regions.library):
            polys = _along(regions, coarse.points, (budget or ApproachBudget()).graph_regions)
            C = _smooth(polys, p_start, p_goal, limits, work, None) if polys else None
            if C is not None:
                n_regions = len(polys)
                found = _checked([("gcs-graph", _time_chain(C, limits, rate))], situation, obstacles, p_start,
                                 p_goal)
        if not found:
            raise ApproachError(f"{robot}: no path {route}: the timed paths collide"
                                + (f"; {why}" if why else ""))
        method, times, p, v, used, check = min(found, key=lambda f: f[1][-1])
    p[0], p[-1] = p_start, p_goal  # exact rest points (the timing ends there to round-off)
    v[0], v[-1] = 0.0, 0.0
    if method == "straight" and check.collisions:
        raise ApproachError(f"{robot}: the timed {method} path has {check.collisions} setpoints or chords in "
                            f"collision (clearance {check.clearance:.4f} m)")
    length = float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
    return ApproachPlan(times, p, v, float(times[-1]), length, time.perf_counter() - t0, method, n_regions, grown,
                        used, check, work.as_dict())


def _checked(timings, situation, obstacles, p_start, p_goal) -> list:
    """(name, times, p, v, usage, check) of the timed paths whose setpoints and chords are free, at exact rest
    at both ends."""
    found = []
    for name, (times, p, v, used) in timings:
        p[0], p[-1] = p_start, p_goal
        v[0], v[-1] = 0.0, 0.0
        check = check_path(situation, obstacles, p)
        if not check.collisions:
            found.append((name, times, p, v, used, check))
    return found


def _smooth(polys: list, p_start, p_goal, limits, work: Budget, sequence: list[int] | None) -> np.ndarray | None:
    """Control points (M, 4, 2) of GCS's smooth cubic path through ``polys`` (along ``sequence`` when given, else
    the graph search), with second-order path continuity (continuous curvature, bounded jerk) where the regions
    allow it, else first order; or None. Each solve is counted (a graph search with its roundings)."""
    for continuity in (2, 1):
        work.spend("solves", 1 if sequence is not None else 1 + ROUNDED_PATHS,
                   f"GCS over {len(polys) if sequence is None else len(sequence)} regions")
        C = _gcs_chain(polys, p_start, p_goal, limits, continuity, sequence=sequence,
                       time_limit=work.remaining() / (1 + ROUNDED_PATHS))
        if C is not None:
            return C
    return None


def _along(regions, points: np.ndarray, cap: int) -> list:
    """At most ``cap`` regions (HPolyhedra) of ``regions`` that hold points of the grid path, in path order."""
    from pydrake.geometry.optimization import HPolyhedron

    inside = regions.library.contains(points)
    order: list[int] = []
    for t in range(inside.shape[1]):
        for k in np.flatnonzero(inside[:, t]).tolist():
            if k not in order:
                order.append(k)
    return [HPolyhedron(*regions.library.region(k)) for k in order[:cap]]


def _polyline_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _corners(points: np.ndarray) -> np.ndarray:
    """The polyline (n, 2) without repeated points and without points where it goes straight on."""
    keep = [points[0]]
    for k in range(1, len(points)):
        if np.linalg.norm(points[k] - keep[-1]) > 1e-6:
            keep.append(points[k])
    out = [keep[0]]
    for k in range(1, len(keep) - 1):
        a, b = keep[k] - out[-1], keep[k + 1] - keep[k]
        if abs(a[0] * b[1] - a[1] * b[0]) > 1e-6 * np.linalg.norm(a) * np.linalg.norm(b) or a @ b < 0:
            out.append(keep[k])
    out.append(keep[-1])
    return np.array(out)


def _grown(obstacles: list[Obstacle], margin: float) -> list[ConvexPolygon]:
    """The C-space obstacles grown by ``margin`` [m] (a square: a lower bound on the clearance kept)."""
    box = ConvexPolygon.box((0, 0), (2 * margin, 2 * margin))
    return [ob.cspace.minkowski_sum(box) for ob in obstacles]


def _shortcut(points: np.ndarray, grown: list[ConvexPolygon]) -> np.ndarray:
    """The polyline through ``points`` with points skipped where the straight segment past them meets none of the
    ``grown`` obstacles: from each kept point, the farthest point in sight (all tested at once)."""
    out, k = [points[0]], 0
    while k < len(points) - 1:
        ends = points[k + 1:]
        blocked = np.zeros(len(ends), dtype=bool)
        for poly in grown:
            blocked |= poly.intersects_segments(np.repeat(points[k][None], len(ends), axis=0), ends)
        free = np.flatnonzero(~blocked)
        k = k + 1 + (int(free[-1]) if len(free) else 0)
        out.append(points[k])
    return _corners(np.array(out))


def _time_polyline(corners: np.ndarray, limits: AxisLimits, rate: float, situation: Situation,
                   obstacles: list[Obstacle]):
    """(times, p, v, usage) along the polyline: through its corners at speed where the check allows
    (``approach_timing.time_corners``), else one Ruckig move per straight piece, at rest at every corner."""
    from cograsp.runtime.mission.approach_timing import time_corners
    from cograsp.runtime.timing.point_to_point import move

    def clear(points: np.ndarray) -> bool:
        return check_path(situation, obstacles, points).collisions == 0

    timed = time_corners(corners, limits.scaled(USAGE), rate, clear) if len(corners) > 2 else None
    if timed is not None:
        used = limit_usage(timed[1], 1.0 / rate, limits)
        if max(used) <= USAGE + 1e-6:
            return (*timed, used)
    moves = [move(a, b, limits, rate=rate) for a, b in zip(corners[:-1], corners[1:])]
    q = np.vstack([moves[0].q] + [m.q[1:] for m in moves[1:]])
    dq = np.vstack([moves[0].dq] + [m.dq[1:] for m in moves[1:]])
    times = np.arange(len(q)) / rate
    return times, q, dq, limit_usage(q, 1.0 / rate, limits)


def retreat(situation: Situation, p_base, *, T_world_object: Pose2, other_base=None,
            distance: float = RETREAT_DISTANCE, limits: AxisLimits | None = None, rate: float = 50.0,
            robot: str = "robot", budget: ApproachBudget | None = None) -> ApproachPlan:
    """Back a base off from ``p_base`` (2,), away from the placed object at ``T_world_object``, by ``distance`` [m]
    (directions turned up to 150 degrees from straight away, and shorter distances down to 0.3 of it, are tried in
    a fixed order). A base up to ``RETREAT_START_SLACK`` outside the base-centre bounds starts from inside them."""
    p_base = _point("p_base", p_base)
    lo, hi = situation.geometry.base_center_bounds
    inside = np.clip(p_base, lo, hi)
    if float(np.max(np.abs(inside - p_base))) <= RETREAT_START_SLACK:
        p_base = inside
    if not np.isfinite(distance) or distance <= 0:
        raise ApproachError(f"distance: {distance:g} m is not allowed (must be > 0)")
    centre = T_world_object.apply(situation.object.polygon).mean(axis=0)
    away = p_base - centre
    heading = math.atan2(away[1], away[0])
    obstacles = approach_obstacles(situation, other_base=other_base, T_world_object=T_world_object)
    last = "every target is in collision"
    for scale in (1.0, 0.75, 0.5, 0.3):
        # past 90 degrees last: sideways along the object (its footprint is an obstacle of the check) out of a corner
        for turn in (0, 20, -20, 40, -40, 60, -60, 90, -90, 120, -120, 150, -150):
            a = heading + math.radians(turn)
            target = p_base + scale * distance * np.array([math.cos(a), math.sin(a)])
            if _collision_report(situation, obstacles, target) is not None:
                continue
            try:
                return plan_approach(situation, p_base, target, other_base=other_base, limits=limits, rate=rate,
                                     T_world_object=T_world_object, robot=robot, budget=budget)
            except ApproachError as exc:
                last = str(exc)
    raise ApproachError(f"{robot}: no retreat from ({p_base[0]:.3f}, {p_base[1]:.3f}) within {distance:.2f} m "
                        f"({last})")


def _footprints(situation: Situation, centres: np.ndarray) -> np.ndarray:
    """(n, 4, 2) grown footprints at base centres (n, 2)."""
    return situation.robots.base.clearance_polygon().vertices[None] + centres[:, None, :]


#: [m] the planner's chain may end a base on the bound of the base centres (its own tolerance): a retreat starts
#: from the nearest point inside when the base stands this close outside
RETREAT_START_SLACK = 0.005
PARKING_APPROACHES = 40   # approaches ``parking_places`` plans at most (one per place tried) before giving up


def parking_places(situation: Situation, count: int = 2, clearance: float = PARKING_CLEARANCE,
                   limits: AxisLimits | None = None, *, approaches: int = PARKING_APPROACHES,
                   time_limit: float = math.inf, approach_budget: ApproachBudget | None = None) -> np.ndarray:
    """(count, 2) free base positions [m] near the start table: each footprint (with margin) at least ``clearance``
    [m] from the table, the object and the other places, as close to the table as that allows, the arm in its home
    posture clear of every wall and table (``ArmCheck.posture_gaps``, as the twin starts it); from each an
    approach exists to the nearest grasp base position (checked with ``plan_approach``) with the place before it
    parked, and no place cuts an earlier one off (each earlier approach is checked again with the new place parked).
    Deterministic: candidates on a fixed grid, ordered by their gap to the table, then by position.

    Bounded (stage ``start_places``): at most ``approaches`` approaches are planned, each within
    ``approach_budget`` (a place whose approach fails or spends its budget is passed over), all within
    ``time_limit`` [s]; past either a ``BudgetExceeded``, and too few places a ``StartPlacesError``."""
    from cograsp.runtime.arm.poses import home_posture
    from cograsp.runtime.geometry.convex import batch_distances
    from cograsp.runtime.grasping.candidates import sample_grasp_candidates
    from cograsp.runtime.planning.arm_check import ArmCheck

    if not isinstance(count, int) or count < 1:
        raise StartPlacesError(f"count: {count!r} is not allowed (must be an integer >= 1)")
    if not np.isfinite(clearance) or clearance < 0:
        raise StartPlacesError(f"clearance: {clearance:g} m is not allowed (must be >= 0)")
    geom = situation.geometry
    table = situation.scene.obstacle(situation.start_table).polygon if situation.start_table else None
    near = [p.vertices for p in object_pieces_in_world(situation.object, situation.T_world_object_start)]
    if table is not None:
        near.append(table.vertices)
    lo, hi = geom.base_center_bounds
    xs = np.arange(lo[0], hi[0] + 1e-9, PARKING_STEP)
    ys = np.arange(lo[1], hi[1] + 1e-9, PARKING_STEP)
    grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    obstacles = approach_obstacles(situation)
    free = geom.base_free(grid)
    for ob in obstacles:
        free &= ~ob.cspace.contains(grid)
    grid = grid[free]
    feet = _footprints(situation, grid)
    gap = np.min([batch_distances(feet, v) for v in near], axis=0)
    ok = gap >= clearance
    grid, gap = grid[ok], gap[ok]
    candidates = sample_grasp_candidates(situation)
    # the arm waits in its home posture, reaching past the footprint: it must clear the walls and tables too
    arm = ArmCheck(situation, candidates)
    ok = arm.posture_gaps(grid, home_posture()) >= arm.clearance
    grid, gap = grid[ok], gap[ok]
    order = np.lexsort((grid[:, 1], grid[:, 0], np.round(gap, 6)))
    bases = candidates.p_world_base
    chosen: list[np.ndarray] = []
    work = Budget(Stage.START_PLACES, f"{count} start places", {"approaches": approaches}, time_limit)
    skipped = 0
    for k in order:
        p = grid[k]
        if chosen and np.min(batch_distances(_footprints(situation, np.array(chosen)),
                                             _footprints(situation, p[None])[0])) < clearance:
            continue
        if len(bases):
            # p's approach with the place before it parked, and each earlier place's with p parked: a robot
            # parked in a passage must not cut another off from the table
            routes = [(p, chosen[-1] if chosen else None)] + [(q, p) for q in chosen]
            budget = approach_budget or ApproachBudget()
            blocked = False
            for start, other in routes:
                goal = bases[int(np.argmin(np.linalg.norm(bases - start, axis=1)))]
                work.spend("approaches", 1, f"{len(chosen)} found, {skipped} passed over")
                try:
                    plan_approach(situation, start, goal, other_base=other, limits=limits,
                                  budget=budget._replace(time_limit=min(budget.time_limit,
                                                                        max(work.remaining(), 0.0))))
                except StageError as exc:
                    if isinstance(exc, BudgetExceeded) and exc.unit == "s" and work.remaining() <= 0:
                        work.check()  # the stage's own time limit, not the approach's
                    blocked = True
                    break
            if blocked:
                skipped += 1
                continue
        chosen.append(p)
        if len(chosen) == count:
            return np.array(chosen)
    raise StartPlacesError(f"parking_places: found {len(chosen)} of {count} free places keeping {clearance:.2f} m "
                           f"from the table {situation.start_table!r}, the object and each other")
