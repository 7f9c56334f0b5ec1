"""A dense, exact re-check of a planned trajectory: nothing leaves the planner without passing it.

At ``samples_per_segment`` points per segment (50 by default; a chain whose segments are all short gets fewer: as
many as keep every base, the object's origin and its grasp points within ``DENSE_SPACING`` of the next sample, in
steps of 7 and at least ``MIN_SAMPLES_PER_SEGMENT``) it checks, with exact polygon geometry rather than the
planner's regions and samples: bases (footprint + margin) inside the map, clear of every obstacle, of the object
and of each other; the object clear of the walls and inside the map; reach annulus (6b, 6c); formation radius (6d);
the yaw window; each grasp's bearing from its arm base within what joint 1 follows; start, goal and rest conditions;
C1 continuity at the junctions. Tolerances: 1 mm and 1e-3 rad. Given an ``ArmCheck``, a chain that passes all
that is then checked arm by arm (``cograsp.runtime.planning.arm_check``: reach along the trajectory, link clearance).

``screen=True`` first runs the same checks at a subset of the dense samples (8 per segment for 50: every seventh);
any violation there is a violation of the dense check, so the verdict is the same and a failing trajectory costs
about a sixth. The planner screens the direct routes, most of which fail.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cograsp.runtime.geometry.convex import ConvexPolygon, batch_penetration
from cograsp.runtime.geometry.transforms import rotate_points
from cograsp.runtime.planning.arm_check import ArmCheck
from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.planning.formation import PairFormation, grasp_bearings
from cograsp.runtime.scene.situation import Situation
from cograsp.runtime.scene.world import scene_geometry

LENGTH_TOL = 1e-3   # [m]
ANGLE_TOL = 1e-3    # [rad]
MIN_SAMPLES_PER_SEGMENT = 15
DENSE_SPACING = 0.005   # [m] the most a point moves between two dense samples of a chain of short segments
_PAD = 1e-9         # [m] broad-phase boxes grown by this much against rounding


class Violation(NamedTuple):
    kind: str
    time: float
    amount: float
    detail: str


class RecheckResult(NamedTuple):
    ok: bool
    violations: list[Violation]
    samples: int

    @property
    def first(self) -> Violation | None:
        return min(self.violations, key=lambda v: v.time) if self.violations else None


def cspace_depth(cspace: ConvexPolygon, p_world_base: np.ndarray) -> np.ndarray:
    """(n,) [m] how deep each base footprint (centres (n, 2)) overlaps the obstacle whose configuration-space
    obstacle is ``cspace`` (obstacle (+) grown footprint): the least translation that separates them is the centre's
    depth inside ``cspace``, 0 outside. The same as ``batch_penetration`` of the footprints, at a fraction of the
    cost (the bases keep their world yaw, so the footprint is one fixed box)."""
    return np.maximum(-cspace.signed_distance_bound(p_world_base), 0.0)


def dense_samples(situation: Situation, chain: Chain, samples_per_segment: int) -> int:
    """Samples per segment of the dense check (see the module docstring): ``samples_per_segment``, or fewer where
    the longest segment is short. A Bezier segment is no longer than its control polygon, and an object point
    ``radius`` from the object's origin moves at most ``radius`` times the turn."""
    C = chain.control_points
    poly = np.abs(np.diff(C, axis=1))                                   # (M, 3, 7)
    radius = max(float(np.linalg.norm(situation.object.polygon, axis=1).max()), 0.0)
    length = np.max([np.linalg.norm(poly[..., 2 * k:2 * k + 2], axis=2).sum(axis=1) for k in range(3)], axis=0)
    length = float((length + radius * poly[..., 6].sum(axis=1)).max())
    need = 7 * int(math.ceil(length / DENSE_SPACING / 7)) + 1           # in steps of 7: screens of 8
    return int(min(max(samples_per_segment, MIN_SAMPLES_PER_SEGMENT), max(need, MIN_SAMPLES_PER_SEGMENT)))


