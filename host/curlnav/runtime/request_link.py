"""The runtime's firmware port as a request/reply link, for the calibration module's requests."""

from __future__ import annotations

from curlnav.runtime.firmware_port import FirmwarePort


class RequestLink:
    """The runtime's firmware port as a request/reply link (`curlnav.calibration.sweep.Link`:
    send, step), so the calibration module's requests and upload run over it unchanged."""

    def __init__(self, port: FirmwarePort):
        self.port = port

    def send(self, msg) -> int:
        self.port.replies()  # what came before this request cannot be its answer
        return self.port.send_message(msg)

    def step(self, ms: float) -> list:
        self.port.clock.sleep(ms / 1000.0)
        return self.port.replies()
