"""A simulated Gen3-lite arm and gripper together with its adapter, on the keys of ``cograsp driver kinova``.

Setpoints (``cograsp_msgs/ArmSetpoint``, arm base frame) are taken as ``drivers/kinova.py`` takes them: a twist
(``mode 0``) is clamped to the end-effector limits and runs until the next setpoint or a stop (a Kortex twist
never expires); a pose (``mode 1``) starts a reach towards it, sent again only when the target moves by more than
``POSE_RESEND``; ``gripper`` 0 (open) .. 1 (closed), NaN leaves it. A stop (stale setpoints, runtime lost) is
``Base.Stop()``: the twist ends and a running reach is aborted; the arm holds where its target is.

The arm follows a tool target (position and orientation, arm base frame). A twist integrates it and every control
tick solves it by PyBullet IK (``cograsp.sim_twin.arm_ik``, warm-started from the last answer); at a joint limit or the
edge of the workspace the arm stops and the status says "target out of reach". A reach solves the goal once (the
answer nearest the current joints: warm start from the running reach's answer, then from the joints, then from
the seed postures; one IK solve per control tick, so that a cold start never stalls the real-time loop, and the
running reach goes on meanwhile) and moves there in joint space, timed so that the tool keeps to the linear and
angular speed limits and the joints to their speed limit; a goal the IK
cannot reach (misses by more than 5 mm or 3 degrees) is not started, and neither is one whose IK answer is on
another branch (a joint turned by more than ``POSTURE_JUMP`` for a target less than ``NEAR_TARGET`` away): the
joint-space move there would sweep the arm through whatever is near (the real arm's planner would not). The
joints are driven to each tick's answer, interpolated over the tick.

Grasps: the fingers close at ``FINGER_SPEED``; when they reach the width of a grasp element (the command is at
least ``GRASP_CLOSED``) and the tool point is within ``GRASP_TOLERANCE`` of a grasp element's centre, with the
tool's x axis within ``GRASP_TILT`` of vertical, the gripper holds that element: a hinge (two point constraints on
the tool's x axis) made at the pose where it closed. Closing anywhere else closes on nothing. A command below
``GRASP_CLOSED`` releases the hinge.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Generator
from functools import partial
from typing import Any

import numpy as np
import zenoh

from cograsp.runtime.arm import gen3lite
from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import ArmDriverConfig, DeployConfig
from cograsp.runtime.bus.keys import Keys
from cograsp.runtime.bus.limits import (
    clamp_arm_twist,
    clamp_gripper,
    pose_moved,
    validate_arm_setpoint,
)
from cograsp.runtime.clock import WALL, Clock
from cograsp.runtime.geometry.rotations import quaternion_matrix, quaternion_to_euler_deg
from cograsp.sim_twin.arm_ik import ArmIk
from cograsp.sim_twin.backends.device import TwinDevice
from cograsp.sim_twin.robot_urdf import FINGER_TRAVEL
from cograsp.sim_twin.world import ARM_TORQUE, GRASP_ELEMENT_RADIUS, GRASP_MAX_FORCE, HINGE_HALF_LENGTH, RobotHandles

log = logging.getLogger(__name__)

NEAR_TARGET = 0.05            # [m] a reach shorter than this ...
POSTURE_JUMP = math.radians(45.0)  # ... that turns a joint by more than this is refused
POSE_RESEND = 1e-3            # [m] and [rad], as drivers/kinova.py
SHORT_REACH = 0.05            # [s] reaches this short (a pose stream's steps) are logged at debug level
GRASP_CLOSED = 0.5            # gripper command at and above which the fingers close on a handle
GRASP_TOLERANCE = 0.02        # [m] tool point to grasp-element centre when the fingers close
GRASP_TILT = math.radians(20.0)  # tool x axis from straight down
FINGER_SPEED = 0.1            # [m/s] per finger (a full close in 0.5 s)
FINGER_FORCE = 20.0           # [N]


def rotation_about(axis_angle: np.ndarray) -> np.ndarray:
    """(3, 3) rotation by the rotation vector ``axis_angle`` (3,) [rad] (Rodrigues)."""
    theta = float(np.linalg.norm(axis_angle))
    if theta < 1e-12:
        return np.eye(3)
    k = np.asarray(axis_angle) / theta
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(theta) * K + (1.0 - math.cos(theta)) * K @ K


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The rotation vector (3,) [rad] of ``R`` (angle in [0, pi])."""
    c = (np.trace(R) - 1.0) / 2.0
    theta = math.acos(min(1.0, max(-1.0, c)))
    if theta < 1e-9:
        return np.zeros(3)
    if theta > math.pi - 1e-6:  # axis from the symmetric part
        axis = np.sqrt(np.maximum(np.diag(R) + 1.0, 0.0) / 2.0)
        i = int(np.argmax(axis))
        axis = (R[:, i] + np.eye(3)[:, i]) / (2.0 * axis[i])
        return theta * axis / np.linalg.norm(axis)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2.0 * math.sin(theta))
    return theta * v


