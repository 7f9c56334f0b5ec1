"""The twin's contact judge (``cograsp.sim_twin.contacts.step_contacts``) against Bullet's kept contact points: a point
that the solver still reports as penetrating after the bodies parted is not a contact; a real penetration is, with the
depth of a fresh closest-point query."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

pybullet = pytest.importorskip("pybullet")

from pybullet_utils.bullet_client import BulletClient  # noqa: E402

from cograsp.sim_twin.contacts import CONTACT_DEPTH_TOL, step_contacts  # noqa: E402

# a prism sliding and turning past a wall's corner: found by a seeded search for Bullet's stale kept point (its
# refreshed distance along the old normal turns negative while the prism is millimetres clear)
CORNER_GAP = 0.005033839440345914            # [m] a prism vertex starts this far from the corner in x and in y
YAW0 = 2.690530168956694                     # [rad]
V = (-0.012081772252775139, 0.04870330716991289)   # [m/s]
OMEGA = (-0.22124517325870974, 0.047194754877187606, 0.09333583001502588)   # [rad/s]
PRISM = [(-0.3, -0.1), (0.3, -0.1), (0.0, 0.3)]    # [m] outline, 4 cm thick


def _world(gap: float = CORNER_GAP):
    """A static wall whose corner edge is the z axis, and a free prism with a vertex ``gap`` [m] off it in x and y."""
    p = BulletClient(connection_mode=pybullet.DIRECT)
    p.setGravity(0, 0, 0)
    wall = p.createMultiBody(0, p.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[0.15, 1.2, 1.0]),
                             basePosition=[0.15, 1.2, 1.0])
    verts = [[x, y, z] for z in (-0.02, 0.02) for x, y in PRISM]
    prism = p.createMultiBody(1.0, p.createCollisionShape(pybullet.GEOM_MESH, vertices=verts), basePosition=[0, 0, 0.5])
    c, s = np.cos(YAW0), np.sin(YAW0)
    corners = np.array(PRISM) @ np.array([[c, -s], [s, c]]).T
    nearest = corners[int(np.argmax(corners.sum(axis=1)))]
    x, y = np.array([-gap, -gap]) - nearest
    p.resetBasePositionAndOrientation(prism, [x, y, 0.5], p.getQuaternionFromEuler([0, 0, YAW0]))
    p.changeDynamics(prism, -1, linearDamping=0, angularDamping=0)
    world = SimpleNamespace(pb=pybullet, p=p, client_id=p._client, obstacle_kind={wall: "wall"}, object=prism,
                            name=lambda body, link: {wall: "wall_1", prism: "object"}.get(body, "?"))
    return p, wall, prism, world


def _drive(p, prism, steps: int, velocity=V, omega=OMEGA):
    for _ in range(steps):
        p.resetBaseVelocity(prism, [velocity[0], velocity[1], 0.0], list(omega))
        p.stepSimulation()


def test_a_kept_point_the_bodies_have_left_is_not_a_contact():
    p, wall, prism, world = _world()
    try:
        stale = None
        for step in range(120):
            _drive(p, prism, 1)
            kept = [c for c in p.getContactPoints(prism, wall) if c[8] < -CONTACT_DEPTH_TOL]
            if kept:
                stale = (step, min(c[8] for c in kept))
                break
        assert stale is not None, "the solver never reported the kept point (the scenario no longer reproduces it)"
        clearance = min(c[8] for c in p.getClosestPoints(prism, wall, 0.05))
        assert clearance > 1e-3, f"the prism really touches ({clearance * 1e3:.2f} mm): not a stale point"
        assert list(step_contacts(world, {})) == []
    finally:
        p.disconnect()


def test_a_real_penetration_is_a_contact_with_its_fresh_depth():
    p, wall, prism, world = _world(gap=-0.005)   # the vertex 5 mm inside the corner in x and in y
    try:
        _drive(p, prism, 1, velocity=(0.0, 0.0), omega=(0.0, 0.0, 0.0))
        found = list(step_contacts(world, {}))
        assert [f[:3] for f in found] and all(f[:3] == ("object_wall", "object", "wall_1") for f in found)
        depth = max(f[4] for f in found)
        fresh = -min(c[8] for c in p.getClosestPoints(prism, wall, 0.0))
        assert depth == pytest.approx(fresh) and depth > 1e-3
    finally:
        p.disconnect()
