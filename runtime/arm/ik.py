"""Inverse kinematics of the Gen3-lite on the numpy model (:mod:`cograsp.runtime.arm.gen3lite`), one posture or many.

The grasp element is a vertical handle, so the tool's orientation comes from
``cograsp.runtime.arm.poses.grasp_tool_rotation``; this module only solves for joints. Every answer carries its
residual: a target out of reach comes back with its error, never clamped silently.

- :func:`refine` / :func:`refine_batch`: damped least squares (Levenberg-Marquardt) from given postures, joints
  kept within their limits; the batch form solves n independent targets at once.
- :func:`solve_cold`: the twin's cold start (the same seed postures and seeded random restarts, the same choice:
  a posture that reaches with joint 1 clear of its limits over the coming turn, of those the one whose wrist
  stays highest; else the closest miss), all starts solved as one batch.
- :func:`track`: a whole sampled trajectory of targets from one start posture, as the twin follows it tick by
  tick (each answer continues the previous one, so the arm never jumps to another branch).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from cograsp.runtime.arm.gen3lite import JOINT_LIMITS, N_JOINTS, dh_frames, dh_frames_batch, tool_jacobian_batch

POSITION_TOL = 0.005      # [m] a solution farther than this from its target is "out of reach"
ANGLE_TOL = math.radians(3.0)
#: seed postures (joints 2..5) and whether joint 1 faces the target (False) or away from it (True); found by a
#: search over a grid of postures: together they reach every bearing of the band [0.33, 0.70] m at grasp height
SEEDS = (
    (True, (0.0, 0.0, 0.0, 1.2)),
    (True, (0.8, 0.0, 0.0, 1.2)),
    (False, (-0.8, 1.2, math.pi / 2, -1.2)),
    (False, (-1.5, -2.2, 0.0, -1.2)),
    (True, (0.8, -1.2, math.pi / 2, 1.2)),
)
JOINT1_MARGIN = math.radians(10.0)  # joint 1 kept this far inside its limits over a trajectory, where it can be
#: cold starts from seeded random postures when no seed posture gives what is wanted: the five seeds miss handles
#: facing 60-120 degrees away from the arm, which 25-40 % of random starts reach
RANDOM_RESTARTS = 24
RANDOM_SEED = 20261213
REFINE_ITERATIONS = 30
REFINE_DAMPING = 1e-3      # [m] Levenberg-Marquardt damping of the weighted 6D error
ANGLE_WEIGHT = 0.1         # [m/rad] one radian of orientation error counts as 10 cm of position error
#: [m/rad] the position-first pass for a target missed at the edge of the reach: the weighted least squares
#: trades millimetres of position for a degree of orientation that the 3 degree tolerance has to spare (PyBullet's
#: IK, position first, reached such targets that the weighted solve missed by 5.1-5.3 mm)
POSITION_FIRST_WEIGHT = 0.02
COLD_ITERATIONS = 60       # damped least-squares steps of each cold start
#: [m] damping of the cold starts: far from the answer, the light damping of ``REFINE_DAMPING`` stalls at joint
#: limits (12 of the twin's 120 reach cases missed, against 2 with this)
COLD_DAMPING = 0.03
TRACK_ITERATIONS = 25      # steps of the batched tracking solve
#: [rad] a joint change between neighbouring samples above this is a branch switch, not a motion: those samples
#: are solved again one by one, each from its predecessor's answer
TRACK_JUMP = 0.35


class IkResult(NamedTuple):
    """Attributes:
        q: (6,) joint angles [rad] within the joint limits.
        position_error: distance [m] of the tool from its target.
        angle_error: angle [rad] between the tool orientation and its target.
    """

    q: np.ndarray
    position_error: float
    angle_error: float

    @property
    def ok(self) -> bool:
        return self.position_error <= POSITION_TOL and self.angle_error <= ANGLE_TOL


class TrackResult(NamedTuple):
    """Attributes:
        q: (n, 6) joint angles [rad] per sample.
        position_error: (n,) [m]; angle_error: (n,) [rad].
        ok: (n,) bool, both within ``POSITION_TOL`` and ``ANGLE_TOL``.
    """

    q: np.ndarray
    position_error: np.ndarray
    angle_error: np.ndarray
    ok: np.ndarray


def angle_between(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Rotation angle [rad] of ``Ra^T Rb``."""
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(math.acos(min(max(c, -1.0), 1.0)))


def rotation_log(R: np.ndarray) -> np.ndarray:
    """(3,) rotation vector [rad] of the rotation matrix ``R`` (3, 3)."""
    return rotation_log_batch(np.asarray(R, dtype=float)[None])[0]


