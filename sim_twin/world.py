"""The PyBullet twin world of one situation, built from the same configs as the planner.

- obstacles: static boxes with their heights (walls and tables);
- the object: its convex pieces (``ObjectConfig.convex_pieces``) extruded to its thickness at grasp height, with a
  vertical cylindrical grasp element at every grasp point (``GRASP_ELEMENT_RADIUS``, ``GRASP_ELEMENT_HEIGHT``);
- two robots (``cograsp.sim_twin.robot_urdf``): a Dingo-O base box on world x/y prismatic joints at the configured yaw,
  with a Gen3-lite arm and a two-finger gripper;
- a floor that is drawn but never collides (the bases ride their joints; nothing rests on the floor).

Every (body, link) has a name for reports: ``wall_1``, ``table_1``, ``object``, ``object.grasp_3``,
``robot1.base``, ``robot2.link_4``, ``robot1.finger_left``.
"""

from __future__ import annotations

import os
import tempfile
from typing import NamedTuple

import numpy as np

from cograsp.runtime.arm.poses import arm_base_in_world
from cograsp.runtime.config.objects import HANDLE_LENGTH, HANDLE_RADIUS
from cograsp.runtime.scene.situation import Situation
from cograsp.sim_twin.robot_urdf import GRIPPER_LINKS, joint_indices, robot_urdf

PHYSICS_HZ = 240.0
GRASP_ELEMENT_RADIUS = HANDLE_RADIUS  # [m] the handle the fingers close on
GRASP_ELEMENT_HEIGHT = HANDLE_LENGTH  # [m] centred on the grasp height
#: [kg/m^3] foam board: the novel panels weigh 0.57-0.94 kg at 4 cm, what two Gen3-lite arms (0.5 kg payload each)
#: can carry. At 400 (plywood-like, 7.6-12.6 kg) the arms' 40 N m joints gave way under the load: a held triangle's
#: far handle sagged 59 mm (asymmetric panel 90 mm) against 6.4 (5.9) mm at 30, and touched its start table
OBJECT_DENSITY = 30.0
HINGE_HALF_LENGTH = 0.02      # [m] the two point constraints of a grasp sit this far above and below its centre
GRASP_MAX_FORCE = 500.0       # [N] per point constraint
BASE_FORCE = 2000.0           # [N] base drive force bound
ARM_TORQUE = 40.0             # [N m] arm joint torque bound
#: PyBullet solver iterations per step. Two arms holding one object close a kinematic loop that the iterative solver
#: settles only so far: a triangle held by two handles on one side rolls about them by 21.9 / 7.5 / 3.8 / 2.3 deg at
#: 10 / 30 / 60 / 100 iterations (steady after 2 s; its tip 4 cm lower at 60), for a replay real-time factor of
#: 13.1 / 8.3 / 7.1 / 6.2 (measured with a 400 kg/m^3 triangle; at 60 iterations the sag is mostly the load's:
#: see OBJECT_DENSITY)
SOLVER_ITERATIONS = 60
#: the live twin (``cograsp.sim_twin.backends.server``) runs in real time on two cores shared with the runtime: it keeps
#: the cheaper count it was measured with in the bus and serve benchmarks (its held object droops more)
LIVE_SOLVER_ITERATIONS = 10


class RobotHandles(NamedTuple):
    """One robot in the world: body id, joint indices (see ``cograsp.sim_twin.robot_urdf``) and link names."""

    index: int  # 1 or 2
    body: int
    base_x: int
    base_y: int
    arm: tuple[int, ...]
    tool: int
    fingers: tuple[int, int]
    gripper_links: tuple[int, ...]
    link_names: dict[int, str]


def _write_urdf(text: str, name: str, folder: str) -> str:
    path = os.path.join(folder, name)
    with open(path, "w") as f:
        f.write(text)
    return path


