"""Timing of a base's approach path: ``time_arc`` for GCS's C2 cubic path (1-DoF Ruckig on its arc length, piece
by piece) and ``time_corners`` for its polyline (2-DoF Ruckig pieces through the corners, checked densely).

The arc length sigma makes q' a unit tangent and q'' the curvature vector, so per axis

    dq/dt = q' s1,   d2q/dt2 = q'' s1^2 + q' s2,   d3q/dt3 = q''' s1^3 + 3 q'' s1 s2 + q' s3

with s1, s2, s3 the sigma derivatives. A speed bound per point keeps the first two terms within V and (1 - alpha) A
(and the q''' term within ``CURVATURE_JERK`` J); the path is cut into short pieces, each with the lowest bound
around it as its speed cap, and the speeds at the cuts come from a forward and a backward pass with the
jerk-limited distance to change speed. Each piece is then one offline Ruckig (position interface, from rest in
acceleration to rest in acceleration) with |s2| <= alpha A and |s3| <= ``PATH_JERK`` J; the caller checks the
50 Hz output by finite differences and retimes slower if a share is broken.

The sigma -> s table is dense (``TABLE`` points per segment): a coarse linear table shows up as jerk at 50 Hz.
"""

from __future__ import annotations

import math

import numpy as np
import ruckig

from cograsp.runtime.planning.bezier import Chain
from cograsp.runtime.timing.limits import AxisLimits
from cograsp.runtime.timing.path import ChainPath

TABLE = 2000          # sigma -> s table points per chain segment
PIECE = 0.08          # [m] arc length of one piece
PATH_JERK = 0.4       # share of the jerk limit for q' s3
CURVATURE_JERK = 0.3  # share of the jerk limit for q''' s1^3
END_ZONE = 0.05       # [m] arc length at each end where the bound may be raised to the braking speed
MAX_DURATION = 600.0  # [s] a timing longer than this is given up (a bound collapsed somewhere)
RUN_SPREAD = 1.2      # pieces whose caps lie within this factor of the lowest in a run are timed as one


class ArcTable:
    """The chain by arc length: s(sigma) from a dense table, exact q, q', q'' there."""

    def __init__(self, C: np.ndarray):
        self.path = ChainPath(Chain(C, 1.0))
        s = np.linspace(0.0, self.path.length, len(C) * TABLE + 1)
        pts = self.path.at(s)
        speed = np.linalg.norm(pts.dq, axis=1)
        self.s_table = s
        self.sigma_table = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(s))])
        self.length = float(self.sigma_table[-1])

    def s_of(self, sigma: np.ndarray) -> np.ndarray:
        return np.interp(sigma, self.sigma_table, self.s_table)

    def derivatives(self, sigma: np.ndarray, third: bool = True):
        """(q' (n, 2), q'' (n, 2), abs(q''') (n, 2) or None) by arc length at increasing sigma (n,); q''' by
        differences of q'' (only with ``third``)."""
        p = self.path.at(self.s_of(sigma))
        speed = np.maximum(np.linalg.norm(p.dq, axis=1), 1e-9)[:, None]
        t = p.dq / speed
        dspeed = (p.dq * p.ddq).sum(axis=1)[:, None] / speed
        k = (p.ddq - t * dspeed) / speed**2
        d3 = (np.abs(np.gradient(k, sigma, axis=0)) if len(sigma) > 2 else np.zeros_like(k)) if third else None
        return t, k, d3


def _change_distance(v1: float, v2: float, a: float, j: float) -> float:
    """[m] a jerk-limited change of speed from v1 to v2 (rest in acceleration at both ends) needs at least."""
    dv = abs(v2 - v1)
    t = dv / a + a / j if dv >= a * a / j else 2.0 * math.sqrt(dv / j)
    return 0.5 * (v1 + v2) * t


def _reachable(v: float, ds: float, cap: float, a: float, j: float) -> float:
    """Largest speed <= cap reachable (or brakeable to v) within ds [m] from speed v."""
    if _change_distance(v, cap, a, j) <= ds:
        return cap
    lo, hi = v, cap
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _change_distance(v, mid, a, j) <= ds else (lo, mid)
    return lo


