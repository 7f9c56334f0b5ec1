"""The procedural situation family: lab-like scenes and rigid objects drawn from a seed (``limits`` holds the
physical bounds they are tuned to, ``scenes`` and ``objects`` draw and check them, ``family`` is the dataset
config ``family: procedural``, ``export`` writes any situation as ordinary scene, object and task YAML)."""
