"""The twin as the hardware stand-in (``cograsp twin serve``): backends that speak exactly the bus keys of the real
drivers (see docs/twin.md, "Serve").

- :mod:`cograsp.sim_twin.backends.mocap_model`: simulated motion capture: noise and dropouts.
- :mod:`cograsp.sim_twin.backends.base`: a Dingo-O with its adapter (setpoint watchdog, pose loop on mocap, clamps) and
  its controller (command timeout, acceleration ramp).
- :mod:`cograsp.sim_twin.backends.arm`: a Gen3-lite with its adapter (twist and reach-pose setpoints, gripper, grasps).
- :mod:`cograsp.sim_twin.backends.server`: the real-time loop that steps the world and runs them all.

Imports runtime (including cograsp.runtime.bus), never drivers/.
"""
