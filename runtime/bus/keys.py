"""Every key expression on the bus, in one place.

Under ``cograsp/<fleet>/``:

==========================================  =====================================  =================================
key                                         payload                                who publishes
==========================================  =====================================  =================================
``<robot>/base/setpoint``                   cograsp_msgs/BaseSetpoint (world)      runtime
``<robot>/arm/setpoint``                    cograsp_msgs/ArmSetpoint (arm base)    runtime
``<robot>/base/status``                     cograsp_msgs/DriverStatus              Dingo-O driver or twin
``<robot>/arm/status``                      cograsp_msgs/DriverStatus              Gen3-lite driver or twin
``mocap/body/<body>``                       cograsp_msgs/MocapBody                 mocap driver or twin
``mocap/status``                            cograsp_msgs/DriverStatus              mocap driver or twin
``estop``                                   std_msgs/Bool                          runtime, supervisor, a person
``mission/state``                           std_msgs/String (JSON)                 runtime: each state change
``mission/command``                         std_msgs/String                        a person: ``resume``, ``abort``
``twin/<robot>/base/cmd_vel``               geometry_msgs/TwistStamped (body)      twin only: its Dingo's cmd_vel
``twin/truth/<body>``                       cograsp_msgs/MocapBody                 twin only: true pose, no noise
``twin/contacts``                           cograsp_msgs/TwinContact               twin only: each new collision
``twin/fault``                              std_msgs/String                        tests: faults to inject (twin)
``clock``                                   rosgraph_msgs/Clock                    twin with ``--sim-time`` only
``clock/ack/<zid>``                         cograsp_msgs/ClockAck                  its clock followers
==========================================  =====================================  =================================

The ``twin/...`` keys exist only when the twin runs (``cograsp twin serve``): a runtime never needs them; tests,
benchmarks and evaluations read them. The twin never publishes on the ROS bridge keys below, so a twin started by
mistake on the lab network cannot drive a real base.

Liveliness tokens: ``cograsp/<fleet>/alive/runtime`` (the runtime), ``cograsp/<fleet>/alive/<robot>/base``,
``.../alive/<robot>/arm``, ``.../alive/mocap`` (drivers or twin). Owner tokens ``cograsp/<fleet>/owner/<role>/<zid>``
name the Zenoh session that owns a role's keys (``runtime``: the setpoints; ``mocap``: the mocap bodies), so that a
receiver can refuse a payload sent by any other session (:class:`cograsp.runtime.bus.liveliness.OwnerWatch`).
``cograsp/<fleet>/clock/follower/<zid>``: a session that follows the twin's simulated clock in lockstep
(``cograsp.runtime.bus.sim_clock``).

Outside the fleet prefix, the ROS 2 side through zenoh-bridge-ros2dds (bridge namespace left at ``/``):
``<namespace>/cmd_vel`` (geometry_msgs/TwistStamped) and ``<namespace>/platform/emergency_stop`` (std_msgs/Bool),
where ``<namespace>`` is the robot's ROS namespace without its leading ``/``.
"""

from __future__ import annotations

from dataclasses import dataclass

ROOT = "cograsp"


def _segment(name: str, what: str) -> str:
    if not name or any(c in name for c in "/*$?#") or name != name.strip():
        raise ValueError(f"{what} {name!r} is not one key segment (no '/', '*', '$', '?', '#' or spaces)")
    return name


@dataclass(frozen=True)
class Keys:
    """The keys of one fleet."""

    fleet: str

    def __post_init__(self):
        _segment(self.fleet, "fleet")

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.fleet}"

    # setpoints and status
    def base_setpoint(self, robot: str) -> str:
        return f"{self.prefix}/{_segment(robot, 'robot')}/base/setpoint"

    def arm_setpoint(self, robot: str) -> str:
        return f"{self.prefix}/{_segment(robot, 'robot')}/arm/setpoint"

    def base_status(self, robot: str) -> str:
        return f"{self.prefix}/{_segment(robot, 'robot')}/base/status"

    def arm_status(self, robot: str) -> str:
        return f"{self.prefix}/{_segment(robot, 'robot')}/arm/status"

    def mocap_body(self, body: str) -> str:
        return f"{self.prefix}/mocap/body/{_segment(body, 'body')}"

    @property
    def mocap_bodies(self) -> str:
        return f"{self.prefix}/mocap/body/*"

    @property
    def mocap_status(self) -> str:
        return f"{self.prefix}/mocap/status"

    @property
    def estop(self) -> str:
        return f"{self.prefix}/estop"

    @property
    def mission_state(self) -> str:
        return f"{self.prefix}/mission/state"

    @property
    def mission_command(self) -> str:
        return f"{self.prefix}/mission/command"

    # the twin's own keys (not on the real system)
    def twin_cmd_vel(self, robot: str) -> str:
        return f"{self.prefix}/twin/{_segment(robot, 'robot')}/base/cmd_vel"

    def twin_truth(self, body: str) -> str:
        return f"{self.prefix}/twin/truth/{_segment(body, 'body')}"

    @property
    def twin_contacts(self) -> str:
        """The first time each kind of contact and pair of bodies touches (``cograsp.sim_twin.contacts``)."""
        return f"{self.prefix}/twin/contacts"

    @property
    def twin_fault(self) -> str:
        return f"{self.prefix}/twin/fault"

    # the twin's simulated clock (``cograsp twin serve --sim-time``; cograsp.runtime.bus.sim_clock)
    @property
    def clock(self) -> str:
        return f"{self.prefix}/clock"

    def clock_ack(self, zid: str) -> str:
        return f"{self.prefix}/clock/ack/{_segment(zid, 'session id')}"

    @property
    def clock_acks(self) -> str:
        return f"{self.prefix}/clock/ack/*"

    def clock_follower(self, zid: str) -> str:
        return f"{self.prefix}/clock/follower/{_segment(zid, 'session id')}"

    @property
    def clock_followers(self) -> str:
        return f"{self.prefix}/clock/follower/*"

    # liveliness
    @property
    def alive_runtime(self) -> str:
        return f"{self.prefix}/alive/runtime"

    def alive_driver(self, driver: str) -> str:
        """Token of ``driver``: ``mocap`` or ``<robot>/base`` / ``<robot>/arm``."""
        parts = driver.split("/")
        for p in parts:
            _segment(p, "driver")
        return f"{self.prefix}/alive/{driver}"

    @property
    def alive_all(self) -> str:
        return f"{self.prefix}/alive/**"

    def owner(self, role: str, zid: str) -> str:
        """Owner token of the session ``zid`` (hex) for ``role`` (``runtime`` or ``mocap``)."""
        return f"{self.prefix}/owner/{_segment(role, 'role')}/{_segment(zid, 'session id')}"

    def owners(self, role: str) -> str:
        return f"{self.prefix}/owner/{_segment(role, 'role')}/*"


def ros_cmd_vel(namespace: str) -> str:
    """Key of a Dingo's ``cmd_vel`` through zenoh-bridge-ros2dds (``/dingo1`` or ``dingo1`` -> ``dingo1/cmd_vel``)."""
    return _ros_key(namespace, "cmd_vel")


def ros_emergency_stop(namespace: str) -> str:
    return _ros_key(namespace, "platform/emergency_stop")


def _ros_key(namespace: str, topic: str) -> str:
    ns = namespace.strip("/")
    if any(c in ns for c in "*$?# "):
        raise ValueError(f"ROS namespace {namespace!r} holds characters a key cannot")
    return f"{ns}/{topic}" if ns else topic
