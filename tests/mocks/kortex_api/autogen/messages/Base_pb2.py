from kortex_api.autogen.messages._message import Message, Repeated

CARTESIAN_REFERENCE_FRAME_BASE = 3
CARTESIAN_REFERENCE_FRAME_TOOL = 2
GRIPPER_POSITION = 3
SINGLE_LEVEL_SERVOING = 2


class TwistCommand(Message):
    pass


class Action(Message):
    pass


class ServoingModeInformation(Message):
    pass


class GripperRequest(Message):
    pass


class GripperCommand(Message):
    def __init__(self):
        self.gripper.finger = Repeated()
