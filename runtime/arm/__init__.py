"""The Kinova Gen3-lite arm: kinematics (``gen3lite``), numpy inverse kinematics (``ik``) and the links as
collision shapes (``links``). One model for the planner, the mission and the twin."""
