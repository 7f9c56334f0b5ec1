"""The Zenoh bus between the runtime, the drivers and the twin.

- :mod:`cograsp.runtime.bus.deploy`: deployment configs (``configs/deploy/*.yaml``): endpoints, fleet, safety, drivers.
- :mod:`cograsp.runtime.bus.session`: a Zenoh session from a deployment config (loopback peer mesh or lab client mode).
- :mod:`cograsp.runtime.bus.keys`: every key expression, in one place.
- :mod:`cograsp.runtime.bus.messages`: ROS 2 message types in CDR (the ``rosbags`` typestore) and the custom ones.
- :mod:`cograsp.runtime.bus.stamps`: sequence numbers and stamps.
- :mod:`cograsp.runtime.bus.pubsub`: typed publishers (priority, congestion control) and subscribers that reject and
  count bad payloads instead of raising.
- :mod:`cograsp.runtime.bus.liveliness`: liveliness tokens and watches.

Nothing here imports drivers/ or sim_twin/.
"""
