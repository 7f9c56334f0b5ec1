"""The arms along a planned trajectory: each one reaches its grasp, and no link comes near a wall, a table or the
other robot. Part of the planner's re-check (``cograsp.runtime.planning.recheck``), run on chains that passed the
base and object checks.

What it checks, on samples no farther apart than ``ARM_SPACING`` in any base or grasp point:
- **reach**: the grasp at the carry height (the mission lifts the object ``ARM_LIFT`` off its rest before the
  transport, as the twin's replay carries it) with the tool orientation the mission commands
  (``cograsp.runtime.arm.poses``), solved as the twin's arm follows it: a cold start at t = 0 with the twin's
  seeds and choice (``cograsp.runtime.arm.ik.solve_cold``), then one branch along the trajectory
  (``cograsp.runtime.arm.ik.track``); every sample within ``POSITION_TOL`` and ``ANGLE_TOL``. At t = 0 also the grasp at
  rest on the table and the pre-grasp above it (the reach before the lift).
- **clearance**: the links and the gripper (``cograsp.runtime.arm.links``, as spheres) keep ``ARM_CLEARANCE`` from every
  obstacle (walls and tables as vertical prisms from the floor to their height), from the other robot's chassis
  and from the other robot's arm. The held object is left aside: the grippers hold it.

Work shared by every pair of a situation: the cold start of each candidate at the start pose (a candidate is the
same robot place and grasp in every pair it is part of), the obstacle field, the normals.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cograsp.runtime.arm.gen3lite import dh_frames_batch
from cograsp.runtime.arm.ik import (
    ANGLE_TOL,
    POSITION_TOL,
    RANDOM_RESTARTS,
    IkResult,
    choose,
    cold_answers,
    is_roomy,
    random_starts,
    seeds_for,
    track,
)
from cograsp.runtime.arm.links import CHASSIS_BOTTOM, link_spheres
from cograsp.runtime.arm.poses import grasp_heights, grasp_tool_rotations, outward_normals
from cograsp.runtime.grasping.candidates import GraspCandidates
from cograsp.runtime.planning.bezier import Chain, basis
from cograsp.runtime.planning.fields import wall_clearance_field
from cograsp.runtime.scene.situation import Situation

ARM_LIFT = 0.08          # [m] the mission's ``ArmMotion.lift``: the object is carried this far above its rest
ARM_CLEARANCE = 0.01     # [m] links keep this far from obstacles and the other robot (the twin's arms lag a little)
ARM_SPACING = 0.02       # [m] the most any base or grasp point moves between two checked samples
ARM_FIELD_RESOLUTION = 0.02  # [m] of the coarse obstacle field that clears most spheres at a lookup


class ArmViolation(NamedTuple):
    """kind: ``robot{k}_arm_reach``, ``robot{k}_arm_hits_<obstacle>``, ``robot{k}_arm_hits_robot{l}``;
    time [s]; amount [m] (reach: the position error, or the angle error [rad] when that is what fails;
    clearance: how far inside the margin); detail: a sentence."""

    kind: str
    time: float
    amount: float
    detail: str


class ArmCheckResult(NamedTuple):
    ok: bool
    violations: list[ArmViolation]
    samples: int


def arm_samples(chain: Chain, spacing: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(t (n,) [s], q (n, 7)) along ``chain``, each segment cut so that no base, the object's origin or a grasp
    point (at most ``radius`` [m] from it) moves more than ``spacing`` [m] between two samples: a Bezier
    segment is no longer than its control polygon. Segment ends are sampled once."""
    C = chain.control_points
    poly = np.abs(np.diff(C, axis=1))                                   # (M, 3, 7)
    xy = np.max([np.linalg.norm(poly[..., 2 * k:2 * k + 2], axis=2).sum(axis=1) for k in range(3)], axis=0)
    length = xy + radius * poly[..., 6].sum(axis=1)
    steps = np.maximum(1, np.ceil(length / spacing).astype(np.int64))   # intervals per segment
    ts, qs = [], []
    for k in np.unique(steps):
        segs = np.flatnonzero(steps == k)
        u = np.arange(k) / k
        B = basis(u)[0]                                                 # (k, 4)
        qs.append(np.einsum("uj,mjd->mud", B, C[segs]).reshape(-1, C.shape[2]))
        ts.append(((segs[:, None] + u[None, :]) * chain.h).ravel())
    t = np.concatenate(ts + [np.array([chain.segments * chain.h])])
    q = np.concatenate(qs + [C[-1, 3][None]])
    order = np.argsort(t, kind="stable")
    return t[order], q[order]


