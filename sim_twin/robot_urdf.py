"""URDF text of one robot of the twin: a Dingo-O base on two world prismatic joints and a Gen3-lite arm on top.

Generated from ``cograsp.runtime.arm.gen3lite.DH``, the link shapes of ``cograsp.runtime.arm.links`` and the robot
config; primitive collision shapes only (boxes, cylinders), no meshes. Link frames: ``link_i`` is DH frame i-1 turned by
q_i about its z axis, so the origin of joint i+1 in ``link_i`` is the constant part of DH row i
(``gen3lite.fixed_part``); ``tool`` is DH frame 6.

Modelling choices (ours, documented in docs/twin.md):
- the base is an axis-aligned box of the configured footprint from ``CHASSIS_BOTTOM`` to the mounting plate
  (the z of ``RobotsConfig.arm_mount``), driven in world x and y by two prismatic joints, at the configured
  constant world yaw (the twin has no wheels);
- the arm base sits at ``RobotsConfig.arm_mount`` (by default on the chassis top at the base centre), its zero
  facing the base's +x, so the candidates' reach band, measured from the base centre, is measured from the arm's
  joint-1 axis;
- the gripper is a palm box and two finger boxes on prismatic joints along the tool y axis (the closing axis).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from cograsp.runtime.arm import gen3lite
from cograsp.runtime.arm.links import ARM_RADII, CHASSIS_BOTTOM, FINGER, FINGER_TIP, FINGER_TRAVEL, PALM

__all__ = ["ARM_LINKS", "CHASSIS_BOTTOM", "FINGER_TRAVEL", "GRIPPER_LINKS", "RobotLinks", "arm_urdf", "joint_indices",
           "robot_urdf"]

ARM_LINKS = tuple(f"link_{i}" for i in range(1, 7))
GRIPPER_LINKS = ("tool", "palm", "finger_left", "finger_right")


class RobotLinks(NamedTuple):
    """Joint indices in the loaded body (PyBullet numbers joints and their child links alike)."""

    base_x: int
    base_y: int
    arm: tuple[int, ...]
    tool: int
    fingers: tuple[int, int]


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw of a rotation matrix (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    pitch = float(np.arcsin(-np.clip(R[2, 0], -1.0, 1.0)))
    if abs(np.cos(pitch)) > 1e-9:
        roll = float(np.arctan2(R[2, 1], R[2, 2]))
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    else:  # gimbal lock: put everything into yaw
        roll = 0.0
        yaw = float(np.arctan2(-R[0, 1], R[1, 1]))
    return roll, pitch, yaw


def _origin(xyz, rpy=(0.0, 0.0, 0.0)) -> str:
    return '<origin xyz="{:.9g} {:.9g} {:.9g}" rpy="{:.9g} {:.9g} {:.9g}"/>'.format(*xyz, *rpy)


def _inertial(mass: float, inertia: float = 1e-3) -> str:
    return (f'<inertial><origin xyz="0 0 0"/><mass value="{mass:g}"/>'
            f'<inertia ixx="{inertia:g}" iyy="{inertia:g}" izz="{inertia:g}" ixy="0" ixz="0" iyz="0"/></inertial>')


def _shape(geometry: str, xyz, rpy, rgba: str) -> str:
    o = _origin(xyz, rpy)
    # one material name per colour: URDF rejects a name defined twice with different colours
    material = "c_" + rgba.replace(" ", "_").replace(".", "")
    return (f'<visual>{o}<geometry>{geometry}</geometry><material name="{material}">'
            f'<color rgba="{rgba}"/></material></visual><collision>{o}<geometry>{geometry}</geometry></collision>')


def _cylinder_between(p0: np.ndarray, p1: np.ndarray, radius: float, rgba: str) -> str:
    """A cylinder of ``radius`` from p0 to p1 (both (3,) in the link frame)."""
    axis = np.asarray(p1, float) - np.asarray(p0, float)
    length = float(np.linalg.norm(axis))
    z = axis / length
    # a rotation taking z to the axis: yaw about z, then pitch about y
    pitch = float(np.arccos(np.clip(z[2], -1.0, 1.0)))
    yaw = float(np.arctan2(z[1], z[0]))
    return _shape(f'<cylinder radius="{radius:g}" length="{length:.9g}"/>', 0.5 * (np.asarray(p0) + p1),
                  (0.0, pitch, yaw), rgba)


def _arm_link_shapes(i: int) -> str:
    """Cylinders of link i (1..6): along DH row i's d (its joint axis), then along its a."""
    row = gen3lite.DH[i - 1]
    radius = ARM_RADII[i - 1]
    rgba = "0.75 0.75 0.78 1"
    d = row.d if i < 6 else row.d - gen3lite.FLANGE_TO_TOOL  # link 6 ends at the flange; the gripper follows
    shapes = []
    if abs(d) > 0.015:
        shapes.append(_cylinder_between(np.zeros(3), np.array([0.0, 0.0, d]), radius, rgba))
    elif i > 1:
        shapes.append(_shape(f'<cylinder radius="{radius:g}" length="{2 * radius:g}"/>', (0, 0, 0), (0, 0, 0),
                             rgba))
    if row.a > 0.0:
        end = np.array([row.a * np.cos(row.offset), row.a * np.sin(row.offset), row.d])
        shapes.append(_cylinder_between(np.array([0.0, 0.0, row.d]), end, radius, rgba))
    return "".join(shapes)


