"""Message types on the bus: ROS 2 types in CDR through the ``rosbags`` typestore (no ROS install needed).

Standard types travel unchanged, so ROS 2 tools read them through zenoh-bridge-ros2dds:
``geometry_msgs/msg/TwistStamped`` (Dingo-O ``cmd_vel``), ``std_msgs/msg/Bool`` (e-stops). The custom types below
(package ``cograsp_msgs``) carry a sequence number next to the header stamp; their ``.msg`` text is
:data:`CUSTOM_MSGS`, enough to build the package for ROS 2 tools. Every payload is CDR with its 4-byte
encapsulation header; publishers also name the type in the Zenoh encoding (``application/cdr;<type>``).
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Any, NamedTuple

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from cograsp.runtime.bus.stamps import join_ns, split_ns
from cograsp.runtime.errors import CograspError
from cograsp.runtime.geometry import rotations

BASE_SETPOINT = "cograsp_msgs/msg/BaseSetpoint"
ARM_SETPOINT = "cograsp_msgs/msg/ArmSetpoint"
MOCAP_BODY = "cograsp_msgs/msg/MocapBody"
DRIVER_STATUS = "cograsp_msgs/msg/DriverStatus"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
BOOL = "std_msgs/msg/Bool"
TWIN_CONTACT = "cograsp_msgs/msg/TwinContact"
STRING = "std_msgs/msg/String"
CLOCK = "rosgraph_msgs/msg/Clock"
CLOCK_ACK = "cograsp_msgs/msg/ClockAck"

CUSTOM_MSGS: dict[str, str] = {
    BASE_SETPOINT: """\
# Where one base should be now: target pose and feed-forward velocity, world frame.
std_msgs/Header header   # stamp: when the runtime computed it; frame_id: world
uint64 seq               # increases by 1 per setpoint of this stream
float64 x                # target position [m]
float64 y
float64 yaw              # target yaw [rad]
float64 vx               # feed-forward velocity [m/s], world frame
float64 vy
float64 wz               # feed-forward yaw rate [rad/s]
""",
    ARM_SETPOINT: """\
# End-effector setpoint and gripper for one arm, arm base frame.
uint8 MODE_TWIST=0
uint8 MODE_POSE=1
std_msgs/Header header
uint64 seq
uint8 mode
geometry_msgs/Twist twist   # MODE_TWIST: end-effector twist [m/s, rad/s]
geometry_msgs/Pose pose     # MODE_POSE: reach-pose target [m]
float64 gripper             # position 0 (open) .. 1 (closed); NaN leaves the gripper as it is
""",
    MOCAP_BODY: """\
# One rigid body in one motion-capture frame. An invalid sample has valid=false and a NaN pose.
geometry_msgs/PoseStamped pose   # world frame [m]; stamp: when the frame arrived
uint64 seq
uint64 frame                     # frame counter of the capture stream
float64 latency                  # [s] from the frame's arrival to its publication (plus the system's own if known)
bool valid                       # the body was tracked in this frame
""",
    DRIVER_STATUS: """\
# What a driver is doing and what it last sent to its hardware.
uint8 STATE_IDLE=0      # connected, no setpoint yet
uint8 STATE_ACTIVE=1    # following fresh setpoints
uint8 STATE_STOPPED=2   # stopped by the watchdog (stale setpoints or the runtime gone)
uint8 STATE_ESTOP=3     # emergency stop latched
uint8 STATE_FAULT=4     # hardware error
uint8 STOP_NONE=0               # not stopped (or never started)
uint8 STOP_SETPOINT_TIMEOUT=1   # the newest setpoint older than safety.setpoint_timeout
uint8 STOP_RUNTIME_LOST=2       # the runtime's liveliness token disappeared
uint8 STOP_ESTOP=3              # e-stop latched
uint8 STOP_ESTOP_RELEASED=4     # e-stop released, waiting for a fresh setpoint
uint8 STOP_SHUTDOWN=5           # the driver is shutting down
uint8 STOP_FAILED=6             # the stop command itself failed (state FAULT)
uint8 GRASP_UNKNOWN=0           # no gripper, or no feedback yet
uint8 GRASP_OPEN=1              # commanded open
uint8 GRASP_CLOSING=2           # commanded closed, fingers still moving
uint8 GRASP_HOLDING=3           # closed and stopped on something between the fingers
uint8 GRASP_EMPTY=4             # closed on nothing (the fingers closed fully)
std_msgs/Header header
uint64 seq
string driver           # e.g. robot1/base, robot1/arm, mocap
uint8 state
uint64 setpoint_seq     # last accepted setpoint
float64 setpoint_age    # [s] since it arrived; NaN before the first
uint64 accepted
uint64 rejected         # payloads not acted on, all kinds (the sum of rejects)
uint64[] rejects        # payloads not acted on by kind, indexed by cograsp.runtime.bus.messages.Reject
uint64 lost             # setpoint sequence numbers never seen
bool runtime_alive
uint8 stop_reason       # why the device last stopped (STOP_*); STOP_NONE while active
uint8 grasp             # gripper feedback (GRASP_*), arms only
float64[] sent          # the last command sent to the hardware, after clamping
bool clamped            # whether clamping changed it
string detail           # the same for a person to read: never to be matched by a program
""",
    TWIN_CONTACT: """\