class TwinWorld:
    """A PyBullet world for ``situation`` (DIRECT unless ``gui``). ``close()`` disconnects it."""

    def __init__(self, situation: Situation, gui: bool = False, physics_hz: float = PHYSICS_HZ,
                 solver_iterations: int = SOLVER_ITERATIONS):
        import pybullet
        from pybullet_utils.bullet_client import BulletClient

        self.situation = situation
        self.pb = pybullet
        self.p = BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)
        #: the client's id, for raw ``self.pb`` calls in hot loops (the client wrapper costs as much as short calls)
        self.client_id = self.p._client
        self.dt = 1.0 / physics_hz
        p = self.p
        p.setTimeStep(self.dt)
        p.setGravity(0.0, 0.0, -9.81)
        p.setPhysicsEngineParameter(numSolverIterations=int(solver_iterations))
        if gui:
            p.configureDebugVisualizer(pybullet.COV_ENABLE_GUI, 0)
        self.names: dict[tuple[int, int], str] = {}
        self.obstacle_kind: dict[int, str] = {}
        self._build_floor()
        self._build_obstacles()
        self._build_object()
        with tempfile.TemporaryDirectory() as tmp:
            self.robots = tuple(self._build_robot(k, tmp) for k in (1, 2))
        # the fingers hold the object: no solver contacts between a gripper and the object (checked by geometry)
        for r in self.robots:
            for link in r.gripper_links:
                for olink in range(-1, p.getNumJoints(self.object)):
                    p.setCollisionFilterPair(r.body, self.object, link, olink, 0)
        self.grasp_constraints: list[int] = []

    # -- building ------------------------------------------------------------------------------------------------
    def _build_floor(self) -> None:
        lo, hi = self.situation.scene.lower, self.situation.scene.upper
        half = [0.5 * (hi[0] - lo[0]), 0.5 * (hi[1] - lo[1]), 0.005]
        vis = self.p.createVisualShape(self.pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.85, 0.85, 0.82, 1])
        self.floor = self.p.createMultiBody(0.0, -1, vis, [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), -0.005])

    def _build_obstacles(self) -> None:
        self.obstacles: dict[str, int] = {}
        for o in self.situation.scene.obstacles:
            half = [0.5 * o.size[0], 0.5 * o.size[1], 0.5 * o.height]
            col = self.p.createCollisionShape(self.pb.GEOM_BOX, halfExtents=half)
            color = [0.45, 0.45, 0.5, 1] if o.kind == "wall" else [0.6, 0.42, 0.25, 1]
            vis = self.p.createVisualShape(self.pb.GEOM_BOX, halfExtents=half, rgbaColor=color)
            body = self.p.createMultiBody(0.0, col, vis, [o.center[0], o.center[1], 0.5 * o.height],
                                          self.p.getQuaternionFromEuler([0, 0, o.yaw]))
            self.obstacles[o.name] = body
            self.names[(body, -1)] = o.name
            self.obstacle_kind[body] = o.kind

    def _build_object(self) -> None:
        obj = self.situation.object
        pb, p = self.pb, self.p
        t = obj.thickness
        pieces = []
        for piece in obj.convex_pieces:
            v = piece.vertices
            verts = [[float(x), float(y), z] for z in (-0.5 * t, 0.5 * t) for x, y in v]
            pieces.append((p.createCollisionShape(pb.GEOM_MESH, vertices=verts),
                           p.createVisualShape(pb.GEOM_MESH, vertices=verts, indices=_prism_indices(len(v)),
                                               rgbaColor=[0.2, 0.45, 0.85, 1]),
                           piece.area))
        mass = OBJECT_DENSITY * obj.area * t
        r, hgt = GRASP_ELEMENT_RADIUS, GRASP_ELEMENT_HEIGHT
        g_col = p.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=hgt)
        g_vis = p.createVisualShape(pb.GEOM_CYLINDER, radius=r, length=hgt, rgbaColor=[0.9, 0.2, 0.2, 1])
        links = [(c, v, mass * a / obj.area, (0.0, 0.0, 0.0)) for c, v, a in pieces[1:]]
        links += [(g_col, g_vis, 0.02, (float(x), float(y), 0.0)) for x, y in obj.grasp_points]
        T0 = self.situation.T_world_object_start
        self.object = p.createMultiBody(
            baseMass=mass * pieces[0][2] / obj.area, baseCollisionShapeIndex=pieces[0][0],
            baseVisualShapeIndex=pieces[0][1], basePosition=[T0.x, T0.y, obj.grasp_height],
            baseOrientation=p.getQuaternionFromEuler([0, 0, T0.yaw]),
            linkMasses=[m for *_, m, _ in links], linkCollisionShapeIndices=[c for c, *_ in links],
            linkVisualShapeIndices=[v for _, v, *_ in links], linkPositions=[pos for *_, pos in links],
            linkOrientations=[[0, 0, 0, 1]] * len(links), linkInertialFramePositions=[[0, 0, 0]] * len(links),
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * len(links), linkParentIndices=[0] * len(links),
            linkJointTypes=[pb.JOINT_FIXED] * len(links), linkJointAxis=[[0, 0, 1]] * len(links))
        n_extra = len(pieces) - 1
        self.names[(self.object, -1)] = "object"
        for k in range(n_extra):
            self.names[(self.object, k)] = "object"
        #: link index of the grasp element of each grasp point
        self.grasp_links = tuple(n_extra + g for g in range(len(obj.grasp_points)))
        for g, link in enumerate(self.grasp_links):
            self.names[(self.object, link)] = f"object.grasp_{g}"

    def _build_robot(self, k: int, folder: str) -> RobotHandles:
        base = self.situation.robots.base
        urdf = robot_urdf(f"robot{k}", base.footprint, base.yaw, self.situation.robots.arm_mount)
        path = _write_urdf(urdf, f"robot{k}.urdf", folder)
        body = self.p.loadURDF(path, useFixedBase=True)
        idx = joint_indices(self.p, body)
        link_names = {}
        for name, j in idx.items():
            if name in ("carriage", "anchor") or name.endswith("_joint") or name.startswith("joint_"):
                continue
            link_names[j] = f"robot{k}.{name}"
        for j, name in link_names.items():
            self.names[(body, j)] = name
        self.names[(body, -1)] = f"robot{k}.anchor"
        handles = RobotHandles(
            index=k, body=body, base_x=idx["base_x"], base_y=idx["base_y"],
            arm=tuple(idx[f"joint_{i}"] for i in range(1, 7)), tool=idx["tool"],
            fingers=(idx["finger_left_joint"], idx["finger_right_joint"]),
            gripper_links=tuple(idx[n] for n in GRIPPER_LINKS), link_names=link_names)
        # position motors start at zero force so nothing drifts before the first command
        for j in range(self.p.getNumJoints(body)):
            self.p.setJointMotorControl2(body, j, self.pb.VELOCITY_CONTROL, force=0.0)
        return handles

    # -- state ---------------------------------------------------------------------------------------------------
    def name(self, body: int, link: int) -> str:
        return self.names.get((body, link), f"body{body}.link{link}")

    def set_robot(self, robot: RobotHandles, p_world_base: np.ndarray, q_arm: np.ndarray,
                  finger_gap: float = GRASP_ELEMENT_RADIUS) -> None:
        """Teleport a robot: base centre (2,) [m], arm joints (6,) [rad], fingers at ``finger_gap`` [m]."""
        self.p.resetJointState(robot.body, robot.base_x, float(p_world_base[0]))
        self.p.resetJointState(robot.body, robot.base_y, float(p_world_base[1]))
        for j, q in zip(robot.arm, q_arm):
            self.p.resetJointState(robot.body, j, float(q))
        for j in robot.fingers:
            self.p.resetJointState(robot.body, j, float(finger_gap))

    def set_object(self, x: float, y: float, yaw: float) -> None:
        h = self.situation.object.grasp_height
        self.p.resetBasePositionAndOrientation(self.object, [x, y, h], self.p.getQuaternionFromEuler([0, 0, yaw]))
        self.p.resetBaseVelocity(self.object, [0, 0, 0], [0, 0, 0])

    def grasp(self, robot: RobotHandles, grasp_index: int) -> None:
        """Hold grasp element ``grasp_index`` with ``robot``'s gripper: a vertical hinge made of two point
        constraints (the gripper may turn about the element, as on a handle)."""
        link = self.grasp_links[grasp_index]
        for s in (-1.0, 1.0):
            # tool x points down while grasping, element z points up
            c = self.p.createConstraint(robot.body, robot.tool, self.object, link, self.pb.JOINT_POINT2POINT,
                                        [0, 0, 0], [s * HINGE_HALF_LENGTH, 0, 0], [0, 0, -s * HINGE_HALF_LENGTH])
            self.p.changeConstraint(c, maxForce=GRASP_MAX_FORCE)
            self.grasp_constraints.append(c)

    def arm_base_in_world(self, p_world_base: np.ndarray) -> tuple[np.ndarray, float]:
        """(position (3,) [m], yaw [rad]) of a robot's arm base frame for a base centre (2,) [m]."""
        yaw = self.situation.robots.base.yaw
        return arm_base_in_world(p_world_base, yaw, self.situation.robots.arm_mount), yaw

    def close(self) -> None:
        if self.p is not None:
            self.p.disconnect()
            self.p = None

    def __enter__(self) -> TwinWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _prism_indices(n: int) -> list[int]:
    """Triangles of a convex prism whose 2n vertices are the bottom ring then the top ring (both CCW)."""
    tri = []
    for k in range(1, n - 1):
        tri += [0, k + 1, k]              # bottom, facing down
        tri += [n, n + k, n + k + 1]      # top, facing up
    for k in range(n):
        a, b = k, (k + 1) % n
        tri += [a, b, n + b, a, n + b, n + a]
    return tri
