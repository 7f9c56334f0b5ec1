"""Time parameterisation: planner paths (smoothed, jerk-limited, re-checked) and point-to-point moves
(Ruckig) become 50 Hz setpoints."""
