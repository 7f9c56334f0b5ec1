"""The physical bounds the procedural family is tuned to: the robot team, the arm and what two arms carry.

Every range a procedural dataset config may set is checked against these (:mod:`cograsp.runtime.procedural.family`), and
the scene and object draws use them to keep what they draw inside what the robots can do.
"""

from __future__ import annotations

from cograsp.runtime.config.objects import HANDLE_LENGTH

#: [m] the largest distance of an object's outline from its frame (the centroid): tables stand and goal rooms are
#: kept at least this far (plus ``OBJECT_CLEARANCE``) from every wall and map edge, so that every object of the
#: family fits on every table and in every goal room at every yaw. The shipped bar reaches 0.80 m.
OBJECT_MAX_RADIUS = 0.85
#: [m] kept between an object's circle of ``OBJECT_MAX_RADIUS`` and the walls at the start and the goal
OBJECT_CLEARANCE = 0.05
#: [m] an object is at least this long (its largest extent): shorter ones need no second robot (the lab bar: 0.63)
OBJECT_MIN_EXTENT = 0.6
#: [m] an object's least width (the narrowest slot it passes through at some yaw) is at least this much narrower
#: than the family's narrowest passage: the carried object has to go through it
PASSAGE_SLACK = 0.15
#: [kg/m^3] the panels' density: foam board, as the twin weighs objects (``cograsp.sim_twin.world.OBJECT_DENSITY``)
PANEL_DENSITY = 30.0
#: [kg] the Gen3-lite's payload, one arm
ARM_PAYLOAD = 0.5
#: the share of both arms' payload an object may weigh: the rest is for the handles and the transport's accelerations
PAYLOAD_SHARE = 0.9
#: [kg] the heaviest object of the family
OBJECT_MAX_MASS = 2 * ARM_PAYLOAD * PAYLOAD_SHARE
#: [m] grasp heights every radius of the reach band [0.35, 0.70] m reaches, from both bearings tested, with the
#: handle's approach (the numpy IK of ``cograsp.runtime.arm``, arm mount 0.13 m): 0.45-0.60; below 0.45 the nearest
# radius  fails, above 0.60 the farthest
GRASP_HEIGHT_RANGE = (0.45, 0.60)
#: [m] thickness of the panels: the gripper closes on the handles (``HANDLE_LENGTH`` long), which must stand out
#: of the panel above and below; the shipped objects are 3-4 cm
THICKNESS_RANGE = (0.02, 0.06)
#: [m] a carried object's handles end ``HANDLE_LENGTH / 2`` below its grasp height and must clear the tables by this
TABLE_HANDLE_CLEARANCE = 0.01
#: [m] the highest table: the handles of an object carried at the lowest grasp height clear it
#: (0.45 - 0.04 - 0.01 = 0.40, the shipped tables' height)
TABLE_MAX_HEIGHT = round(GRASP_HEIGHT_RANGE[0] - HANDLE_LENGTH / 2 - TABLE_HANDLE_CLEARANCE, 3)
#: [m] the lowest table: the arm's tool reaches no lower than ``MIN_TOOL_HEIGHT`` above the mounting plate
#: (0.13 + 0.07 m) and the object rests on its handles above the table
TABLE_MIN_HEIGHT = 0.25
#: [m] grasp points along the outline: the shipped objects space them 0.17 (lab bar) to 0.34 m (bar) apart
GRASP_SPACING_RANGE = (0.17, 0.34)
#: [m] a passage is at least this much wider than a base with its margin (0.577 m): the planner's base regions
#: need room on both sides of the footprint
PASSAGE_MIN_SLACK = 0.2
#: [m] of a wall: the shipped walls stand 2.0 m
WALL_HEIGHT = 2.0
#: [m] the narrowest and widest passage a config may ask for: the base with its margin and ``PASSAGE_MIN_SLACK``;
#: beyond 3 m the wall is no constraint
PASSAGE_WIDTH_LIMITS = (0.8, 3.0)
