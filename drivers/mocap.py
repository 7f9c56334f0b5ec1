"""Motion-capture adapter: ``motioncapture`` (Vicon, OptiTrack, Qualisys, VRPN, ..., or its offline ``mock``) ->
one ``cograsp_msgs/MocapBody`` per configured rigid body per frame.

A body missing from a frame, or reported with a non-finite pose, is published as an *invalid* sample with a NaN
pose, so that a consumer never mistakes a lost body for one standing still. The Python binding of motioncapture
1.1 exposes neither the system's frame number nor its latency: ``frame`` counts the frames this adapter received
and ``latency`` is the time from a frame's arrival to its publication.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

from cograsp.drivers.base import Driver, DriverError
from cograsp.runtime.bus import messages as m
from cograsp.runtime.bus.deploy import DeployConfig
from cograsp.runtime.bus.pubsub import SAMPLE, Publisher
from cograsp.runtime.bus.stamps import Stamper

log = logging.getLogger(__name__)


def connect_motioncapture(deploy: DeployConfig) -> Any:
    """A ``motioncapture`` source for the deploy config's ``mocap`` section."""
    try:
        import motioncapture
    except ImportError:
        raise DriverError("the motioncapture package is missing: pip install motioncapture "
                          "(or pip install -e .[lab])") from None
    cfg = deploy.mocap
    options = {"hostname": cfg.hostname, **cfg.options}
    try:
        return motioncapture.connect(cfg.system, options)
    except RuntimeError as exc:
        raise DriverError(f"cannot connect to the {cfg.system} motion-capture system at {cfg.hostname}: {exc}") from exc


class MocapDriver(Driver):
    """Publishes the configured rigid bodies of ``source`` (by default the deploy config's system) every frame.

    ``source`` has the motioncapture interface: ``waitForNextFrame()`` and ``rigidBodies`` (name -> body with
    ``position`` (3,) and ``rotation`` with ``w, x, y, z``).
    """

    def __init__(self, deploy: DeployConfig, source: Any = None):
        super().__init__(deploy, "mocap", takes_setpoints=False)
        self._owner_role = "mocap"  # the bases take poses only from the session holding this owner token
        self.cfg = deploy.mocap
        self.source = source
        self.frames = 0
        self.invalid = 0
        self._stamps: dict[str, Stamper] = {b: Stamper() for b in self.cfg.bodies}

    def _connect_hardware(self) -> None:
        if self.source is None:
            self.source = connect_motioncapture(self.deploy)

    def _disconnect_hardware(self) -> None:
        self.source = None  # the binding closes its connection when the object goes

    def stop_hardware(self) -> None:
        pass  # nothing to stop: a camera system only reports

    def _declare(self) -> None:
        self._body_pubs = {b: Publisher(self.session, self.keys.mocap_body(b), m.MOCAP_BODY, SAMPLE)
                           for b in self.cfg.bodies}
        self._pubs += list(self._body_pubs.values())
        self._spawn(self._capture_loop, "capture")

    def sample(self, body: str, reported: dict, t_arrival: float) -> Any:
        """The message for ``body`` in one frame (``reported``: the frame's rigid bodies)."""
        rb = reported.get(body)
        valid = False
        position = quat = (math.nan,) * 3
        if rb is not None:
            p = [float(v) * self.cfg.unit_scale for v in rb.position]
            r = rb.rotation
            q = (float(r.x), float(r.y), float(r.z), float(r.w))
            norm = math.sqrt(sum(c * c for c in q))
            valid = m.all_finite(*p, *q) and norm > 0.5
            if valid:
                position, quat = tuple(p), tuple(c / norm for c in q)
        st = self._stamps[body].next()
        latency = time.monotonic() - t_arrival
        if not valid:
            self.invalid += 1
        return m.mocap_body(st.seq, self.frames, st.ns, position, quat, latency, valid)

    def publish_frame(self, reported: dict, t_arrival: float) -> None:
        self.frames += 1
        for body, pub in self._body_pubs.items():
            pub.put(self.sample(body, reported, t_arrival))

    def _capture_loop(self) -> None:
        while not self._closing.is_set():
            try:
                self.source.waitForNextFrame()
                t = time.monotonic()
                self.publish_frame(dict(self.source.rigidBodies), t)
            except Exception as exc:
                self.state, self.detail = m.STATE_FAULT, f"capture failed: {exc!r}"
                log.exception("mocap: capture failed")
                self._closing.wait(0.1)
                continue
            self.state = m.STATE_ACTIVE
            self.detail = f"{self.frames} frames, {self.invalid} invalid samples"
