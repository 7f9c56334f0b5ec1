"""Contacts that should not happen in the twin, classified one way for the offline replay (``cograsp.sim_twin.replay``)
and for the live twin (``TwinServer``): the kinds, the tolerances, the classifier and the log of first occurrences.

Kinds: ``base_obstacle``, ``arm_table``, ``arm_wall``, ``arm_floor``, ``object_wall``, ``object_table``,
``object_floor``, ``robot_robot``, ``base_object``, ``arm_object`` (an arm link touching the object, or a
gripper touching it farther than ``GRASP_ALLOWANCE`` from the grasp element it holds or closes on), and the
replay's tick checks ``out_of_reach``, ``base_speed``, ``outside_map``. Self-contact of one robot is not modelled.

The fingers hold the element, so gripper-object pairs are excluded from the solver (``TwinWorld``) and checked by
closest points (:func:`gripper_object_contacts`); every other pair comes from the solver's contact points
(:func:`step_contacts`), at any penetration beyond ``CONTACT_DEPTH_TOL``.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import NamedTuple

import numpy as np

CONTACT_DEPTH_TOL = 1e-5   # [m] penetration that counts as a contact: the solver stops a base at a wall within
                           # a fraction of a millimetre, so any real touch counts (near pairs report distance > 0)
GRASP_ALLOWANCE = 0.08     # [m] a gripper may touch the object this close to its grasp element (as candidates)
# the replay's kinds first, in their order (dataset shards index label reasons by position), the live twin's after
KINDS = ("base_obstacle", "arm_table", "arm_wall", "object_wall", "object_table", "robot_robot", "base_object",
         "arm_object", "out_of_reach", "base_speed", "outside_map", "arm_floor", "object_floor")


class Contact(NamedTuple):
    """One thing that should not happen.

    Attributes:
        time: [s] along the trajectory (replay) or since the twin went live (serve).
        kind: one of ``KINDS``.
        body_a, body_b: names (``robot1.link_4``, ``wall_2``, ``object``, ``object.grasp_3``, ``map_bounds``).
        position: (3,) world point of the contact [m] (the grasp target for ``out_of_reach``).
        amount: penetration [m], IK residual [m], speed [m/s] or distance outside the map [m].
    """

    time: float
    kind: str
    body_a: str
    body_b: str
    position: tuple[float, float, float]
    amount: float

    def describe(self) -> str:
        x, y, z = self.position
        return (f"t = {self.time:6.3f} s  {self.kind:<13} {self.body_a} - {self.body_b}"
                f"  at ({x:.3f}, {y:.3f}, {z:.3f})  amount {self.amount:.4f}")


class ContactLog:
    """The first :class:`Contact` of each (kind, body_a, body_b) and how many checks saw it."""

    def __init__(self):
        self.first: dict[tuple[str, str, str], Contact] = {}
        self.count: dict[tuple[str, str, str], int] = {}

    def add(self, t, kind, a, b, position, amount) -> Contact | None:
        """Record one sighting; the new :class:`Contact` when it is the first of its key, else None."""
        key = (kind, a, b)
        self.count[key] = self.count.get(key, 0) + 1
        if key in self.first:
            return None
        c = Contact(float(t), kind, a, b, tuple(float(v) for v in position), float(amount))
        self.first[key] = c
        return c

    def events(self) -> list[Contact]:
        """First occurrences in time order."""
        return sorted(self.first.values(), key=lambda e: e.time)

    def __bool__(self) -> bool:
        return bool(self.first)


def classify(world, robot_of: dict, body_a: int, link_a: int, body_b: int, link_b: int
             ) -> tuple[str | None, str, str]:
    """(kind or None when allowed, name a, name b) of a solver contact; the robot or object comes first.
    ``world`` is a ``TwinWorld`` (its ``obstacle_kind`` maps static bodies to ``wall``, ``table`` or ``floor``);
    ``robot_of`` maps a robot's body id to its ``RobotHandles``."""
    kinds = world.obstacle_kind
    na, nb = world.name(body_a, link_a), world.name(body_b, link_b)
    if body_a in kinds and body_b not in kinds:
        body_a, link_a, body_b, link_b, na, nb = body_b, link_b, body_a, link_a, nb, na
    if body_b in kinds:
        if body_a in kinds:
            return None, na, nb
        kind = kinds[body_b]
        if body_a == world.object:
            return f"object_{kind}", na, nb
        if body_a in robot_of:
            robot = robot_of[body_a]
            if link_a == robot.base_y:  # the base box is the base_y joint's child link
                return "base_obstacle", na, nb
            return f"arm_{kind}", na, nb
        return None, na, nb
    if body_a in robot_of and body_b in robot_of:
        if body_a == body_b:
            return None, na, nb  # self-contact is not modelled
        return "robot_robot", na, nb
    if world.object in (body_a, body_b):
        if body_a == world.object:
            body_a, link_a, body_b, link_b, na, nb = body_b, link_b, body_a, link_a, nb, na
        robot = robot_of.get(body_a)
        if robot is None:
            return None, na, nb
        return ("base_object" if link_a == robot.base_y else "arm_object"), na, nb
    return None, na, nb