def screen_samples(samples_per_segment: int) -> int:
    """The most samples per segment, at most 10, that are all among ``samples_per_segment`` evenly spaced ones
    (both ends included): (n - 1) must divide (samples_per_segment - 1)."""
    return max(n for n in range(2, 11) if (samples_per_segment - 1) % (n - 1) == 0)


def recheck(situation: Situation, formation: PairFormation, chain: Chain,
            samples_per_segment: int = 50, screen: bool = False,
            arm: ArmCheck | None = None, fail_fast: bool = False) -> RecheckResult:
    """Every constraint at ``samples_per_segment`` samples per segment (at least 50). ``screen``: check a subset
    of those samples first and return its failure, which lists only the violations found there (see the module
    docstring). ``arm``: then, on a chain that passed, the arms (``cograsp.runtime.planning.arm_check``). ``fail_fast``:
    the checks run in groups, cheapest first (boundary conditions, reach, formation and yaw, the bases, the
    object), and a failing trajectory is reported by the first group that fails: the same verdict, fewer
    violations listed."""
    samples_per_segment = dense_samples(situation, chain, samples_per_segment)
    if screen:
        coarse = _check(situation, formation, chain, screen_samples(samples_per_segment), fail_fast)
        if not coarse.ok:
            return coarse
    result = _check(situation, formation, chain, samples_per_segment, fail_fast)
    if not result.ok or arm is None:
        return result
    arms = arm.check(formation, chain)
    if arms.ok:
        return result
    return RecheckResult(False, [Violation(*v) for v in arms.violations], result.samples)


def check_at(situation: Situation, formation: PairFormation, chain: Chain, samples_per_segment: int
             ) -> RecheckResult:
    """The base and object checks at exactly ``samples_per_segment`` samples per segment (no screen, no spacing
    rule): the independent, denser reference that tests and audits hold the re-check to."""
    return _check(situation, formation, chain, samples_per_segment)


