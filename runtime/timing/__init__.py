"""Time parameterisation (issue H): planner paths and point-to-point moves become 50 Hz setpoints with Ruckig."""
