"""The Zenoh bus between the runtime, the drivers and the twin.

- :mod:`runtime.bus.deploy`: deployment configs (``configs/deploy/*.yaml``): endpoints, fleet, safety, drivers.
- :mod:`runtime.bus.session`: a Zenoh session from a deployment config (loopback peer mesh or lab client mode).
- :mod:`runtime.bus.keys`: every key expression, in one place.
- :mod:`runtime.bus.messages`: ROS 2 message types in CDR (the ``rosbags`` typestore) and the custom ones.
- :mod:`runtime.bus.stamps`: sequence numbers and stamps.
- :mod:`runtime.bus.pubsub`: typed publishers (priority, congestion control) and subscribers that reject and count
  bad payloads instead of raising.
- :mod:`runtime.bus.liveliness`: liveliness tokens and watches.

Nothing here imports drivers/ or sim_twin/.
"""
