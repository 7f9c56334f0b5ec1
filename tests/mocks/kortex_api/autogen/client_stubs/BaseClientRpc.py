import os

from kortex_api import record
from kortex_api.autogen.messages._message import Message, Repeated


class BaseClient:
    """Records the Base service calls the adapter makes (not the gripper reads, which come at the status rate).

    The gripper's fingers go straight to the commanded position, or stop at ``FAKE_KORTEX_GRIPPER_STOP`` (0..1,
    default 1: nothing between them) when they close past it: an object between the fingers.
    """

    def __init__(self, router):
        self.router = router
        self._gripper = 0.0

    def SetServoingMode(self, info):  # noqa: N802
        record("SetServoingMode", **info.to_dict())

    def SendTwistCommand(self, command):  # noqa: N802
        record("SendTwistCommand", **command.to_dict())

    def Stop(self):  # noqa: N802
        record("Stop")

    def SendGripperCommand(self, command):  # noqa: N802
        record("SendGripperCommand", **command.to_dict())
        self._gripper = float(command.gripper.finger[0].value)

    def GetMeasuredGripperMovement(self, request):  # noqa: N802
        stop = float(os.environ.get("FAKE_KORTEX_GRIPPER_STOP", "1.0"))
        out = Message()
        out.finger = Repeated()
        out.finger.add().value = min(self._gripper, stop)
        return out

    def ExecuteAction(self, action):  # noqa: N802
        record("ExecuteAction", **action.to_dict())