class ArmCheck:
    """The arm check of one situation's pairs (see the module docstring); ``check(formation, chain)``."""

    def __init__(self, situation: Situation, candidates: GraspCandidates, lift: float = ARM_LIFT,
                 clearance: float = ARM_CLEARANCE, spacing: float = ARM_SPACING):
        self.situation = situation
        self.candidates = candidates
        self.clearance = float(clearance)
        self.spacing = float(spacing)
        heights = grasp_heights(situation)
        self.z_carry = max(heights.carry, heights.rest + float(lift))
        self.z_start = (heights.rest, heights.pre_grasp)
        robots = situation.robots
        self.base_yaw = robots.base.yaw
        c, s = math.cos(self.base_yaw), math.sin(self.base_yaw)
        self.R_base = np.array([[c, -s], [s, c]])
        self.mount = np.asarray(robots.arm_mount, dtype=float)
        self.half_footprint = 0.5 * np.asarray(robots.base.footprint, dtype=float)
        self.normals = outward_normals(situation.object)
        self.grasp_radius = float(np.linalg.norm(situation.object.grasp_points, axis=1).max())
        scene = situation.scene
        self.obstacles = [(o.name, o.kind, o.polygon.vertices, float(o.height)) for o in scene.obstacles]
        self.field = wall_clearance_field(scene, 0.0, ARM_FIELD_RESOLUTION) if scene.obstacles else None
        #: per candidate: (seed answers, random-start answers or None until needed, reaches at rest, p, R)
        self._cold: dict[int, tuple] = {}

    # -- targets -------------------------------------------------------------------------------------------------
    def _arm_base(self, p_world_base: np.ndarray) -> np.ndarray:
        """(n, 3) world position of the arm base frame of bases at (n, 2)."""
        xy = p_world_base + self.mount[:2] @ self.R_base.T
        return np.c_[xy, np.full(len(xy), self.mount[2])]

    def targets(self, p_world_base: np.ndarray, p_world_grasp: np.ndarray, n_world_out: np.ndarray, z: float
                ) -> tuple[np.ndarray, np.ndarray]:
        """(p_arm_tool (n, 3) [m], R_arm_tool (n, 3, 3)) for grasps at world (n, 2) and height ``z`` from bases
        at (n, 2); outward normals (n, 2) world."""
        rel = (p_world_grasp - self._arm_base(p_world_base)[:, :2]) @ self.R_base   # R_base^T (g - a)
        p_arm = np.c_[rel, np.full(len(rel), z - self.mount[2])]
        return p_arm, grasp_tool_rotations(p_arm, n_world_out @ self.R_base)

    def _cold_answers(self, candidate: int, turn: tuple[float, float]) -> tuple[IkResult, bool]:
        """(the twin's cold start for a candidate at the start pose, whether it reaches its grasp at rest and at
        the pre-grasp too); the answers are kept for every pair the candidate is part of."""
        have = self._cold.get(candidate)
        if have is None:
            row = self.candidates.configs[candidate]
            g = int(self.candidates.grasp_index[candidate])
            T0 = self.situation.T_world_object_start
            n_world = self.normals[g] @ np.array([[math.cos(T0.yaw), math.sin(T0.yaw)],
                                                  [-math.sin(T0.yaw), math.cos(T0.yaw)]])
            zs = (self.z_carry, *self.z_start)
            p, R = self.targets(np.repeat(row[None, :2], 3, 0), np.repeat(row[None, 2:], 3, 0),
                                np.repeat(n_world[None], 3, 0), 0.0)
            p[:, 2] = np.array(zs) - self.mount[2]
            seeds = [self._answers(p[k], R[k], np.array(seeds_for(p[k]))) for k in range(3)]
            # reach before the lift: the grasp at rest and the pre-grasp, each by any posture
            start_ok = all(any(a.ok for a in seeds[k]) or any(a.ok for a in self._answers(p[k], R[k],
                                                                                          random_starts()))
                           for k in (1, 2))
            have = (seeds[0], None, start_ok, p[0], R[0])
            self._cold[candidate] = have
        seeds, randoms, start_ok, p, R = have
        if any(a.ok and is_roomy(a.q, turn) for a in seeds) or not RANDOM_RESTARTS:
            return choose(seeds, turn), start_ok
        if randoms is None:
            randoms = self._answers(p, R, random_starts())
            self._cold[candidate] = (seeds, randoms, start_ok, p, R)
        return choose(seeds + randoms, turn), start_ok

    @staticmethod
    def _answers(p: np.ndarray, R: np.ndarray, starts: np.ndarray) -> list[IkResult]:
        return cold_answers(p, R, starts)

    def _carry_targets(self, formation, q: np.ndarray, r: int) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
        """Robot ``r``'s tool targets along samples q (n, 7) of a chain at the carry height: (p_arm_tool (n, 3),
        R_arm_tool (n, 3, 3), how far the grasp's bearing turns (min, max) [rad] from the first sample)."""
        c, s = np.cos(q[:, 6]), np.sin(q[:, 6])
        rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)       # (n, 2, 2) R(yaw)
        g = int(self.candidates.grasp_index[(formation.i, formation.j)[r]])
        p_world_grasp = np.einsum("nij,j->ni", rot, self.situation.object.grasp_points[g]) + q[:, 4:6]
        n_world = np.einsum("nij,j->ni", rot, self.normals[g])
        p_arm, R_arm = self.targets(q[:, 2 * r:2 * r + 2], p_world_grasp, n_world, self.z_carry)
        bearing = np.unwrap(np.arctan2(p_arm[:, 1], p_arm[:, 0]))
        return p_arm, R_arm, (float((bearing - bearing[0]).min()), float((bearing - bearing[0]).max()))

    def start_postures(self, formation, chain: Chain) -> tuple[IkResult, IkResult]:
        """Both arms' postures at the start of ``chain`` at the carry height, the ones :meth:`check` tracks the
        trajectory from (the twin's cold start and choice for the bearing's coming turn): the branch a mission
        must bring its arms onto before the lift. Check each ``ok``."""
        _, q = arm_samples(chain, self.spacing, self.grasp_radius)
        out = []
        for r, cand in enumerate((formation.i, formation.j)):
            _, _, turn = self._carry_targets(formation, q, r)
            out.append(self._cold_answers(int(cand), turn)[0])
        return out[0], out[1]

    def end_postures(self, formation, chain: Chain) -> tuple[IkResult, IkResult]:
        """Both arms' postures at the end of ``chain`` at the carry height, tracked along it from
        :meth:`start_postures` as :meth:`check` tracks them: where the arms are when the transport ends."""
        _, q = arm_samples(chain, self.spacing, self.grasp_radius)
        out = []
        for r, cand in enumerate((formation.i, formation.j)):
            p_arm, R_arm, turn = self._carry_targets(formation, q, r)
            tr = track(p_arm, R_arm, self._cold_answers(int(cand), turn)[0].q, stop_at_failure=True)
            out.append(IkResult(tr.q[-1], float(tr.position_error[-1]), float(tr.angle_error[-1])))
        return out[0], out[1]

    # -- the check -----------------------------------------------------------------------------------------------
    def check(self, formation, chain: Chain) -> ArmCheckResult:
        """Both arms along ``chain`` for the pair of ``formation`` (see the module docstring); it stops at the
        first kind of violation found (reach, then obstacles, then the other robot)."""
        t, q = arm_samples(chain, self.spacing, self.grasp_radius)
        violations: list[ArmViolation] = []
        postures = []
        for r, cand in enumerate((formation.i, formation.j)):
            p_arm, R_arm, turn = self._carry_targets(formation, q, r)
            cold, start_ok = self._cold_answers(int(cand), turn)
            if not start_ok:
                violations.append(ArmViolation(f"robot{r + 1}_arm_reach", 0.0, POSITION_TOL,
                                               f"robot {r + 1}'s arm cannot reach its grasp resting on the table"
                                               " (or the pre-grasp above it)"))
                return ArmCheckResult(False, violations, len(t))
            tr = track(p_arm, R_arm, cold.q, stop_at_failure=True)
            if not tr.ok.all():
                k = int(np.argmin(tr.ok))
                amount = float(tr.position_error[k]) if tr.position_error[k] > POSITION_TOL \
                    else float(tr.angle_error[k])
                violations.append(ArmViolation(
                    f"robot{r + 1}_arm_reach", float(t[k]), amount,
                    f"robot {r + 1}'s tool misses its grasp by {tr.position_error[k] * 1000:.1f} mm and"
                    f" {math.degrees(tr.angle_error[k]):.1f} deg (limits {POSITION_TOL * 1000:.0f} mm,"
                    f" {math.degrees(ANGLE_TOL):.0f} deg)"))
                return ArmCheckResult(False, violations, len(t))
            postures.append(tr.q)
        spheres = []
        for r in range(2):
            centres, radii = link_spheres(dh_frames_batch(postures[r]))
            world = self._to_world(centres, q[:, 2 * r:2 * r + 2])
            spheres.append(world)
            self._obstacle_violations(r, t, world, radii, violations)
        if not violations:
            self._robot_violations(t, q, spheres, radii, violations)
        return ArmCheckResult(not violations, violations, len(t))

    def posture_gaps(self, p_world_base: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
        """(n,) the least gap [m] between the arm in postures ``q_arm`` (6,) or (n, 6) [rad], on bases at
        ``p_world_base`` (2,) or (n, 2) [m], and any wall or table (a vertical prism from the floor to its height);
        inf where no sphere comes within ``clearance`` of the obstacles' footprints. E.g. the home posture a robot
        waits in at its start place, or the postures of an arm's reach."""
        p_world_base = np.asarray(p_world_base, dtype=float).reshape(-1, 2)
        q_arm = np.asarray(q_arm, dtype=float).reshape(-1, 6)
        if len(p_world_base) == 0 or len(q_arm) == 0:
            return np.full(0, np.inf)
        n = max(len(p_world_base), len(q_arm))
        p_world_base = np.broadcast_to(p_world_base, (n, 2))
        gaps = np.full(n, np.inf)
        if self.field is None:
            return gaps
        centres, radii = link_spheres(dh_frames_batch(q_arm))
        k = len(radii)
        flat = self._to_world(np.broadcast_to(centres, (n, k, 3)), p_world_base).reshape(-1, 3)
        rad = np.tile(radii, n)
        idx = np.flatnonzero(self.field.lookup(flat[:, :2]) - self.field.error <= rad + self.clearance)
        pts, rad, base = flat[idx], rad[idx], idx // k
        for _, _, verts, height in self.obstacles:
            cand, gap = self._prism_gaps(pts, rad, verts, height)
            if len(cand):
                np.minimum.at(gaps, base[cand], gap)
        return gaps

    def _to_world(self, centres: np.ndarray, p_world_base: np.ndarray) -> np.ndarray:
        """(n, k, 3) sphere centres (n, k, 3) in the arm base frame moved to the world, bases at (n, 2): turned by
        the base yaw about z, then moved to the arm base."""
        world = np.array(centres, dtype=float)
        world[..., :2] = world[..., :2] @ self.R_base.T
        world += self._arm_base(p_world_base)[:, None, :]
        return world

    def _prism_gaps(self, pts: np.ndarray, rad: np.ndarray, verts: np.ndarray, height: float
                    ) -> tuple[np.ndarray, np.ndarray]:
        """(indices into ``pts`` of the spheres (centres (n, 3), radii (n,)) whose box comes within ``clearance``
        of an obstacle prism (footprint ``verts``, floor to ``height``), their gaps to it [m])."""
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        reach = rad + self.clearance
        cand = np.flatnonzero(np.all(pts[:, :2] >= lo - reach[:, None], axis=1)
                              & np.all(pts[:, :2] <= hi + reach[:, None], axis=1)
                              & (pts[:, 2] - reach < height))
        if not len(cand):
            return cand, np.zeros(0)
        dxy = _polygon_distance(pts[cand, :2], verts)
        dz = np.maximum(pts[cand, 2] - height, 0.0)
        return cand, np.hypot(dxy, dz) - rad[cand]

    def _obstacle_violations(self, r: int, t: np.ndarray, centres: np.ndarray, radii: np.ndarray,
                             violations: list[ArmViolation]) -> None:
        if self.field is None:
            return
        need = radii[None, :] + self.clearance
        flat = centres.reshape(-1, 3)
        near = self.field.lookup(flat[:, :2]) - self.field.error <= np.tile(need[0], len(centres))
        if not near.any():
            return
        idx = np.flatnonzero(near)
        pts, rad = flat[idx], np.tile(radii, len(centres))[idx]
        sample = idx // centres.shape[1]
        for name, kind, verts, height in self.obstacles:
            cand, gap = self._prism_gaps(pts, rad, verts, height)
            if not len(cand):
                continue
            bad = gap < self.clearance
            if bad.any():
                k = cand[np.flatnonzero(bad)]
                first = int(k[np.argmin(sample[k])])
                g = float(np.hypot(_polygon_distance(pts[[first], :2], verts)[0],
                                   max(pts[first, 2] - height, 0.0)) - rad[first])
                violations.append(ArmViolation(
                    f"robot{r + 1}_arm_hits_{name}", float(t[sample[first]]), self.clearance - g,
                    f"robot {r + 1}'s arm comes {g * 1000:.1f} mm from {kind} {name} at"
                    f" z = {pts[first, 2]:.2f} m (margin {self.clearance * 1000:.0f} mm)"))

    def _robot_violations(self, t: np.ndarray, q: np.ndarray, spheres: list[np.ndarray], radii: np.ndarray,
                          violations: list[ArmViolation]) -> None:
        """Each arm against the other robot's chassis, and the two arms against each other."""
        boxes = [_boxes(c, radii) for c in spheres]
        top = self.mount[2]
        for r in range(2):
            other = 1 - r
            # only samples where the arm's box comes near the other chassis's box
            lo, hi = boxes[r][0][:, :2], boxes[r][1][:, :2]
            extent = np.abs(self.R_base) @ self.half_footprint + self.clearance
            base = q[:, 2 * other:2 * other + 2]
            near = np.all((lo <= base + extent) & (hi >= base - extent), axis=1)
            if not near.any():
                continue
            idx = np.flatnonzero(near)
            centres = spheres[r][idx]
            q_near = q[idx]
            # the other chassis is a box of the footprint (base frame) from CHASSIS_BOTTOM to the mounting plate
            rel = (centres[..., :2] - q_near[:, None, 2 * other:2 * other + 2]) @ self.R_base   # its base frame
            d = np.abs(rel) - self.half_footprint
            dxy = np.hypot(np.maximum(d[..., 0], 0.0), np.maximum(d[..., 1], 0.0))
            inside = np.minimum(np.maximum(d[..., 0], d[..., 1]), 0.0)
            dz = np.maximum(centres[..., 2] - top, 0.0) + np.maximum(CHASSIS_BOTTOM - centres[..., 2], 0.0)
            gap = np.full((len(t), len(radii)), np.inf)
            gap[idx] = np.hypot(dxy, dz) + inside - radii[None, :]
            self._report(violations, f"robot{r + 1}_arm_hits_robot{other + 1}", t, gap,
                         f"robot {r + 1}'s arm comes near robot {other + 1}'s chassis")
        # arm against arm, only at samples where the boxes around the two arms' spheres come within the margin
        a, b = spheres
        (lo_a, hi_a), (lo_b, hi_b) = boxes
        close = np.all((lo_a <= hi_b + self.clearance) & (lo_b <= hi_a + self.clearance), axis=1)
        if close.any():
            idx = np.flatnonzero(close)
            dist = np.linalg.norm(a[idx, :, None, :] - b[idx, None, :, :], axis=3)
            gap = (dist - radii[None, :, None] - radii[None, None, :]).min(axis=2)
            full = np.full((len(t), a.shape[1]), np.inf)
            full[idx] = gap
            self._report(violations, "robot1_arm_hits_robot2", t, full, "the two arms come near each other")

    def _report(self, violations: list[ArmViolation], kind: str, t: np.ndarray, gap: np.ndarray, what: str) -> None:
        worst = gap.min(axis=1)
        bad = np.flatnonzero(worst < self.clearance)
        if len(bad):
            k = int(bad[0])
            violations.append(ArmViolation(kind, float(t[k]), self.clearance - float(worst[k]),
                                           f"{what}: {worst[k] * 1000:.1f} mm (margin {self.clearance * 1000:.0f} mm)"))


def _boxes(centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((n, 3), (n, 3)) the lower and upper corner of the box around each sample's spheres (n, k, 3)."""
    c = np.ascontiguousarray(centres.transpose(0, 2, 1))      # reduce along a contiguous axis: ~10x faster
    return (c - radii).min(axis=2), (c + radii).max(axis=2)


def _polygon_distance(points: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """(n,) distance [m] of points (n, 2) from a convex polygon (k, 2) counter-clockwise, 0 inside."""
    a = verts
    e = np.roll(verts, -1, axis=0) - a                           # (k, 2)
    rel = points[:, None, :] - a[None]                           # (n, k, 2)
    s = np.clip(np.einsum("nkd,kd->nk", rel, e) / np.einsum("kd,kd->k", e, e), 0.0, 1.0)
    d = np.linalg.norm(rel - s[..., None] * e[None], axis=2).min(axis=1)
    cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
    inside = np.all(cross >= 0.0, axis=1)
    return np.where(inside, 0.0, d)
