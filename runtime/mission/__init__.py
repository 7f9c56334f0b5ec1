"""The onboard mission: executive (state machine), supervisor, approach paths, arm poses, setpoint streaming."""
