"""Fakes of vendor SDKs and of the ROS side, that record what they were asked to do."""
