"""The geometry of one grasp pair: where each robot holds the object and how far it may drift (App. B, 6b-6d).

Configuration q (7,) = (x_r1, y_r1, x_r2, y_r2, x_o, y_o, theta_o) [m, m, m, m, m, m, rad]: both base centres and
the object pose, world frame. The bases keep their world yaw while the object turns, so seen from the object a
base footprint turns by the object's yaw change; the formation radius r_i (6d) is the footprint's clearance from
the object over the relative yaws the pair may use, so a base anywhere within r_i of its nominal place is clear of
the object. For the same reason each grasp's bearing from its arm base turns with the object, and the arm's joint 1
follows it only within its range: the pair's yaw range is where both hold (``choose_yaw_range``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cograsp.runtime.geometry.convex import batch_distances
from cograsp.runtime.geometry.transforms import rotate_points
from cograsp.runtime.grasping.candidates import GraspCandidates
from cograsp.runtime.scene.situation import Situation

Q_DIM = 7
ROBOT_SLICES = (slice(0, 2), slice(2, 4))
OBJECT_XY = slice(4, 6)
OBJECT_YAW = 6

MIN_FORMATION_RADIUS = 0.02  # [m] a base needs at least this much room around its nominal place
MAX_FORMATION_RADIUS = 0.30  # [m] keeps the bases near their formation (the paper's intent for 6d)
RELATIVE_YAW_SAMPLES = 72    # relative yaws at which the footprint-object clearance is tabulated
SEPARATION_POWER = 8         # base-base separation as a smooth superellipse outside the two footprints
#: [rad] of the bearing windows kept off the yaw window: a base's drift within its formation radius turns its
#: grasp's bearing a little more than the object turns (the re-check measures the bearing itself)
BEARING_ALLOWANCE = math.radians(5.0)


class PairFormation(NamedTuple):
    """Attributes:
        i, j: candidate rows of robot 1 and robot 2.
        p_object_grasp: (2, 2) grasp point of each robot, object frame [m] (x_g bar of 6b, 6c).
        p_object_base: (2, 2) nominal base centre of each robot, object frame [m] (x_r bar of 6d).
        formation_radius: (2,) r_collision of each robot [m] (6d).
        max_yaw_change: bound on |theta_o(t) - theta_o(0)| [rad] for which the formation radii hold (the
            footprints' clearance; ``yaw_range`` is what the planner uses).
        q0: (7,) start configuration.
        base_box: (2,) footprint plus margins of one base [m]: two bases overlap iff |dx| < L and |dy| < W.
        reach: (r_min, r_max) [m] (6b, 6c).
        yaw_range: (lo, hi) [rad], lo <= 0 <= hi, the turn theta_o(t) - theta_o(0) the pair may use: the
            clearance's window intersected with what both arms' joint 1 follows in the postures chosen for the
            pair (``arm_posture_ranges``), within [-pi, pi]; (-pi, pi) turns freely.
        bearing_range: (2, 2) per robot, (lo, hi) [rad] of b_k(t) - b_k(0), b_k the bearing of robot k's grasp
            point from its arm base (``grasp_bearings``): what joint 1 follows in its chosen posture.
    """

    i: int
    j: int
    p_object_grasp: np.ndarray
    p_object_base: np.ndarray
    formation_radius: np.ndarray
    max_yaw_change: float
    q0: np.ndarray
    base_box: np.ndarray
    reach: tuple[float, float]
    yaw_range: tuple[float, float] = (-math.pi, math.pi)
    bearing_range: np.ndarray = np.array([[-math.pi, math.pi], [-math.pi, math.pi]])

    @property
    def turns_freely(self) -> bool:
        """No bound on the object's yaw."""
        return self.yaw_range[0] <= -math.pi + 1e-9 and self.yaw_range[1] >= math.pi - 1e-9


class StartCheck(NamedTuple):
    ok: bool
    reason: str
    detail: str


def footprint_clearance(situation: Situation, p_object_base: np.ndarray, relative_yaws: np.ndarray) -> np.ndarray:
    """(k,) clearance [m] between the object and a base (footprint + margin) at ``p_object_base`` (2,) in the
    object frame when the object has turned by ``relative_yaws`` (k,) [rad] since the start."""
    base = situation.robots.base
    yaw0 = situation.T_world_object_start.yaw
    half = 0.5 * np.array(base.footprint) + base.margin
    corners = np.array([[-half[0], -half[1]], [half[0], -half[1]], [half[0], half[1]], [-half[0], half[1]]])
    # footprint yaw in the object frame = base yaw - object yaw
    c, s = np.cos(base.yaw - (yaw0 + relative_yaws)), np.sin(base.yaw - (yaw0 + relative_yaws))
    R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (k, 2, 2)
    footprints = np.einsum("kij,aj->kai", R, corners) + p_object_base
    return np.min([batch_distances(footprints, piece.vertices) for piece in situation.object.convex_pieces], axis=0)


def formation_radius(clearance: np.ndarray, relative_yaws: np.ndarray) -> tuple[float, float]:
    """(r, max_yaw_change): the largest yaw window around 0 in which the clearance stays above
    ``MIN_FORMATION_RADIUS``, and the smallest clearance in it (capped at ``MAX_FORMATION_RADIUS``)."""
    order = np.argsort(np.abs(relative_yaws), kind="stable")
    window_min = np.inf
    max_yaw = 0.0
    for k in order:
        if clearance[k] < MIN_FORMATION_RADIUS:
            break
        window_min = min(window_min, clearance[k])
        max_yaw = abs(relative_yaws[k])
    else:
        max_yaw = np.pi
    if not np.isfinite(window_min):
        return float(clearance[order[0]]), 0.0
    return float(min(window_min, MAX_FORMATION_RADIUS)), float(max_yaw)


def arm_posture_ranges(bearing: float, limit: float, margin: float) -> list[tuple[float, float]]:
    """The turns (lo, hi) [rad] of a grasp's bearing from its arm base (``bearing`` [rad] at the start, base
    frame) that joint 1 (range +-``limit``, kept ``margin`` inside it) follows, one per posture whose start is
    inside the range: joint 1 facing the grasp (q1 = bearing) and turned away from it, the arm reaching back over
    its shoulder (q1 = bearing -+ pi). (-pi, pi) when the joint turns all the way round."""
    if limit >= math.pi and margin == 0.0:
        return [(-math.pi, math.pi)]
    room = limit - margin
    b = math.remainder(bearing, math.tau)
    out = []
    for q1 in (b, b - math.copysign(math.pi, b)):
        if abs(q1) <= room:
            out.append((-room - q1, room - q1))
    return out


def choose_yaw_range(clearance_window: float, postures: list[list[tuple[float, float]]],
                     goal_turn: float | None = None) -> tuple[tuple[float, float], np.ndarray]:
    """(yaw_range, bearing_range (2, 2)) for a pair: over every combination of the two robots' postures
    (``arm_posture_ranges``), the turn both follow (less ``BEARING_ALLOWANCE`` at a joint limit) within the
    clearance's +-window and [-pi, pi]; the combination whose range holds ``goal_turn`` [rad] (a fixed goal yaw)
    if any, then the widest, then the most even."""
    best = None
    for p1 in postures[0]:
        for p2 in postures[1]:
            lo, hi = -clearance_window, clearance_window
            for a, b in (p1, p2):
                lo = max(lo, a + BEARING_ALLOWANCE if a > -math.pi else a)
                hi = min(hi, b - BEARING_ALLOWANCE if b < math.pi else b)
            lo, hi = max(min(lo, 0.0), -math.pi), min(max(hi, 0.0), math.pi)
            holds_goal = goal_turn is None or lo - 1e-9 <= goal_turn <= hi + 1e-9
            key = (holds_goal, hi - lo, min(hi, -lo))
            if best is None or key > best[0]:
                best = (key, (float(lo), float(hi)), np.array([p1, p2], dtype=float))
    assert best is not None
    return best[1], best[2]


def grasp_bearings(situation: Situation, q: np.ndarray, p_object_grasp: np.ndarray) -> np.ndarray:
    """(n, 2) bearing [rad] of each robot's grasp point from its arm base, in the base frame, at configurations
    ``q`` (n, 7); ``p_object_grasp`` (2, 2) object frame. Not unwrapped."""
    q = np.atleast_2d(q)
    robots = situation.robots
    mount = rotate_points(np.array(robots.arm_mount[:2])[None], np.array([robots.base.yaw]))[0, 0]
    grasps = rotate_points(p_object_grasp, q[:, 6]) + q[:, None, 4:6]      # (n, 2, 2) world
    d = grasps - q[:, :4].reshape(-1, 2, 2) - mount
    return np.arctan2(d[..., 1], d[..., 0]) - robots.base.yaw


def pair_formation(situation: Situation, candidates: GraspCandidates, i: int, j: int,
                   radius_cache: dict[bytes, tuple[float, float]] | None = None) -> PairFormation:
    """The formation of candidates ``i`` (robot 1) and ``j`` (robot 2) at the start pose. ``radius_cache``: a
    dict kept across the pairs of one situation, where each base place's ``formation_radius`` is kept (keyed by
    the place's exact bytes: a candidate's radius is the same in every pair it is part of)."""
    T0 = situation.T_world_object_start
    rows = candidates.configs[[i, j]]
    p_grasp = situation.object.grasp_points[candidates.grasp_index[[i, j]]]
    p_base = T0.inverse_apply(rows[:, :2])
    yaws = np.linspace(-np.pi, np.pi, RELATIVE_YAW_SAMPLES, endpoint=False)
    radii, windows = [], []
    for k in range(2):
        key = p_base[k].tobytes()
        have = radius_cache.get(key) if radius_cache is not None else None
        if have is None:
            have = formation_radius(footprint_clearance(situation, p_base[k], yaws), yaws)
            if radius_cache is not None:
                radius_cache[key] = have
        radii.append(have[0])
        windows.append(have[1])
    base = situation.robots.base
    q0 = np.concatenate([rows[0, :2], rows[1, :2], [T0.x, T0.y, T0.yaw]])
    limit, margin = situation.robots.joint1
    postures = [arm_posture_ranges(float(b), limit, margin) for b in grasp_bearings(situation, q0, p_grasp)[0]]
    goal_turn = None if situation.goal_yaw is None else math.remainder(situation.goal_yaw - T0.yaw, math.tau)
    yaw_range, bearing_range = choose_yaw_range(float(min(windows)), postures, goal_turn)
    return PairFormation(
        i=int(i), j=int(j), p_object_grasp=p_grasp, p_object_base=p_base, formation_radius=np.array(radii),
        max_yaw_change=float(min(windows)), q0=q0,
        base_box=np.array(base.footprint) + 2 * base.margin, reach=situation.robots.arm.reach,
        yaw_range=yaw_range, bearing_range=bearing_range,
    )


SEPARATION_BOUND = 2.0 ** (1.0 / SEPARATION_POWER)


def separation_measure(dx: np.ndarray, dy: np.ndarray, base_box: np.ndarray) -> np.ndarray:
    """||(dx / L, dy / W)||_p: at least ``SEPARATION_BOUND`` keeps the two grown footprints apart (sound: it
    implies max(|dx|/L, |dy|/W) >= 1)."""
    return ((dx / base_box[0]) ** SEPARATION_POWER + (dy / base_box[1]) ** SEPARATION_POWER) ** (1 / SEPARATION_POWER)


def start_ok(situation: Situation, candidates: GraspCandidates, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """(n,) bool: which pairs (``i``, ``j``) (n,) pass :func:`check_start`, for many pairs at once."""
    i, j = np.asarray(i, dtype=int), np.asarray(j, dtype=int)
    base = situation.robots.base
    box = np.array(base.footprint) + 2 * base.margin
    d = candidates.configs[j, :2] - candidates.configs[i, :2]
    overlap = (np.abs(d[:, 0]) < box[0]) & (np.abs(d[:, 1]) < box[1])
    close = separation_measure(d[:, 0], d[:, 1], box) < SEPARATION_BOUND
    return (candidates.grasp_index[i] != candidates.grasp_index[j]) & ~overlap & ~close


def check_start(situation: Situation, candidates: GraspCandidates, i: int, j: int) -> StartCheck:
    """Reasons that reject a pair at once, before any search."""
    if candidates.grasp_index[i] == candidates.grasp_index[j]:
        return StartCheck(False, "same_grasp_point", f"both robots on grasp point {candidates.grasp_index[i]}")
    base = situation.robots.base
    d = candidates.configs[j, :2] - candidates.configs[i, :2]
    box = np.array(base.footprint) + 2 * base.margin
    if abs(d[0]) < box[0] and abs(d[1]) < box[1]:
        return StartCheck(False, "bases_overlap", f"base centres {abs(d[0]):.3f}, {abs(d[1]):.3f} m apart"
                          f" (footprints with margin need {box[0]:.3f} or {box[1]:.3f})")
    if separation_measure(d[0], d[1], box) < SEPARATION_BOUND:
        return StartCheck(False, "bases_too_close", "bases clear of each other but closer than the planner's"
                          " smooth separation bound")
    return StartCheck(True, "", "")