# A contact the twin counts as a collision (twin only): published once, the first time a kind and pair of bodies
# touch (kinds: cograsp.sim_twin.contacts.KINDS).
std_msgs/Header header           # stamp: when the twin saw it; frame_id: world
uint64 seq
uint32 index                     # 1 for the first distinct contact since the twin went live, 2 for the next, ...
float64 sim_time                 # [s] of simulated time since the twin went live
string kind                      # e.g. arm_table, object_wall, robot_robot
string body_a                    # e.g. robot1.link_4, object
string body_b                    # e.g. table_1, object.grasp_3
geometry_msgs/Point position     # world [m]
float64 depth                    # penetration [m]
""",
    CLOCK_ACK: """\
# A clock follower to the twin, simulated time only (cograsp.runtime.bus.sim_clock): every thread of the follower that
# takes part in lockstep waits on the clock, none of them due before ``wake``.
builtin_interfaces/Time time     # the simulated time it has consumed
bool waking                      # whether one of them waits for a deadline (else: the twin may step on freely)
builtin_interfaces/Time wake     # the earliest such deadline
""",
}



class DriverState(IntEnum):
    """``DriverStatus.state``."""

    IDLE = 0     # connected, no setpoint yet
    ACTIVE = 1   # following fresh setpoints
    STOPPED = 2  # stopped by the watchdog
    ESTOP = 3    # emergency stop latched
    FAULT = 4    # hardware error


class StopReason(IntEnum):
    """``DriverStatus.stop_reason``: why the device last stopped."""

    NONE = 0
    SETPOINT_TIMEOUT = 1
    RUNTIME_LOST = 2
    ESTOP = 3
    ESTOP_RELEASED = 4
    SHUTDOWN = 5
    FAILED = 6


class GraspState(IntEnum):
    """``DriverStatus.grasp``: what the gripper's own feedback says (arms only)."""

    UNKNOWN = 0  # no gripper, or no feedback yet
    OPEN = 1     # commanded open
    CLOSING = 2  # commanded closed, the fingers still moving
    HOLDING = 3  # closed and stopped on something between the fingers
    EMPTY = 4    # closed on nothing: the fingers closed all the way


class Reject(IntEnum):
    """Why a payload was not acted on (``DriverStatus.rejects`` is indexed by these)."""

    MALFORMED = 0      # does not decode as the expected type, or an enumerated field out of range
    WRONG_TYPE = 1     # the encoding names another type, or no type where one is required
    NON_FINITE = 2     # a NaN or infinite number
    OUT_OF_BOUNDS = 3  # outside the workspace or beyond the robot's limits by more than clamping covers
    STAMP_OLD = 4      # its header stamp older than cograsp.runtime.bus.checks.STAMP_MAX_AGE
    STAMP_FUTURE = 5   # its header stamp ahead of the receiver's clock by more than STAMP_MAX_LEAD
    REPLAY = 6         # not newer than the last accepted one of its stream (duplicate, reordered, replayed)
    FOREIGN = 7        # not sent by the process that owns the key
    NO_RUNTIME = 8     # a setpoint while no runtime is alive
    ESTOP = 9          # a setpoint while the e-stop is latched
    HANDLER_ERROR = 10  # the handler raised (a bug; logged)


class Rejection(NamedTuple):
    """A payload refused: its kind and, for the log, what was wrong (naming the field)."""

    kind: Reject
    detail: str


def enum_name(enum: type[IntEnum], value: int) -> str:
    """The lower-case name of ``value`` in ``enum``, or ``<enum> <value>`` for a value it does not have."""
    try:
        return enum(value).name.lower()
    except ValueError:
        return f"{enum.__name__} {value}"


STATE_IDLE, STATE_ACTIVE, STATE_STOPPED, STATE_ESTOP, STATE_FAULT = DriverState
STATE_NAMES = tuple(s.name.lower() for s in DriverState)
MODE_TWIST, MODE_POSE = 0, 1