def robot_urdf(name: str, footprint: tuple[float, float], yaw: float, mount: tuple[float, float, float]) -> str:
    """URDF of one robot: world anchor -> base_x -> base_y -> base (box) -> arm_base -> link_1..6 -> tool, palm,
    fingers. ``footprint`` (length, width) [m]; ``yaw`` the base's constant world yaw [rad]; ``mount`` (3,) [m]
    the arm base in the base frame (``RobotsConfig.arm_mount``; its z is the chassis top)."""
    length, width = footprint
    h = mount[2] - CHASSIS_BOTTOM
    parts = [f'<?xml version="1.0"?><robot name="{name}">']
    parts.append(f'<link name="anchor">{_inertial(0.0)}</link>')
    parts.append(f'<link name="carriage">{_inertial(1.0)}</link>')
    parts.append(f'<link name="base">{_inertial(20.0, 0.5)}'
                 + _shape(f'<box size="{length:g} {width:g} {h:g}"/>', (0, 0, CHASSIS_BOTTOM + h / 2), (0, 0, 0),
                          "0.95 0.75 0.1 1")
                 + '</link>')
    parts.append('<joint name="base_x" type="prismatic"><parent link="anchor"/><child link="carriage"/>'
                 '<origin xyz="0 0 0"/><axis xyz="1 0 0"/>'
                 '<limit lower="-100" upper="100" effort="1e4" velocity="10"/></joint>')
    parts.append('<joint name="base_y" type="prismatic"><parent link="carriage"/><child link="base"/>'
                 f'{_origin((0, 0, 0), (0, 0, yaw))}<axis xyz="0 1 0"/>'
                 '<limit lower="-100" upper="100" effort="1e4" velocity="10"/></joint>')
    # the base_y axis is given in the child (base) frame: turn it back to world y
    parts[-1] = parts[-1].replace('<axis xyz="0 1 0"/>',
                                  f'<axis xyz="{np.sin(yaw):.9g} {np.cos(yaw):.9g} 0"/>')
    parts.append(f'<link name="arm_base">{_inertial(0.5)}'
                 + _shape('<cylinder radius="0.05" length="0.02"/>', (0, 0, 0.01), (0, 0, 0), "0.2 0.2 0.2 1")
                 + '</link>')
    parts.append('<joint name="arm_mount" type="fixed"><parent link="base"/><child link="arm_base"/>'
                 f'{_origin(tuple(mount))}</joint>')
    parent = "arm_base"
    origin = np.eye(4)
    for i in range(1, 7):
        lo, hi = -gen3lite.JOINT_LIMITS[i - 1], gen3lite.JOINT_LIMITS[i - 1]
        parts.append(f'<link name="link_{i}">{_inertial(0.4)}{_arm_link_shapes(i)}</link>')
        parts.append(f'<joint name="joint_{i}" type="revolute"><parent link="{parent}"/><child link="link_{i}"/>'
                     f'{_origin(origin[:3, 3], _rpy(origin[:3, :3]))}<axis xyz="0 0 1"/>'
                     f'<limit lower="{lo:.9g}" upper="{hi:.9g}" effort="40" velocity="{gen3lite.JOINT_SPEED:g}"/>'
                     '</joint>')
        parent = f"link_{i}"
        origin = gen3lite.fixed_part(gen3lite.DH[i - 1])
    # tool frame = DH frame 6; palm and fingers are given in it
    parts.append(f'<link name="tool">{_inertial(0.01, 1e-5)}</link>')
    parts.append(f'<joint name="tool_frame" type="fixed"><parent link="link_6"/><child link="tool"/>'
                 f'{_origin(origin[:3, 3], _rpy(origin[:3, :3]))}</joint>')
    palm_z = -gen3lite.FLANGE_TO_TOOL + PALM[2] / 2
    parts.append(f'<link name="palm">{_inertial(0.2)}'
                 + _shape('<box size="{:g} {:g} {:g}"/>'.format(*PALM), (0, 0, palm_z), (0, 0, 0), "0.15 0.15 0.15 1")
                 + '</link>')
    parts.append('<joint name="palm_mount" type="fixed"><parent link="tool"/><child link="palm"/>'
                 '<origin xyz="0 0 0"/></joint>')
    finger_z = FINGER_TIP - FINGER[2] / 2
    for side, sign in (("left", 1.0), ("right", -1.0)):
        parts.append(f'<link name="finger_{side}">{_inertial(0.05, 1e-5)}'
                     + _shape('<box size="{:g} {:g} {:g}"/>'.format(*FINGER), (0, sign * FINGER[1] / 2, finger_z),
                              (0, 0, 0), "0.3 0.3 0.3 1")
                     + '</link>')
        parts.append(f'<joint name="finger_{side}_joint" type="prismatic"><parent link="tool"/>'
                     f'<child link="finger_{side}"/><origin xyz="0 0 0"/><axis xyz="0 {sign:g} 0"/>'
                     f'<limit lower="0" upper="{FINGER_TRAVEL:g}" effort="20" velocity="0.1"/></joint>')
    parts.append("</robot>")
    return "\n".join(parts)  # one element a line: PyBullet's URDF reader fails on very long lines