def rotation_log_batch(R: np.ndarray) -> np.ndarray:
    """(n, 3) rotation vectors [rad] of rotation matrices (n, 3, 3)."""
    w = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    s = np.linalg.norm(w, axis=1)
    c = (np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0
    angle = np.arctan2(s, c)
    out = w * (angle / np.maximum(s, 1e-12))[:, None]
    small = s < 1e-9
    if small.any():
        for k in np.flatnonzero(small):
            if c[k] > 0.0:
                out[k] = w[k]
            else:  # half a turn: the axis is the column of R + I of largest norm
                M = R[k] + np.eye(3)
                axis = M[:, int(np.argmax(np.linalg.norm(M, axis=0)))]
                out[k] = math.pi * axis / np.linalg.norm(axis)
    return out


def tool_jacobian(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(``T_base_tool`` (4, 4), geometric Jacobian (6, 6): tool point velocity [m/s] over angular velocity
    [rad/s], arm base frame) at joint angles ``q`` (6,) [rad]: joint i turns about z of DH frame i-1."""
    frames = dh_frames_batch(np.asarray(q, dtype=float)[None])
    return frames[0, -1], tool_jacobian_batch(frames)[0]


def _errors(frames: np.ndarray, p: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(n, 6) position [m] and rotation-vector [rad] error of the tool frames towards the targets."""
    T = frames[:, -1]
    return np.concatenate([p - T[:, :3, 3], rotation_log_batch(R @ T[:, :3, :3].transpose(0, 2, 1))], axis=1)


def refine_batch(q: np.ndarray, p_arm_target: np.ndarray, R_arm_tool: np.ndarray,
                 iterations: int = REFINE_ITERATIONS, damping: float = REFINE_DAMPING,
                 angle_weight: float = ANGLE_WEIGHT) -> TrackResult:
    """Damped least squares from postures ``q`` (n, 6) towards targets ``p_arm_target`` (n, 3) [m],
    ``R_arm_tool`` (n, 3, 3), joints kept within their limits; per target the best posture met. Targets that
    converge (1e-5 m, 1e-4 rad) stop early, as a batch stops when all have."""
    q = np.array(q, dtype=float, copy=True)
    p = np.asarray(p_arm_target, dtype=float)
    R = np.asarray(R_arm_tool, dtype=float)
    n = len(q)
    weight = np.array([1.0, 1.0, 1.0, angle_weight, angle_weight, angle_weight])
    lam2 = damping ** 2
    best_q = q.copy()
    best_cost = np.full(n, np.inf)
    best_pe = np.full(n, np.inf)
    best_ae = np.full(n, np.inf)
    active = np.arange(n)
    stalled = np.zeros(n, dtype=np.int64)
    for _ in range(iterations + 1):
        qa = q[active]
        frames = dh_frames_batch(qa)
        e = _errors(frames, p[active], R[active])
        pe, ae = np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)
        cost = pe + ae
        better = cost < 0.99 * best_cost[active]
        idx = active[better]
        best_q[idx], best_cost[idx], best_pe[idx], best_ae[idx] = qa[better], cost[better], pe[better], ae[better]
        stalled[active] = np.where(better, 0, stalled[active] + 1)
        done = ((pe < 1e-5) & (ae < 1e-4)) | (stalled[active] >= 3)
        keep = ~done
        if not keep.any():
            break
        active, qa, e, frames = active[keep], qa[keep], e[keep], frames[keep]
        Jw = tool_jacobian_batch(frames) * weight[None, :, None]
        ew = e * weight
        A = Jw @ Jw.transpose(0, 2, 1) + lam2 * np.eye(6)
        dq = np.einsum("nji,nj->ni", Jw, np.linalg.solve(A, ew[..., None])[..., 0])
        q[active] = np.clip(qa + dq, -JOINT_LIMITS, JOINT_LIMITS)
    ok = (best_pe <= POSITION_TOL) & (best_ae <= ANGLE_TOL)
    return TrackResult(best_q, best_pe, best_ae, ok)


def refine(q: np.ndarray, p_arm_target: np.ndarray, R_arm_tool: np.ndarray,
           iterations: int = REFINE_ITERATIONS) -> IkResult:
    """:func:`refine_batch` of one target: from ``q`` (6,) towards ``p_arm_target`` (3,) [m], ``R_arm_tool``
    (3, 3)."""
    r = refine_batch(np.asarray(q, dtype=float)[None], np.asarray(p_arm_target, dtype=float)[None],
                     np.asarray(R_arm_tool, dtype=float)[None], iterations)
    return IkResult(r.q[0], float(r.position_error[0]), float(r.angle_error[0]))


def lowest_wrist_point(q: np.ndarray) -> float:
    """Height [m] above the arm base of the lowest of DH frames 3, 4 and 5 (elbow, forearm end, wrist)."""
    return float(min(T[2, 3] for T in dh_frames(q)[3:6]))


def seeds_for(p_arm_grasp: np.ndarray) -> list[np.ndarray]:
    """Seed postures (6,) for a grasp at ``p_arm_grasp`` (3,) [m]: joint 1 towards or away from its bearing."""
    bearing = math.atan2(p_arm_grasp[1], p_arm_grasp[0])
    out = []
    for away, rest in SEEDS:
        q1 = bearing - math.copysign(math.pi, bearing) if away else bearing
        q1 = float(np.clip(q1, -JOINT_LIMITS[0] + 0.05, JOINT_LIMITS[0] - 0.05))
        out.append(np.array([q1, *rest, 0.0]))
    return out


def random_starts(count: int = RANDOM_RESTARTS) -> np.ndarray:
    """(count, 6) the seeded random postures of the cold start (the same on every call)."""
    rng = np.random.default_rng(RANDOM_SEED)
    return np.array([rng.uniform(-JOINT_LIMITS, JOINT_LIMITS) for _ in range(count)]).reshape(count, N_JOINTS)


def is_roomy(q: np.ndarray, turn: tuple[float, float]) -> bool:
    """Joint 1 of ``q`` stays ``JOINT1_MARGIN`` inside its limits while the grasp's bearing turns by ``turn``
    (min, max) [rad] from here."""
    lim = JOINT_LIMITS[0] - JOINT1_MARGIN
    return bool(q[0] + turn[0] >= -lim and q[0] + turn[1] <= lim)


def choose(answers: list[IkResult], turn: tuple[float, float]) -> IkResult:
    """The cold start's choice among ``answers``: of those that reach, the roomy ones (:func:`is_roomy`) if any,
    of those the one whose wrist stays highest (an elbow-down posture would sweep the forearm through the table
    under the grasp); else the closest miss."""
    reached = [a for a in answers if a.ok]
    roomy = [a for a in reached if is_roomy(a.q, turn)]
    reached = roomy or reached
    if reached:
        return max(reached, key=lambda a: lowest_wrist_point(a.q))
    return min(answers, key=lambda a: a.position_error + a.angle_error)


def solve_cold(p_arm_grasp: np.ndarray, R_arm_tool: np.ndarray, turn: tuple[float, float] = (0.0, 0.0),
               random_restarts: int = RANDOM_RESTARTS) -> IkResult:
    """A posture for a tool target ``p_arm_grasp`` (3,) [m], ``R_arm_tool`` (3, 3) with no posture to continue:
    every seed of :func:`seeds_for`, then (when none is roomy) the random starts, each refined
    ``COLD_ITERATIONS`` steps; :func:`choose` picks."""
    p = np.asarray(p_arm_grasp, dtype=float)
    seeds = np.array(seeds_for(p))
    answers = cold_answers(p, R_arm_tool, seeds)
    if random_restarts and not any(a.ok and is_roomy(a.q, turn) for a in answers):
        answers += cold_answers(p, R_arm_tool, random_starts(random_restarts))
    return choose(answers, turn)


def position_first(answers: list[IkResult], p_arm_grasp: np.ndarray, R_arm_tool: np.ndarray) -> list[IkResult]:
    """``answers`` with each miss refined again position first (``POSITION_FIRST_WEIGHT``)."""
    miss = [k for k, a in enumerate(answers) if not a.ok]
    if not miss:
        return answers
    q = np.array([answers[k].q for k in miss])
    r = refine_batch(q, np.repeat(np.asarray(p_arm_grasp, dtype=float)[None], len(miss), 0),
                     np.repeat(np.asarray(R_arm_tool, dtype=float)[None], len(miss), 0), REFINE_ITERATIONS,
                     angle_weight=POSITION_FIRST_WEIGHT)
    out = list(answers)
    for n, k in enumerate(miss):
        out[k] = IkResult(r.q[n], float(r.position_error[n]), float(r.angle_error[n]))
    return out


def cold_answers(p_arm_grasp: np.ndarray, R_arm_tool: np.ndarray, starts: np.ndarray) -> list[IkResult]:
    """One answer per start posture (k, 6) for one target, all refined as a batch (``COLD_ITERATIONS`` steps,
    ``COLD_DAMPING``)."""
    k = len(starts)
    r = refine_batch(starts, np.repeat(np.asarray(p_arm_grasp, dtype=float)[None], k, 0),
                     np.repeat(np.asarray(R_arm_tool, dtype=float)[None], k, 0), COLD_ITERATIONS, COLD_DAMPING)
    return position_first(_answers(r), p_arm_grasp, R_arm_tool)


def _answers(r: TrackResult) -> list[IkResult]:
    return [IkResult(r.q[k], float(r.position_error[k]), float(r.angle_error[k])) for k in range(len(r.q))]


def track(p_arm_target: np.ndarray, R_arm_tool: np.ndarray, q_start: np.ndarray,
          stop_at_failure: bool = False) -> TrackResult:
    """Postures (n, 6) along targets ``p_arm_target`` (n, 3) [m], ``R_arm_tool`` (n, 3, 3) that follow one branch
    from ``q_start`` (6,) (the answer at sample 0): every sample starts from ``q_start`` with joint 1 turned by
    the change of the target's bearing, all solved as one batch; where neighbouring answers differ by more than
    ``TRACK_JUMP`` in any joint (another branch), or a sample misses, the samples from there on are solved in
    order, each from the previous answer. ``stop_at_failure``: the samples after the first one that still
    misses are not solved again (reported as missing: a check needs only the first)."""
    p = np.asarray(p_arm_target, dtype=float)
    R = np.asarray(R_arm_tool, dtype=float)
    n = len(p)
    bearing = np.unwrap(np.arctan2(p[:, 1], p[:, 0]))
    guess = np.repeat(np.asarray(q_start, dtype=float)[None], n, 0)
    guess[:, 0] = np.clip(guess[:, 0] + bearing - bearing[0], -JOINT_LIMITS[0], JOINT_LIMITS[0])
    guess[0] = q_start
    out = refine_batch(guess, p, R, TRACK_ITERATIONS)
    q, pe, ae = out.q, out.position_error, out.angle_error
    ok = out.ok.copy()
    jump = np.r_[False, np.abs(np.diff(q, axis=0)).max(axis=1) > TRACK_JUMP]
    trouble = np.flatnonzero(jump | ~ok)
    if len(trouble):
        # sequentially from the first trouble: each sample continues its predecessor, as the twin's arm does
        for k in range(max(int(trouble[0]), 1), n):
            if ok[k] and np.abs(q[k] - q[k - 1]).max() <= TRACK_JUMP:
                continue
            r = refine_batch(q[k - 1][None], p[k][None], R[k][None], REFINE_ITERATIONS)
            if not r.ok[0]:
                r = refine_batch(r.q, p[k][None], R[k][None], REFINE_ITERATIONS, angle_weight=POSITION_FIRST_WEIGHT)
            q[k], pe[k], ae[k], ok[k] = r.q[0], r.position_error[0], r.angle_error[0], r.ok[0]
            if not ok[k] and stop_at_failure:
                ok[k + 1:] = False
                break
    return TrackResult(q, pe, ae, ok)


def track_step(q_start: np.ndarray, turn: float, q_last: np.ndarray, p_arm_target: np.ndarray,
               R_arm_tool: np.ndarray) -> IkResult:
    """One sample of :func:`track`, for a caller that follows a trajectory tick by tick (the twin's replay): from
    ``q_start`` (6,) with joint 1 turned by ``turn`` [rad] (the target's bearing change since the start), kept if
    it reaches within ``TRACK_JUMP`` of ``q_last`` (6,); else from ``q_last``, then position first."""
    guess = np.asarray(q_start, dtype=float).copy()
    guess[0] = float(np.clip(guess[0] + turn, -JOINT_LIMITS[0], JOINT_LIMITS[0]))
    p = np.asarray(p_arm_target, dtype=float)[None]
    R = np.asarray(R_arm_tool, dtype=float)[None]
    r = refine_batch(guess[None], p, R, TRACK_ITERATIONS)
    if r.ok[0] and np.abs(r.q[0] - q_last).max() <= TRACK_JUMP:
        return IkResult(r.q[0], float(r.position_error[0]), float(r.angle_error[0]))
    r = refine_batch(np.asarray(q_last, dtype=float)[None], p, R, REFINE_ITERATIONS)
    if not r.ok[0]:
        r = refine_batch(r.q, p, R, REFINE_ITERATIONS, angle_weight=POSITION_FIRST_WEIGHT)
    return IkResult(r.q[0], float(r.position_error[0]), float(r.angle_error[0]))