_store = get_typestore(Stores.ROS2_JAZZY)
for _name, _text in CUSTOM_MSGS.items():
    _store.register(get_types_from_msg(_text, _name))

# message classes, for building messages
Types = _store.types
Header = Types["std_msgs/msg/Header"]
Time = Types["builtin_interfaces/msg/Time"]
Vector3 = Types["geometry_msgs/msg/Vector3"]
Twist = Types["geometry_msgs/msg/Twist"]
Point = Types["geometry_msgs/msg/Point"]
Quaternion = Types["geometry_msgs/msg/Quaternion"]
Pose = Types["geometry_msgs/msg/Pose"]


class BadPayload(CograspError, ValueError):
    """A payload that is not a valid message of the expected type."""


def typestore():
    """The typestore holding the ROS 2 Jazzy types and ``cograsp_msgs``."""
    return _store


def encode(msg: Any, msgtype: str) -> bytes:
    """CDR bytes (little endian, with the 4-byte encapsulation header) of ``msg``."""
    return bytes(_store.serialize_cdr(msg, msgtype))


def decode(payload: bytes, msgtype: str) -> Any:
    """The message of type ``msgtype`` in ``payload``; :class:`BadPayload` if it is not exactly one.

    CDR carries no type name, so a payload of another type can parse by chance: re-encoding the message must give
    the payload's bytes exactly, up to zero alignment padding at the end (little-endian CDR, as ROS 2 sends it),
    which rejects most of those and every out-of-range value (a bool byte other than 0 or 1).
    """
    try:
        msg = _store.deserialize_cdr(payload, msgtype)
    except Exception as exc:  # rosbags raises SerdeError, struct.error, UnicodeDecodeError, ...
        raise BadPayload(f"not a {msgtype}: {exc}") from None
    canonical = bytes(_store.serialize_cdr(msg, msgtype))
    size = len(canonical)
    if not size <= len(payload) <= size + 3:
        raise BadPayload(f"not a {msgtype}: {len(payload)} bytes where the message it parses to has {size}")
    # the bytes must be the message's own encoding and zero padding: a bool byte of 'j', or junk after the end,
    # parses as a message but is not one (an e-stop must never be released by junk)
    if bytes(payload[:size]) != canonical or any(bytes(payload[size:])):
        raise BadPayload(f"not a {msgtype}: the bytes are not the message's own encoding (a value out of range,"
                         " or non-zero bytes after its end)")
    return msg


def header(ns: int, frame_id: str = "world") -> Any:
    sec, nanosec = split_ns(ns)
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def stamp_ns(hdr: Any) -> int:
    """The stamp of a ``std_msgs/Header`` [ns]."""
    return join_ns(hdr.stamp.sec, hdr.stamp.nanosec)


def twist(linear=(0.0, 0.0, 0.0), angular=(0.0, 0.0, 0.0)) -> Any:
    return Twist(linear=Vector3(*map(float, linear)), angular=Vector3(*map(float, angular)))


def pose(position=(0.0, 0.0, 0.0), quaternion_xyzw=(0.0, 0.0, 0.0, 1.0)) -> Any:
    return Pose(position=Point(*map(float, position)), orientation=Quaternion(*map(float, quaternion_xyzw)))


def quaternion_yaw(q: Any) -> float:
    """Yaw [rad] about world z of a ``geometry_msgs/Quaternion`` (x, y, z, w)."""
    return rotations.quaternion_yaw((q.x, q.y, q.z, q.w))


def base_setpoint(seq: int, ns: int, x: float, y: float, yaw: float, vx=0.0, vy=0.0, wz=0.0) -> Any:
    return Types[BASE_SETPOINT](header=header(ns), seq=seq, x=float(x), y=float(y), yaw=float(yaw),
                                vx=float(vx), vy=float(vy), wz=float(wz))


def arm_setpoint(seq: int, ns: int, mode: int = MODE_TWIST, linear=(0.0, 0.0, 0.0), angular=(0.0, 0.0, 0.0),
                 position=(0.0, 0.0, 0.0), quaternion_xyzw=(0.0, 0.0, 0.0, 1.0), gripper=math.nan) -> Any:
    return Types[ARM_SETPOINT](header=header(ns, "arm_base"), seq=seq, mode=int(mode),
                               twist=twist(linear, angular), pose=pose(position, quaternion_xyzw),
                               gripper=float(gripper))


def twist_stamped(ns: int, vx: float, vy: float, wz: float, frame_id: str = "base_link") -> Any:
    return Types[TWIST_STAMPED](header=header(ns, frame_id), twist=twist((vx, vy, 0.0), (0.0, 0.0, wz)))