def step_contacts(world, robot_of: dict) -> Iterator[tuple[str, str, str, tuple, float, int, int]]:
    """The solver contacts of the last physics step that count: (kind, name a, name b, world point (3,),
    penetration [m], body a, body b) with the robot or object first."""
    pb, cid = world.pb, world.client_id
    confirmed: dict[tuple[int, int, int, int], tuple | None] = {}
    for c in pb.getContactPoints(physicsClientId=cid):
        if c[8] > -CONTACT_DEPTH_TOL:
            continue
        kind, na, nb = classify(world, robot_of, c[1], c[3], c[2], c[4])
        if not kind:
            continue
        key = (c[1], c[3], c[2], c[4])
        if key not in confirmed:
            confirmed[key] = _deepest_point(pb, cid, *key)
        deepest = confirmed[key]
        if deepest is not None:
            yield kind, na, nb, deepest[5], -deepest[8], c[1], c[2]


def _deepest_point(pb, cid: int, body_a: int, link_a: int, body_b: int, link_b: int) -> tuple | None:
    """The closest-point query's deepest point between two links, or None when they do not penetrate.

    Bullet keeps a pair's contact points from step to step and refreshes a kept point's distance along its old
    normal: a point made where a corner slid past can read as penetrating millimetres after the bodies parted
    (measured: -0.02 mm reported while the two were 6.6 mm apart, a false ``object_wall``). A fresh query
    decides."""
    points = pb.getClosestPoints(body_a, body_b, 0.0, link_a, link_b, physicsClientId=cid)
    deepest = min(points, key=lambda c: c[8], default=None)
    return deepest if deepest is not None and deepest[8] <= -CONTACT_DEPTH_TOL else None


def gripper_object_contacts(world, robot, p_allowed: Sequence[np.ndarray]
                            ) -> Iterator[tuple[str, str, tuple, float]]:
    """Contacts of ``robot``'s gripper links with the object farther than ``GRASP_ALLOWANCE`` from every point of
    ``p_allowed`` (world (3,) each: the element it holds, or those it may be closing on): (gripper link name,
    object part name, world point (3,), penetration [m])."""
    p, names = world.p, world.names
    allowed = np.asarray(p_allowed, dtype=float).reshape(-1, 3)
    for link in robot.gripper_links:
        for c in p.getClosestPoints(robot.body, world.object, 0.0, link):
            if c[8] > -CONTACT_DEPTH_TOL:
                continue
            if len(allowed) and float(np.min(np.linalg.norm(allowed - np.array(c[5]), axis=1))) <= GRASP_ALLOWANCE:
                continue
            yield names[(robot.body, link)], world.name(c[2], c[4]), c[5], -c[8]