def _check(situation: Situation, formation: PairFormation, chain: Chain, samples_per_segment: int,
           fail_fast: bool = False) -> RecheckResult:
    """``fail_fast``: stop after the first group of checks (cheapest first) that finds a violation."""
    t, q, dq = chain.sample_motion(samples_per_segment)
    violations: list[Violation] = []

    def report(kind: str, amount: np.ndarray, tol: float, detail: str) -> None:
        bad = np.flatnonzero(amount > tol)
        if len(bad):
            k = bad[0]
            violations.append(Violation(kind, float(t[k]), float(amount[k]), detail))

    scene = situation.scene
    geometry = scene_geometry(scene)
    base = situation.robots.base
    half = 0.5 * np.array(base.footprint) + base.margin
    corners = ConvexPolygon.box((0, 0), 2 * half, base.yaw).vertices

    # broad phase: a segment stays inside the bounding box of its control points (Bezier), so samples of segments
    # whose box cannot reach an obstacle are apart from it; only the others are tested (same values, 0 elsewhere)
    C = chain.control_points
    S = samples_per_segment
    steps = np.arange(S)

    def samples_of(segments: np.ndarray) -> np.ndarray:
        return (segments[:, None] * S + steps[None, :]).ravel()

    def segments_meeting(seg_lo: np.ndarray, seg_hi: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        return np.flatnonzero(np.all(seg_lo <= hi + _PAD, axis=1) & np.all(seg_hi >= lo - _PAD, axis=1))

    yaw = q[:, 6]
    # boundary conditions and continuity
    end = len(t) - 1
    report("start", np.r_[np.abs(q[0] - formation.q0).max(), np.zeros(end)], LENGTH_TOL, "q(0) != q0")
    goal_err = np.zeros(len(t))
    goal_err[end] = np.linalg.norm(q[end, 4:6] - np.asarray(situation.p_world_goal))
    if situation.goal_yaw is not None:
        goal_err[end] = max(goal_err[end], abs(q[end, 6] - situation.goal_yaw))
    report("goal", goal_err, LENGTH_TOL, "the object does not end at the goal")
    rest = np.zeros(len(t))
    rest[0], rest[end] = np.abs(dq[0]).max(), np.abs(dq[end]).max()
    report("rest", rest, LENGTH_TOL, "non-zero velocity at the start or the end")
    if len(C) > 1:
        jump = np.zeros(len(t))
        gap = (np.abs(C[1:, 0] - C[:-1, 3]).max(axis=1)
               + np.abs((C[1:, 1] - C[1:, 0]) - (C[:-1, 3] - C[:-1, 2])).max(axis=1))
        jump[np.arange(1, len(C)) * samples_per_segment] = gap
        report("continuity", jump, LENGTH_TOL, "the chain is not C1 at a junction")
    if fail_fast and violations:
        return RecheckResult(False, violations, len(t))

    # annulus and formation, as lengths
    r_min, r_max = formation.reach
    grasps = rotate_points(formation.p_object_grasp, yaw) + q[:, None, 4:6]   # (n, 2, 2) world
    places = rotate_points(formation.p_object_base, yaw) + q[:, None, 4:6]
    for i in range(2):
        dist = np.linalg.norm(q[:, 2 * i:2 * i + 2] - grasps[:, i], axis=1)
        report(f"robot{i + 1}_reach", np.maximum(r_min - dist, 0) + np.maximum(dist - r_max, 0), LENGTH_TOL,
               f"robot {i + 1} outside its reach band [{r_min}, {r_max}] m")
        form = np.linalg.norm(q[:, 2 * i:2 * i + 2] - places[:, i], axis=1)
        report(f"robot{i + 1}_formation", np.maximum(form - formation.formation_radius[i], 0), LENGTH_TOL,
               f"robot {i + 1} farther than {formation.formation_radius[i]:.3f} m from its formation place")
    lo, hi = formation.yaw_range
    if not formation.turns_freely:
        turn = yaw - formation.q0[6]
        report("yaw_window", np.maximum(np.maximum(lo - turn, turn - hi), 0), ANGLE_TOL,
               f"the object turns outside the pair's yaw range [{np.degrees(lo):.0f}, {np.degrees(hi):.0f}] deg")
    bearings = np.unwrap(grasp_bearings(situation, q, formation.p_object_grasp), axis=0)
    for i in range(2):
        b_lo, b_hi = formation.bearing_range[i]
        if b_lo > -np.pi or b_hi < np.pi:
            turn = bearings[:, i] - bearings[0, i]
            report(f"robot{i + 1}_bearing", np.maximum(np.maximum(b_lo - turn, turn - b_hi), 0), ANGLE_TOL,
                   f"robot {i + 1}'s grasp turns outside what its arm's joint 1 follows"
                   f" [{np.degrees(b_lo):.0f}, {np.degrees(b_hi):.0f}] deg")

    if fail_fast and violations:
        return RecheckResult(False, violations, len(t))

    # bases: map bounds, obstacles, each other
    cspace_lo, cspace_hi = geometry.base_cspace_boxes
    for i in range(2):
        box = (q[:, 2 * i:2 * i + 2] + corners.min(axis=0), q[:, 2 * i:2 * i + 2] + corners.max(axis=0))
        out = np.maximum(scene.lower - box[0], box[1] - scene.upper).max(axis=1)
        report(f"base{i + 1}_outside_map", np.maximum(out, 0.0), LENGTH_TOL, f"robot {i + 1} leaves the map")
        seg_lo, seg_hi = C[:, :, 2 * i:2 * i + 2].min(axis=1), C[:, :, 2 * i:2 * i + 2].max(axis=1)
        # (M, obstacles): the segment boxes against every c-space box at once (the same comparisons as
        # segments_meeting, one obstacle at a time)
        meets = (np.all(seg_lo[:, None, :] <= cspace_hi[None] + _PAD, axis=2)
                 & np.all(seg_hi[:, None, :] >= cspace_lo[None] - _PAD, axis=2))
        for n in np.flatnonzero(meets.any(axis=0)):
            o, cspace = scene.obstacles[n], geometry.base_cspace_obstacles[n]
            idx = samples_of(np.flatnonzero(meets[:, n]))
            depth = np.zeros(len(t))
            depth[idx] = cspace_depth(cspace, q[idx, 2 * i:2 * i + 2])
            report(f"base{i + 1}_hits_{o.name}", depth, LENGTH_TOL,
                   f"robot {i + 1} footprint overlaps {o.kind} {o.name}")
    d = np.abs(q[:, 0:2] - q[:, 2:4])
    overlap = np.minimum(2 * half[0] - d[:, 0], 2 * half[1] - d[:, 1])
    report("bases_collide", np.maximum(overlap, 0.0), LENGTH_TOL, "the two footprints overlap")

    if fail_fast and violations:
        return RecheckResult(False, violations, len(t))

    # object: walls and map (for samples of segments whose box, grown by the object's radius, leaves the map or
    # meets a wall), and against the bases
    obj = situation.object
    radius = float(np.linalg.norm(obj.polygon, axis=1).max())
    seg_lo, seg_hi = C[:, :, 4:6].min(axis=1) - radius, C[:, :, 4:6].max(axis=1) + radius
    risky = ~(np.all(seg_lo >= scene.lower, axis=1) & np.all(seg_hi <= scene.upper, axis=1))
    walls = geometry.tall_obstacles(obj.underside_height)
    for o in walls:
        v = o.polygon.vertices
        risky[segments_meeting(seg_lo, seg_hi, v.min(axis=0), v.max(axis=0))] = True
    overlaps = {name: np.zeros(len(t)) for name in ["bounds"] + [o.name for o in walls]}   # object_overlaps' keys
    if risky.any():
        idx = samples_of(np.flatnonzero(risky))
        for name, depth in geometry.object_overlaps(obj, q[idx, 4:7]).items():
            overlaps[name][idx] = depth
    report("object_outside_map", overlaps.pop("bounds"), LENGTH_TOL, "the object leaves the map")
    for name, depth in overlaps.items():
        report(f"object_hits_{name}", depth, LENGTH_TOL, f"the object hits {name}")
    reach = float(np.linalg.norm(corners, axis=1).max())   # footprint corners from the base centre
    axes = rotate_points(np.eye(2), yaw)   # (n, 2, 2): the object's axes in the world; R(yaw)^T v = axes @ v
    # each base centre in the object's frame
    centres = [np.einsum("nd,ned->ne", q[:, 2 * i:2 * i + 2] - q[:, 4:6], axes) for i in range(2)]
    for piece in obj.convex_pieces:
        for i in range(2):
            # farther from the piece than the footprint's corners reach, the footprint is apart from it (the
            # half-plane bound is at most the true distance)
            near = np.flatnonzero(piece.signed_distance_bound(centres[i]) <= reach + _PAD)
            depth = np.zeros(len(t))
            if len(near):
                rel = (q[near, None, 2 * i:2 * i + 2] + corners[None]) - q[near, None, 4:6]
                local = np.einsum("nkd,ned->nke", rel, axes[near])     # (n, 4, 2) footprint, object frame
                # a footprint whose corners all lie beyond one edge of the piece is apart from it (one of the
                # separating axes the penetration tries; where that margin is lost to rounding, the true depth is
                # far below LENGTH_TOL either way): the full test only for the others
                A, b = piece.halfplanes
                beyond = ((local @ A.T - b).min(axis=1) > 0.0).any(axis=1)
                test = np.flatnonzero(~beyond)
                if len(test):
                    depth[near[test]] = batch_penetration(local[test], piece.vertices)
            report(f"base{i + 1}_hits_object", depth, LENGTH_TOL, f"robot {i + 1} footprint overlaps the object")

    return RecheckResult(not violations, violations, len(t))
