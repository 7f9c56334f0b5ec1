"""The PyBullet twin: a world built from the configs, a Gen3-lite model, replay validation of planned pairs
(see docs/twin.md). Imports runtime only; never torch."""