def time_arc(C: np.ndarray, limits: AxisLimits, rate: float, alpha: float = 0.5):
    """(times (n,), q (n, 2), dq (n, 2)) at ``rate`` along the C2 chain with control points (M, 4, 2), from rest to
    rest, within ``limits`` (already scaled to the share the caller allows); None when a piece cannot be timed."""
    arc = ArcTable(C)
    V, A, J = (float(np.min(x)) for x in limits)  # the base's axes share limits; the smallest binds
    grid = np.linspace(0.0, arc.length, max(int(arc.length / 0.005), 2) + 1)
    t, k, d3 = arc.derivatives(grid)
    with np.errstate(divide="ignore"):
        bound = np.minimum.reduce([
            np.min(V / np.maximum(np.abs(t), 1e-12), axis=1),
            np.min(np.sqrt((1 - alpha) * A / np.maximum(np.abs(k), 1e-12)), axis=1),
            np.min(np.cbrt(CURVATURE_JERK * J / np.maximum(d3, 1e-12)), axis=1)])
    a_s, j_s = alpha * A, PATH_JERK * J
    # at an end whose last two control points coincide the chain stands still and the curvature of the cubic grows
    # without bound over a vanishing length; the base brakes to rest there anyway: near the ends the bound is
    # raised to the speed of braking at a_s (the finite-difference check of the output has the last word)
    to_end = np.minimum(grid, arc.length - grid)
    near = to_end < END_ZONE
    bound[near] = np.maximum(bound[near], np.sqrt(a_s * np.maximum(to_end[near], grid[1])))
    n_pieces = max(int(math.ceil(arc.length / PIECE)), 1)
    cuts = np.linspace(0.0, arc.length, n_pieces + 1)
    piece_of = np.minimum(np.searchsorted(cuts, grid, side="right") - 1, n_pieces - 1)
    cap = np.array([bound[piece_of == p].min() if np.any(piece_of == p) else bound.min() for p in range(n_pieces)])
    cap = np.minimum(cap, np.minimum(np.r_[cap[1:], cap[-1]], np.r_[cap[0], cap[:-1]]))  # the turn may straddle
    # join neighbouring pieces of similar caps: every cut forces the path acceleration back to zero
    runs = [[0]]
    for p in range(1, n_pieces):
        low = min(cap[q] for q in runs[-1])
        if low / RUN_SPREAD <= cap[p] <= low * RUN_SPREAD:
            runs[-1].append(p)
        else:
            runs.append([p])
    cuts = np.r_[[cuts[r[0]] for r in runs], arc.length]
    cap = np.array([min(cap[q] for q in r) for r in runs])
    n_pieces = len(runs)
    u = np.r_[0.0, np.minimum(cap[:-1], cap[1:]), 0.0]
    ds = np.diff(cuts)
    for p in range(n_pieces):                      # forward: what can be reached
        u[p + 1] = min(u[p + 1], _reachable(u[p], ds[p], cap[p], a_s, j_s))
    for p in range(n_pieces - 1, -1, -1):          # backward: what can still be braked for
        u[p] = min(u[p], _reachable(u[p + 1], ds[p], cap[p], a_s, j_s))
    trajs = []
    for p in range(n_pieces):
        inp = ruckig.InputParameter(1)
        inp.current_position, inp.current_velocity, inp.current_acceleration = [cuts[p]], [u[p]], [0.0]
        inp.target_position, inp.target_velocity, inp.target_acceleration = [cuts[p + 1]], [u[p + 1]], [0.0]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [max(cap[p], u[p], u[p + 1], 1e-6)], [a_s], [j_s]
        traj = ruckig.Trajectory(1)
        try:
            ruckig.Ruckig(1).calculate(inp, traj)
        except ruckig.RuckigError:
            return None
        trajs.append(traj)
    starts = np.concatenate([[0.0], np.cumsum([tr.duration for tr in trajs])])
    if starts[-1] > MAX_DURATION:
        return None
    times = np.arange(int(math.ceil(starts[-1] * rate - 1e-9)) + 1) / rate
    sigma, sigma_dot = np.zeros(len(times)), np.zeros(len(times))
    which = np.minimum(np.searchsorted(starts, times, side="right") - 1, n_pieces - 1)
    for i, (tt, p) in enumerate(zip(times, which)):
        pos, vel, _ = trajs[p].at_time(min(tt - starts[p], trajs[p].duration))
        sigma[i], sigma_dot[i] = pos[0], vel[0]
    if np.any(sigma_dot < -1e-6) or np.any(np.diff(sigma) < -1e-6):
        return None  # a piece ran backwards: the cut speeds did not fit it
    sigma = np.clip(sigma, 0.0, arc.length)
    q = arc.path.at(arc.s_of(sigma)).q
    tangent = arc.derivatives(sigma, third=False)[0]
    return times, q, tangent * sigma_dot[:, None]


