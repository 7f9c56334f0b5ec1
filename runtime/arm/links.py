"""The Gen3-lite's links as collision shapes: the twin's primitives (:mod:`cograsp.sim_twin.robot_urdf` builds its URDF
from the numbers here) and a set of spheres covering them, for fast clearance checks on many postures at once.

Shapes, per link i = 1..6 (DH rows of :mod:`cograsp.runtime.arm.gen3lite`): a cylinder of radius ``ARM_RADII[i - 1]``
along the joint axis for the row's d (link 6 ends at the flange, ``FLANGE_TO_TOOL`` before the tool point), then
one along its a. The gripper, in the tool frame (x down while grasping, y the closing axis, z the approach): a
palm box ``PALM`` behind the flange-to-tool span and two finger boxes ``FINGER`` reaching ``FINGER_TIP`` beyond
the tool point.

:func:`link_spheres` covers each cylinder with spheres of its radius at most ``SPHERE_SPACING`` of a radius apart
(the union then falls short of the cylinder's surface by at most 7 % of the radius between centres) and the
gripper boxes with a few spheres that hold their corners to within 2 mm.
"""

from __future__ import annotations

import math

import numpy as np

from cograsp.runtime.arm.gen3lite import DH, FLANGE_TO_TOOL

CHASSIS_BOTTOM = 0.03  # [m] ground clearance of the Dingo-O body (its top is the arm's mounting plate)
ARM_RADII = (0.045, 0.040, 0.035, 0.035, 0.030, 0.030)  # [m] of the link cylinders, joint 1..6
PALM = (0.05, 0.08, 0.075)  # [m] palm box (tool x: vertical when grasping, tool y: closing, tool z: approach)
FINGER = (0.03, 0.012, 0.065)  # [m] finger box, same axes
FINGER_TIP = 0.015  # [m] finger tips reach this far beyond the tool point along the approach
FINGER_TRAVEL = 0.05  # [m] each finger's stroke from the centre line
FINGER_CLOSED = 0.015  # [m] each finger's place from the centre line when closed on a handle
SPHERE_SPACING = 0.75  # of a radius between neighbouring sphere centres along a cylinder


def _segments() -> list[tuple[int, str, float, float]]:
    """(link i, 'd' or 'a', length [m], radius [m]) of every cylinder."""
    out = []
    for i, row in enumerate(DH, start=1):
        d = row.d if i < 6 else row.d - FLANGE_TO_TOOL
        out.append((i, "d", d, ARM_RADII[i - 1]))
        if row.a > 0.0:
            out.append((i, "a", row.a, ARM_RADII[i - 1]))
    return out


def _gripper_spheres() -> tuple[np.ndarray, np.ndarray]:
    """(k, 3) centres in the tool frame [m] and (k,) radii of the palm and the closed fingers."""
    palm_z0, palm_z1 = -FLANGE_TO_TOOL, -FLANGE_TO_TOOL + PALM[2]
    centres, radii = [], []
    for z in np.linspace(palm_z0 + 0.018, palm_z1 - 0.018, 3):
        for y in (-0.02, 0.02):
            centres.append((0.0, y, z))
            radii.append(0.033)
    finger_y = FINGER_CLOSED + FINGER[1] / 2
    for z in np.linspace(FINGER_TIP - FINGER[2] + 0.012, FINGER_TIP - 0.012, 3):
        for sign in (-1.0, 1.0):
            centres.append((0.0, sign * finger_y, z))
            radii.append(0.017)
    return np.array(centres), np.array(radii)


class SphereModel:
    """Every sphere as a fixed combination of the DH frames: centre = sum_f (W_o[k, f] o_f + W_x[k, f] x_f +
    W_y[k, f] y_f + W_z[k, f] z_f) over frames f = 0..6 (origins o and axes x, y, z in the arm base frame), so
    that the centres of n postures are four small matrix products."""

    def __init__(self) -> None:
        rows, radii = [], []
        for i, kind, length, r in _segments():
            if abs(length) <= 1e-9:
                continue
            k = max(2, int(math.ceil(abs(length) / (SPHERE_SPACING * r))) + 1)
            for f in np.linspace(0.0, 1.0, k):
                w = np.zeros((4, N_FRAMES))   # weights of o, x, y, z per frame
                if kind == "d":        # from frame i-1's origin up its z axis
                    w[0, i - 1] = 1.0
                    w[3, i - 1] = f * length
                else:                  # from there ("the knee", d up frame i-1's z) to frame i's origin
                    w[0, i - 1] = 1.0 - f
                    w[0, i] = f
                    w[3, i - 1] = (1.0 - f) * DH[i - 1].d
                rows.append(w)
                radii.append(r)
        for c, r in zip(*_gripper_spheres()):   # in the tool frame (frame 6)
            w = np.zeros((4, N_FRAMES))
            w[0, 6], w[1, 6], w[2, 6], w[3, 6] = 1.0, c[0], c[1], c[2]
            rows.append(w)
            radii.append(r)
        self.weights = np.array(rows)          # (k, 4, 7): o, x, y, z
        self.radii = np.array(radii)
        #: (k, 28) the weights in the order of ``link_spheres``' frame parts: x, y, z, o, each over frames 0..6
        self.flat_weights = np.ascontiguousarray(self.weights[:, [1, 2, 3, 0]].reshape(len(rows), 4 * N_FRAMES))

    @property
    def count(self) -> int:
        return len(self.radii)


N_FRAMES = 7
SPHERES = SphereModel()


def link_spheres(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((n, k, 3) sphere centres in the arm base frame [m], (k,) radii [m]) covering the links and the gripper of
    n postures given by their DH frames (n, 7, 4, 4) (``cograsp.runtime.arm.gen3lite.dh_frames_batch``)."""
    n = len(frames)
    # (n, 4 * 7, 3): x, y, z axes and origin (columns 0..3 of each frame) of frames 0..6, in that order
    parts = np.ascontiguousarray(frames[:, :, :3, :].transpose(0, 3, 1, 2)).reshape(n, 4 * N_FRAMES, 3)
    centres = SPHERES.flat_weights @ parts
    return centres, SPHERES.radii
