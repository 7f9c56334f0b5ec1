# Two Clearpath Dingo-O omnidirectional bases, each with a Kinova Gen3-lite arm (paper Sec. IV-D).
name: dingo_gen3lite
count: 2
# footprint [m] (length along base x, width); yaw [rad] kept constant; margin [m] added on every side;
# limits from Clearpath's Dingo-O controller config: 1.3 m/s, 1.0 m/s^2 in x and y.
base: {footprint: [0.686, 0.517], yaw: 0.0, margin: 0.03, max_speed: 1.3, max_accel: 1.0}
# reach band [m] of the arm from the base centre at grasp height; App. A: 60 samples on a 0.55 m circle.
arm: {reach: [0.35, 0.70], sample_radius: 0.55, samples: 60}
# the arm base frame in the base frame [m] (x forward, y left, z up from the floor): on the top plate at the base
# centre, its zero along the base's x, so the reach band above is measured from joint 1's axis
arm_mount: [0.0, 0.0, 0.13]
# joint 1 of the arm (limit, margin) [rad]: Gen3-lite +-154.1 deg, kept 20 deg inside (the IK's 10 deg and 10 deg for
# the approach's offset from the grasp's bearing); the bases keep their yaw, so a carry may turn the object only as
# far as joint 1 follows each grasp's bearing
joint1: [2.6896, 0.3491]
