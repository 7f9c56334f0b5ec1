"""Robot team config: identical omnidirectional bases with arms (Dingo-O + Kinova Gen3-lite by default)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from cograsp.runtime.config.reader import Fields, load_yaml
from cograsp.runtime.geometry.convex import ConvexPolygon


@dataclass(frozen=True)
class BaseConfig:
    """Mobile base.

    Attributes:
        footprint: (length along the base x axis, width) [m] of the rectangular footprint.
        yaw: constant world yaw of every base [rad] (omnidirectional bases keep it during transport).
        margin: clearance added around the footprint for every collision check [m].
        max_speed: translational speed limit [m/s].
        max_accel: translational acceleration limit [m/s^2].
    """

    footprint: tuple[float, float]
    yaw: float
    margin: float
    max_speed: float
    max_accel: float

    def footprint_polygon(self, center=(0.0, 0.0), inflate: float = 0.0) -> ConvexPolygon:
        """The footprint box at ``center`` (2,) [m], grown by ``inflate`` [m] on every side."""
        size = (self.footprint[0] + 2 * inflate, self.footprint[1] + 2 * inflate)
        return ConvexPolygon.box(center, size, self.yaw)

    def clearance_polygon(self, center=(0.0, 0.0)) -> ConvexPolygon:
        """The footprint grown by ``margin``: what must stay clear of obstacles."""
        return self.footprint_polygon(center, self.margin)


@dataclass(frozen=True)
class ArmConfig:
    """Arm reach around the base centre, in the horizontal plane at the grasp height.

    Attributes:
        reach: (min, max) horizontal distance [m] from base centre to end effector (paper: 0.35, 0.70).
        sample_radius: radius [m] of the circle of candidate base positions around a grasp point (App. A: 0.55).
        samples: candidate base positions per grasp point (App. A: 60).
    """

    reach: tuple[float, float]
    sample_radius: float
    samples: int


#: where the arm base sits on a Dingo-O: its top plate (0.13 m above the floor) at the base centre
DEFAULT_ARM_MOUNT = (0.0, 0.0, 0.13)
#: the Gen3-lite's joint 1 range (+-154.1 deg) and the margin kept inside it [rad]: 10 deg the IK keeps clear of
#: the limit, 10 deg for the approach's offset between the grasp's bearing and joint 1 (8 deg measured)
DEFAULT_JOINT1 = (2.6896, 0.3491)


@dataclass(frozen=True)
class RobotsConfig:
    """Attributes:
        name, count: the team.
        base, arm: see :class:`BaseConfig`, :class:`ArmConfig`.
        arm_mount: (x, y, z) [m] of the arm base frame in the base frame (x forward, y left, z up from the floor);
            the planner reasons in the plane from the base centre and never reads it (not part of a situation's
            content hash), the twin and the mission's arm targets do.
        joint1: (limit, margin) [rad] of the arm's joint 1, which turns the arm about its base: the bases keep
            their yaw, so while the object turns each grasp's bearing from its arm turns with it, and joint 1
            follows only within ``limit - margin`` (``cograsp.runtime.planning.formation.arm_posture_ranges``). Not part
            of a situation's content hash (a planner setting: ``PLANNER_VERSION`` covers it in labels).
    """

    name: str
    count: int
    base: BaseConfig
    arm: ArmConfig
    source: Path | None = None
    arm_mount: tuple[float, float, float] = DEFAULT_ARM_MOUNT
    joint1: tuple[float, float] = DEFAULT_JOINT1


#: the bounds :func:`parse_robots` enforces, each with its reason (units in the field docs above)
MAX_FOOTPRINT = 3.0      # [m] per side: a base longer than this is no mobile manipulator of this project
MAX_MARGIN = 0.5         # [m] a larger clearance closes every passage of a lab
MAX_BASE_SPEED = 3.0     # [m/s] the drivers clamp every command to it: above any omnidirectional base's top speed
MAX_BASE_ACCEL = 5.0     # [m/s^2]
MAX_REACH = 2.0          # [m] no arm of this project reaches farther
MAX_SAMPLES = 1000       # candidate base positions per grasp point (App. A: 60): the candidates and pairs grow with it
MAX_YAW = 6.2832         # [rad] a larger base yaw is a value in degrees
MAX_ROBOTS = 8           # the team: the pair and tuple searches grow with it


def parse_robots(data: dict, source: str | Path | None = None) -> RobotsConfig:
    """A robot team from its config mapping; every number is finite and inside the bounds above."""
    f = Fields(data, source)
    f.check_keys(["name", "count", "base", "arm"], ["arm_mount", "joint1"])
    b = f.mapping("base")
    b.check_keys(["footprint", "yaw", "margin", "max_speed", "max_accel"])
    base = BaseConfig(
        footprint=b.vector("footprint", 2, positive=True, unit="m", maximum=MAX_FOOTPRINT,
                           why="metres per side of one base"),  # type: ignore[arg-type]
        yaw=b.number("yaw", unit="rad", minimum=-MAX_YAW, maximum=MAX_YAW, why="radians, not degrees"),
        margin=b.number("margin", nonnegative=True, unit="m", maximum=MAX_MARGIN,
                        why="clearance on every side of the footprint"),
        max_speed=b.number("max_speed", positive=True, unit="m/s", maximum=MAX_BASE_SPEED,
                           why="every base command is clamped to it"),
        max_accel=b.number("max_accel", positive=True, unit="m/s^2", maximum=MAX_BASE_ACCEL,
                           why="every base command is clamped to it"),
    )
    a = f.mapping("arm")
    a.check_keys(["reach", "sample_radius", "samples"])
    reach = a.vector("reach", 2, positive=True, unit="m", maximum=MAX_REACH, why="horizontal reach of one arm")
    if reach[0] >= reach[1]:
        raise a.error(f"needs min < max, got [{reach[0]:g}, {reach[1]:g}]", "reach")
    radius = a.number("sample_radius", positive=True, unit="m")
    if not reach[0] <= radius <= reach[1]:
        raise a.error(f"{radius:g} m is outside the reach band [{reach[0]:g}, {reach[1]:g}] m", "sample_radius")
    arm = ArmConfig(reach=reach, sample_radius=radius,  # type: ignore[arg-type]
                    samples=a.integer("samples", minimum=1, maximum=MAX_SAMPLES,
                                      why="candidates per grasp point; the pairs grow with its square"))
    mount = f.vector("arm_mount", 3, DEFAULT_ARM_MOUNT, unit="m", minimum=-MAX_FOOTPRINT, maximum=MAX_FOOTPRINT,
                     why="on the base")
    if not mount[2] > 0:
        raise f.error(f"z (the mounting plate's height above the floor) must be > 0, got {mount[2]:g}", "arm_mount")
    joint1 = f.vector("joint1", 2, DEFAULT_JOINT1, unit="rad")
    if not (0.0 < joint1[0] <= 3.1416 and 0.0 <= joint1[1] < joint1[0]):
        raise f.error(f"needs 0 < limit <= pi and 0 <= margin < limit, got [{joint1[0]:g}, {joint1[1]:g}]",
                      "joint1")
    return RobotsConfig(
        arm_mount=tuple(float(v) for v in mount),  # type: ignore[arg-type]
        joint1=(float(joint1[0]), float(joint1[1])),
        name=f.string("name"),
        count=f.integer("count", minimum=2, maximum=MAX_ROBOTS, why="the pair and tuple searches grow with it"),
        base=base,
        arm=arm,
        source=Path(source) if source else None,
    )


def load_robots(path: str | Path) -> RobotsConfig:
    return parse_robots(load_yaml(path), path)
