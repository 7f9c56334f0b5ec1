import os

from kortex_api import record


class TCPTransport:
    def connect(self, ip, port):
        if os.environ.get("FAKE_KORTEX_FAIL_CONNECT") == "1":
            raise ConnectionRefusedError(f"connection to {ip}:{port} refused")
        record("TCPTransport.connect", ip=ip, port=port)

    def disconnect(self):
        record("TCPTransport.disconnect")
