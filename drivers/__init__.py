"""Adapters between the bus and the hardware: Dingo-O base, Kinova Gen3-lite arm, motion capture.

Each runs as its own process (``cograsp driver dingo|kinova|mocap --deploy FILE``). Imports point one way:
drivers -> runtime.bus.
"""