def arm_urdf(name: str = "gen3lite") -> str:
    """URDF of the arm alone, fixed at its base frame (DH frame 0): the inverse-kinematics model."""
    parts = [f'<?xml version="1.0"?><robot name="{name}"><link name="arm_base">{_inertial(0.0)}</link>']
    parent = "arm_base"
    origin = np.eye(4)
    for i in range(1, 7):
        lim = gen3lite.JOINT_LIMITS[i - 1]
        parts.append(f'<link name="link_{i}">{_inertial(0.4)}</link>')
        parts.append(f'<joint name="joint_{i}" type="revolute"><parent link="{parent}"/><child link="link_{i}"/>'
                     f'{_origin(origin[:3, 3], _rpy(origin[:3, :3]))}<axis xyz="0 0 1"/>'
                     f'<limit lower="{-lim:.9g}" upper="{lim:.9g}" effort="40" velocity="1.6"/></joint>')
        parent = f"link_{i}"
        origin = gen3lite.fixed_part(gen3lite.DH[i - 1])
    parts.append(f'<link name="tool">{_inertial(0.01, 1e-5)}</link>')
    parts.append(f'<joint name="tool_frame" type="fixed"><parent link="link_6"/><child link="tool"/>'
                 f'{_origin(origin[:3, 3], _rpy(origin[:3, :3]))}</joint></robot>')
    return "\n".join(parts)


def joint_indices(client, body: int) -> dict[str, int]:
    """Joint (= child link) index of every named joint and link of ``body``."""
    out = {}
    for k in range(client.getNumJoints(body)):
        info = client.getJointInfo(body, k)
        out[info[1].decode()] = k
        out[info[12].decode()] = k
    return out