class TwinArm(TwinDevice):
    """Robot ``robot``'s arm in the twin, starting at joint angles ``q_home`` (6,) [rad]."""

    def __init__(self, session: zenoh.Session, keys: Keys, deploy: DeployConfig, robot: str,
                 handles: RobotHandles, world, q_home: np.ndarray, ik: ArmIk, clock: Clock = WALL):
        s = deploy.safety
        self.robot = robot
        self.cfg = deploy.robot(robot).arm
        self.handles = handles
        self.world = world
        self.ik = ik
        T = gen3lite.tool_pose(q_home)
        self.p_target, self.R_target = T[:3, 3].copy(), T[:3, :3].copy()  # arm base frame
        self.q_from = np.array(q_home, dtype=float)
        self.q_to = self.q_from.copy()
        self.twist = None          # clamped ArmTwist while a twist runs
        self.goal = None           # (position (3,), R (3, 3)) while a reach runs
        self.gripper = 0.0         # commanded position 0..1 (starts open)
        self.grasped: int | None = None   # index of the grasp element held
        self.constraints: list[int] = []
        self.reach_misses = 0
        self._last_pose: tuple[float, ...] | None = None
        self._close_decided = False
        self._plan: tuple | None = None   # (goal, q_start, q_goal, duration [s], elapsed [s]) of the running reach
        self._search: Generator[None, None, tuple | None] | None = None  # the reach being solved (_reach_search)
        self._missed_goal = None           # a goal the IK missed or refused: not solved again every tick
        super().__init__(session, keys, f"{robot}/arm", keys.arm_status(robot), s.setpoint_timeout,
                         s.watchdog_period, clock)
        self._subscribe(session, keys.arm_setpoint(robot), m.ARM_SETPOINT, self._on_setpoint,
                        partial(validate_arm_setpoint, cfg=self.cfg), owner=self.runtime_owner)

    @classmethod
    def detached(cls, cfg: ArmDriverConfig, ik: ArmIk, q_home: np.ndarray, name: str = "robot1/arm") -> TwinArm:
        """An arm at ``q_home`` (6,) [rad] with no bus and no world: only its control ticks run, and its fingers
        move nothing (the reach search's benchmark and tests)."""
        arm = object.__new__(cls)
        arm.ik, arm.name, arm.note, arm.reach_misses, arm.grasped = ik, name, "", 0, None
        arm.cfg = cfg
        arm.q_to = np.array(q_home, dtype=float)
        arm.q_from = arm.q_to.copy()
        T = gen3lite.tool_pose(arm.q_to)
        arm.p_target, arm.R_target = T[:3, 3].copy(), T[:3, :3].copy()
        arm.twist = arm.goal = None
        arm.gripper = 0.0
        arm._plan = arm._search = arm._missed_goal = None
        arm._gripper = lambda command: None
        arm.lock = threading.RLock()
        return arm

    # -- the adapter (Zenoh's thread) -----------------------------------------------------------------------------
    def _on_setpoint(self, msg: Any, _key: str, t_rx: float) -> None:
        with self.lock:
            if not self.watchdog.accept(msg, t_rx):
                return
            if msg.mode == m.MODE_TWIST:
                t = msg.twist
                sent = clamp_arm_twist((t.linear.x, t.linear.y, t.linear.z), (t.angular.x, t.angular.y,
                                                                               t.angular.z), self.cfg)
                self.twist, self.goal = sent, None
                self._record_sent(sent.linear + sent.angular, sent.clamped)
            else:
                p = msg.pose
                pos = (p.position.x, p.position.y, p.position.z)
                quat = (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)
                target = pos + quaternion_to_euler_deg(quat)
                if pose_moved(target, self._last_pose, POSE_RESEND):
                    self.goal, self.twist = (np.array(pos), quaternion_matrix(quat)), None
                    self._last_pose = target
                    self._record_sent(target, False)
            if not math.isnan(msg.gripper):
                self.gripper = clamp_gripper(msg.gripper)

    def _stop_device(self) -> None:
        # Base.Stop(): the twist ends, a running reach is aborted
        self.twist = self.goal = None
        self._last_pose = None
        self._record_sent((0.0,) * 6, False)

    # -- the arm (sim thread) -------------------------------------------------------------------------------------
    def control(self, dt: float) -> None:
        """One control tick of ``dt`` [s]: move the tool target, solve it, command the fingers, grasp or release."""
        with self.lock:
            twist, goal, gripper = self.twist, self.goal, self.gripper
        self.q_from = self.q_to
        if twist is not None:
            self._plan = self._search = None
            p_new = self.p_target + np.asarray(twist.linear) * dt
            R_new = rotation_about(np.asarray(twist.angular) * dt) @ self.R_target
            res = self.ik.solve(p_new, R_new, self.q_to)
            if res.ok:
                self.p_target, self.R_target, self.q_to = p_new, R_new, res.q
                self._reached()
            else:  # at a joint limit or the edge of the workspace the arm stops, as the real one does
                self._missed(res.position_error)
        elif goal is not None:
            if self._search is None and (self._plan is None or self._plan[0] is not goal) \
                    and goal is not self._missed_goal:
                self._search = self._reach_search(goal)
            if self._search is not None:
                try:
                    next(self._search)
                except StopIteration as done:  # solved: a reach to the goal searched, or None (missed, refused)
                    self._search = None
                    self._plan = done.value
            if self._plan is not None:
                planned, q_start, q_goal, T, t = self._plan
                t = min(T, t + dt)
                self._plan = (planned, q_start, q_goal, T, t)
                self.q_to = q_start + (t / T) * (q_goal - q_start)
                Tt = gen3lite.tool_pose(self.q_to)
                self.p_target, self.R_target = Tt[:3, 3].copy(), Tt[:3, :3].copy()
        else:
            self._plan = self._search = None
        self._gripper(gripper)

    def _reach_search(self, goal) -> Generator[None, None, tuple | None]:
        """A reach to ``goal`` (position, R) in joint space, at most one IK solve per step (a generator: its value
        is the reach, or None): the IK answer nearest the current joints (warm from the running
        reach's answer, which a pose stream's next goal is next to, then from the joints, then from the seed
        postures), timed so that the tool keeps to the linear and angular speed limits and the joints to their
        speed. The five seeds took 40-80 ms in one tick of the loop, which then published no mocap frames."""
        p_goal, R_goal = goal
        # what the posture change is counted from: a goal the running reach's answer leads to continues that reach
        # (mid-swing, the joints may still be far from it), any other starts from the joints
        q_from = self.q_to if self._plan is None else self._plan[2]
        res = self.ik.solve(p_goal, R_goal, q_from)
        if not res.ok and self._plan is not None:
            yield
            q_from = self.q_to
            res = self.ik.solve(p_goal, R_goal, q_from)
        if not res.ok:
            answers = [res]
            cold = self.ik.iter_cold_answers(p_goal, R_goal)
            while True:
                yield
                answer = next(cold, None)
                if answer is None:
                    break
                answers.append(answer)
            reached = [a for a in answers if a.ok]
            if not reached:
                self._missed(min(a.position_error for a in answers))
                self._missed_goal = goal
                return None
            q_from = self.q_to
            res = min(reached, key=lambda a: float(np.max(np.abs(a.q - q_from))))
        step = float(np.linalg.norm(p_goal - self.p_target))
        swing = float(np.max(np.abs(res.q - q_from)))
        if step < NEAR_TARGET and swing > POSTURE_JUMP:
            # another IK branch for a nearby target: going there in joint space would sweep the arm through
            # whatever is around it (the Kortex planner would not); the arm holds and the status says so (the log
            # once per run of misses: a pose stream's every setpoint would be refused)
            log.log(logging.DEBUG if self.reach_misses else logging.WARNING,
                    "%s: reach of %.1f cm refused: a %.0f deg posture change", self.name, 100 * step,
                    math.degrees(swing))
            self.reach_misses += 1
            self.note = f"reach refused: a {math.degrees(swing):.0f} deg posture change for {100 * step:.1f} cm"
            self._missed_goal = goal
            return None
        self._reached()
        self._missed_goal = None
        angle = float(np.linalg.norm(rotation_vector(R_goal @ self.R_target.T)))
        T = max(step / self.cfg.max_linear_speed,
                angle / self.cfg.max_angular_speed, float(np.max(np.abs(res.q - self.q_to))) / gen3lite.JOINT_SPEED,
                1e-6)
        # a pose stream (lift, transport) moves the goal a little every setpoint: those reaches are not news
        log.log(logging.INFO if T > SHORT_REACH else logging.DEBUG, "%s: reach of %.2f s to (%.3f, %.3f, %.3f)",
                self.name, T, *p_goal)
        return goal, self.q_to.copy(), res.q, T, 0.0

    def _reached(self) -> None:
        if self.reach_misses:
            self.note = self._grasp_note()
        self.reach_misses = 0

    def _missed(self, error: float) -> None:
        self.reach_misses += 1
        self.note = f"target out of reach (IK misses by {1000 * error:.0f} mm)"

    def drive(self, fraction: float) -> None:
        """Joint targets for the physics step at ``fraction`` (0..1] of the current control tick."""
        h, pb = self.handles, self.world.pb
        q = self.q_from + fraction * (self.q_to - self.q_from)
        pb.setJointMotorControlArray(h.body, list(h.arm), pb.POSITION_CONTROL, targetPositions=list(q),
                                     forces=[ARM_TORQUE] * len(h.arm), physicsClientId=self.world.client_id)

    def _gripper(self, command: float) -> None:
        p, h = self.world.p, self.handles
        closing = command >= GRASP_CLOSED
        if not closing:
            self._close_decided = False
            if self.grasped is not None:
                for c in self.constraints:
                    p.removeConstraint(c)
                self.constraints.clear()
                self.grasped = None
                self.note = ""
        width = FINGER_TRAVEL * (1.0 - command)
        if self.grasped is not None:
            width = max(width, GRASP_ELEMENT_RADIUS)  # the handle is between the fingers
        for j in h.fingers:
            p.setJointMotorControl2(h.body, j, self.world.pb.POSITION_CONTROL, targetPosition=width,
                                    force=FINGER_FORCE, maxVelocity=FINGER_SPEED)
        if closing and self.grasped is None and not self._close_decided:
            finger = p.getJointState(h.body, h.fingers[0])[0]
            if finger <= GRASP_ELEMENT_RADIUS + 0.003:
                self._close_decided = True
                self._try_grasp()

    def _try_grasp(self) -> None:
        p, h, w = self.world.p, self.handles, self.world
        tool = p.getLinkState(h.body, h.tool)
        p_tool, q_tool = np.array(tool[4]), tool[5]
        R_tool = quaternion_matrix(q_tool)
        tilt = math.acos(min(1.0, max(-1.0, -R_tool[2, 0])))  # tool x against world -z
        best, best_d = None, math.inf
        for k, link in enumerate(w.grasp_links):
            d = float(np.linalg.norm(np.array(p.getLinkState(w.object, link)[4]) - p_tool))
            if d < best_d:
                best, best_d = k, d
        if best is None or best_d > GRASP_TOLERANCE or tilt > GRASP_TILT:
            self.note = (f"gripper closed on nothing (nearest grasp element {best} at {100 * best_d:.1f} cm, "
                         f"tool {math.degrees(tilt):.0f} deg from vertical)")
            return
        link = w.grasp_links[best]
        elem = p.getLinkState(w.object, link)
        inv_pos, inv_orn = p.invertTransform(elem[4], elem[5])
        for sgn in (-1.0, 1.0):
            pivot_tool = [sgn * HINGE_HALF_LENGTH, 0.0, 0.0]
            pivot_world, _ = p.multiplyTransforms(tool[4], tool[5], pivot_tool, [0, 0, 0, 1])
            pivot_elem, _ = p.multiplyTransforms(inv_pos, inv_orn, pivot_world, [0, 0, 0, 1])
            c = p.createConstraint(h.body, h.tool, w.object, link, w.pb.JOINT_POINT2POINT, [0, 0, 0], pivot_tool,
                                   list(pivot_elem))
            p.changeConstraint(c, maxForce=GRASP_MAX_FORCE)
            self.constraints.append(c)
        self.grasped = best
        self.note = self._grasp_note()

    def grasp_state(self) -> m.GraspState:
        """The gripper's feedback as the Kinova adapter reports it: open below ``GRASP_CLOSED``; closing until the
        fingers have reached a handle's width; then holding (a handle between them) or empty."""
        if self.gripper < GRASP_CLOSED:
            return m.GraspState.OPEN
        if self.grasped is not None:
            return m.GraspState.HOLDING
        return m.GraspState.EMPTY if self._close_decided else m.GraspState.CLOSING

    def _grasp_note(self) -> str:
        return f"holding object.grasp_{self.grasped}" if self.grasped is not None else ""

    def tool_world(self) -> tuple[np.ndarray, np.ndarray]:
        """The tool frame's world position (3,) [m] and (x, y, z, w) orientation, as simulated."""
        s = self.world.p.getLinkState(self.handles.body, self.handles.tool)
        return np.array(s[4]), np.array(s[5])
