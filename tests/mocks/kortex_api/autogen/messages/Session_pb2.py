from kortex_api.autogen.messages._message import Message


class CreateSessionInfo(Message):
    pass
