from kortex_api import record


class RouterClient:
    def __init__(self, transport, error_callback):
        self.transport = transport
        self.error_callback = error_callback
        record("RouterClient")

    @staticmethod
    def basicErrorCallback(exception):  # noqa: N802 (Kortex's name)
        print(f"kortex router error: {exception}")
