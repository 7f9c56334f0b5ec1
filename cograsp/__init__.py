"""cograsp: cooperative grasping and collective object transport by mobile manipulators.

The package's parts live in the folders at the top of the repository and install under this name
(``setup.py`` maps them):

- :mod:`cograsp.runtime`: the onboard runtime (scenes, planner, ranker, timing, bus, mission); never torch;
- :mod:`cograsp.drivers`: the Dingo-O, Kinova Gen3-lite and motion-capture adapters on the bus;
- :mod:`cograsp.sim_twin`: the PyBullet twin that stands in for the hardware;
- :mod:`cograsp.learning`: label generation, the CE model's training and evaluation (torch);
- :mod:`cograsp.export`: trained checkpoints to ONNX (torch, onnx).
"""

__version__ = "0.1.0"
