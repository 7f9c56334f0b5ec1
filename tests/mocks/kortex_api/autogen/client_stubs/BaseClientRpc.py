from kortex_api import record


class BaseClient:
    """Records the Base service calls the adapter makes."""

    def __init__(self, router):
        self.router = router

    def SetServoingMode(self, info):  # noqa: N802
        record("SetServoingMode", **info.to_dict())

    def SendTwistCommand(self, command):  # noqa: N802
        record("SendTwistCommand", **command.to_dict())

    def Stop(self):  # noqa: N802
        record("Stop")

    def SendGripperCommand(self, command):  # noqa: N802
        record("SendGripperCommand", **command.to_dict())

    def ExecuteAction(self, action):  # noqa: N802
        record("ExecuteAction", **action.to_dict())
