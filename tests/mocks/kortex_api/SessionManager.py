from kortex_api import record


class SessionManager:
    def __init__(self, router):
        self.router = router

    def CreateSession(self, info):  # noqa: N802
        record("CreateSession", username=info.username, session_inactivity_timeout=info.session_inactivity_timeout,
               connection_inactivity_timeout=info.connection_inactivity_timeout)

    def CloseSession(self):  # noqa: N802
        record("CloseSession")
