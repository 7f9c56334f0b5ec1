"""The time-optimal reference: Drake's TOPP-RA on the same path, with the velocity and acceleration limits alone (no
jerk limit), which the jerk-limited timing (:mod:`cograsp.runtime.timing.path`) cannot beat. Tests and the timing
benchmark measure the shipped timing against it; the runtime does not use it.
"""

from __future__ import annotations

import time

import numpy as np


def toppra_duration(chain, limits, usage: float, rate: float):
    """(duration [s], compute [s], positions (n, 7) and path parameters (n,) at ``rate``) of Drake's Toppra on the
    chain's path."""
    from pydrake.multibody.optimization import CalcGridPointsOptions, Toppra
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import PrismaticJoint, SpatialInertia, UnitInertia
    from pydrake.trajectories import PiecewisePolynomial

    from cograsp.runtime.timing.path import ChainPath

    path = ChainPath(chain)
    t0 = time.perf_counter()
    breaks = np.arange(len(path.C) + 1) * path.h
    ends = path.at(breaks)
    traj = PiecewisePolynomial.CubicHermite(breaks, ends.q.T, ends.dq.T)  # exact: each segment is a cubic
    plant = MultibodyPlant(0.0)   # one prismatic joint per axis of q: Toppra's joint limits act on q directly
    parent = plant.world_body()
    for k in range(path.dofs):
        body = plant.AddRigidBody(f"axis{k}", SpatialInertia(1.0, np.zeros(3), UnitInertia(1, 1, 1)))
        plant.AddJoint(PrismaticJoint(f"q{k}", parent.body_frame(), body.body_frame(), [1.0, 0.0, 0.0]))
        parent = body
    plant.Finalize()
    options = CalcGridPointsOptions()
    options.max_err, options.max_iter, options.max_seg_length, options.min_points = 1e-3, 100, 0.05, 200
    grid = Toppra.CalcGridPoints(traj, options)
    toppra = Toppra(traj, plant, grid)
    big = 1e6  # Toppra needs finite limits: the object's axes get a bound that never binds
    v = np.where(np.isfinite(limits.velocity), usage * limits.velocity, big)
    a = np.where(np.isfinite(limits.acceleration), usage * limits.acceleration, big)
    toppra.AddJointVelocityLimit(-v, v)
    toppra.AddJointAccelerationLimit(-a, a)
    s_of_t = toppra.SolvePathParameterization()
    compute = time.perf_counter() - t0
    if s_of_t is None:
        raise RuntimeError("Toppra found no parameterisation")
    times = np.arange(0.0, s_of_t.end_time() + 1e-9, 1.0 / rate)
    s = np.clip([s_of_t.value(t)[0, 0] for t in times], 0.0, path.length)
    return s_of_t.end_time(), compute, path.at(s).q, s
