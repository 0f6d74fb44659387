"""RequestLink: a request over the runtime's firmware port is answered only by what arrives
after it, never by a reply left over from before (a board that reset, an earlier request)."""

from __future__ import annotations

from collections import deque

from curlnav.calibration.sweep import request
from curlnav.protocol import Config, GetConfig, StreamDecoder, encode
from curlnav.runtime.request_link import RequestLink


def config_frame(period_ms: int):
    msg = Config(period_ms, 200, 0, 0, 0, 20, 1000, 0, 0, 500, 0, 10, 250)
    (frame,) = StreamDecoder().feed(encode(msg, 1))
    return frame


class Board:
    """What RequestLink needs of a FirmwarePort; the board answers a GET_CONFIG as it is now."""

    def __init__(self):
        self.queue = deque([config_frame(20)])  # an answer to an earlier request, still queued
        self.sent = []
        self.clock = self

    def sleep(self, seconds):
        pass

    def send_message(self, msg):
        self.sent.append(msg)
        self.queue.append(config_frame(40))
        return len(self.sent)

    def replies(self):
        out = list(self.queue)
        self.queue.clear()
        return out


def test_a_stale_reply_does_not_answer_a_new_request():
    board = Board()
    got = request(RequestLink(board), GetConfig(), Config)
    assert isinstance(board.sent[0], GetConfig)
    assert got.telemetry_period_ms == 40  # the board's answer now, not the stale 20