def bool_msg(value: bool) -> Any:
    return Types[BOOL](data=bool(value))


def string_msg(value: str) -> Any:
    return Types[STRING](data=str(value))


def mocap_body(seq: int, frame: int, ns: int, position, quaternion_xyzw, latency: float, valid: bool) -> Any:
    if not valid:
        # never a stale pose: an untracked body has no pose at all
        position, quaternion_xyzw = (math.nan,) * 3, (math.nan,) * 4
    ps = Types[POSE_STAMPED](header=header(ns), pose=pose(position, quaternion_xyzw))
    return Types[MOCAP_BODY](pose=ps, seq=seq, frame=frame, latency=float(latency), valid=bool(valid))


def driver_status(seq: int, ns: int, driver: str, state: int, *, setpoint_seq=0, setpoint_age=math.nan,
                  accepted=0, rejects=None, lost=0, runtime_alive=False, stop_reason=StopReason.NONE,
                  grasp=GraspState.UNKNOWN, sent=(), clamped=False, detail="") -> Any:
    """A ``DriverStatus``; ``rejects`` maps :class:`Reject` kinds to counts (``rejected`` is their sum)."""
    import numpy as np

    counts = np.zeros(len(Reject), dtype=np.uint64)
    for kind, n in (rejects or {}).items():
        counts[int(kind)] = int(n)
    return Types[DRIVER_STATUS](
        header=header(ns, ""), seq=seq, driver=driver, state=int(state), setpoint_seq=int(setpoint_seq),
        setpoint_age=float(setpoint_age), accepted=int(accepted), rejected=int(counts.sum()), rejects=counts,
        lost=int(lost), runtime_alive=bool(runtime_alive), stop_reason=int(stop_reason), grasp=int(grasp),
        sent=np.asarray(sent, dtype=np.float64), clamped=bool(clamped), detail=str(detail),
    )


def status_rejects(msg: Any) -> dict[Reject, int]:
    """The nonzero reject counts of a ``DriverStatus`` by kind (kinds this build does not know are left out)."""
    known = len(Reject)
    return {Reject(k): int(n) for k, n in enumerate(msg.rejects[:known]) if n}


def twin_contact(seq: int, ns: int, index: int, sim_time: float, kind: str, body_a: str, body_b: str, position,
                 depth: float) -> Any:
    x, y, z = (float(v) for v in position)
    return Types[TWIN_CONTACT](header=header(ns), seq=seq, index=int(index), sim_time=float(sim_time), kind=kind,
                               body_a=body_a, body_b=body_b, position=Point(x=x, y=y, z=z), depth=float(depth))


def clock_msg(ns: int) -> Any:
    """``rosgraph_msgs/Clock`` at simulated time ``ns`` [ns]."""
    sec, nanosec = split_ns(ns)
    return Types[CLOCK](clock=Time(sec=sec, nanosec=nanosec))


def clock_ack(ns: int, wake_ns: int | None) -> Any:
    sec, nanosec = split_ns(ns)
    wsec, wnanosec = split_ns(0 if wake_ns is None else wake_ns)
    return Types[CLOCK_ACK](time=Time(sec=sec, nanosec=nanosec), waking=wake_ns is not None,
                            wake=Time(sec=wsec, nanosec=wnanosec))


def all_finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


_SAMPLES = {
    BASE_SETPOINT: lambda: base_setpoint(0, 0, 0.0, 0.0, 0.0),
    ARM_SETPOINT: lambda: arm_setpoint(0, 0),
    MOCAP_BODY: lambda: mocap_body(0, 0, 0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, True),
    DRIVER_STATUS: lambda: driver_status(0, 0, "", STATE_IDLE),
    TWIST_STAMPED: lambda: twist_stamped(0, 0.0, 0.0, 0.0),
    BOOL: lambda: bool_msg(False),
    TWIN_CONTACT: lambda: twin_contact(0, 0, 1, 0.0, "arm_table", "robot1.link_4", "table_1", (0.0, 0.0, 0.0), 0.0),
    STRING: lambda: string_msg(""),
    CLOCK: lambda: clock_msg(0),
    CLOCK_ACK: lambda: clock_ack(0, None),
}
_warm: set[str] = set()


def warm_up(msgtype: str) -> None:
    """Encode and decode one message of ``msgtype`` now: rosbags builds its (de)serialiser on first use, which
    costs ~5-50 ms, and that must not land on the first setpoint."""
    if msgtype in _warm or msgtype not in _SAMPLES:
        return
    decode(encode(_SAMPLES[msgtype](), msgtype), msgtype)
    _warm.add(msgtype)