CORNER_SPEED = 0.6    # share of the speed limit tried at a corner of a polyline, before halving
CORNER_TRIES = 6      # halvings of a corner speed before the base stops there
CHECK_RATE = 200.0    # [Hz] the pieces are checked against the obstacles at this rate (and the chords between)


def time_corners(corners: np.ndarray, limits: AxisLimits, rate: float, is_clear) -> tuple | None:
    """(times, q, dq) through the polyline's corners (k, 2) without stopping where it can: one 2-DoF offline Ruckig
    per piece from (corner, velocity, zero acceleration) to the next, the velocity at a corner along the bisector
    of its two pieces. Ruckig cuts the corner inwards, towards what the polyline wraps around, so every piece is
    checked with ``is_clear(points (n, 2)) -> bool`` at ``CHECK_RATE`` and the speeds at its ends are halved
    until it passes (at rest both ends a piece is a straight line: phase synchronisation). ``limits`` are those the
    caller allows. None when a piece cannot be timed."""
    k = len(corners)
    d = np.diff(corners, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    speed = np.zeros(k)
    bisector = np.zeros((k, 2))
    for c in range(1, k - 1):
        b = d[c - 1] + d[c]
        cos_turn = float(d[c - 1] @ d[c])
        if np.linalg.norm(b) > 1e-6 and cos_turn > 0.0:  # turns beyond 90 degrees stop
            bisector[c] = b / np.linalg.norm(b)
            # per-axis speed limit along the bisector, scaled down with the turn
            speed[c] = CORNER_SPEED * cos_turn * float(np.min(limits.velocity / np.maximum(np.abs(bisector[c]),
                                                                                        1e-9)))
    tries = np.zeros(k, dtype=int)
    while True:
        trajs = [_piece(corners[c], speed[c] * bisector[c], corners[c + 1], speed[c + 1] * bisector[c + 1], limits)
                 for c in range(k - 1)]
        if any(t is None for t in trajs):
            return None
        bad = [c for c, t in enumerate(trajs) if not is_clear(_sample_piece(t, CHECK_RATE))]
        if not bad:
            break
        if any(speed[c] == 0 and speed[c + 1] == 0 for c in bad):
            return None  # a straight piece from rest to rest collides: the polyline itself is not free
        for c in bad:
            for end in (c, c + 1):
                if speed[end] > 0:
                    tries[end] += 1
                    speed[end] = 0.0 if tries[end] >= CORNER_TRIES else 0.5 * speed[end]
    starts = np.concatenate([[0.0], np.cumsum([t.duration for t in trajs])])
    times = np.arange(int(math.ceil(starts[-1] * rate - 1e-9)) + 1) / rate
    which = np.minimum(np.searchsorted(starts, times, side="right") - 1, len(trajs) - 1)
    q, dq = np.zeros((len(times), 2)), np.zeros((len(times), 2))
    for i, (t, c) in enumerate(zip(times, which)):
        p, v, _ = trajs[c].at_time(min(t - starts[c], trajs[c].duration))
        q[i], dq[i] = p, v
    return times, q, dq


def _piece(p0, v0, p1, v1, limits: AxisLimits):
    inp = ruckig.InputParameter(2)
    inp.current_position, inp.current_velocity, inp.current_acceleration = list(p0), list(v0), [0.0, 0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = list(p1), list(v1), [0.0, 0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = (x.tolist() for x in limits)
    if not np.any(v0) and not np.any(v1):
        inp.synchronization = ruckig.Synchronization.Phase  # straight from rest to rest
    traj = ruckig.Trajectory(2)
    try:
        ruckig.Ruckig(2).calculate(inp, traj)
    except ruckig.RuckigError:
        return None
    return traj


def _sample_piece(traj, rate: float) -> np.ndarray:
    times = np.r_[np.arange(0.0, traj.duration, 1.0 / rate), traj.duration]
    return np.array([traj.at_time(t)[0] for t in times])
