"""The runtime's sense of time: the wall clock on the robot, simulated time in a lockstep twin.

Everything the runtime stamps (sensor readings, telemetry, commands, events) is stamped with
`clock.now()`, and every wait for a reply from a device that only answers as time passes (the
firmware's HELLO_REPLY) is `clock.wait(event, timeout)`. On the robot both are the wall clock.
A lockstep simulation (`curlnav twin`) implements them by advancing its world, so the same code
runs unchanged and the run does not depend on how fast the host is.
Durations of the host's own work (per-stage timing) are always measured on the wall clock.
"""

from __future__ import annotations

import threading
import time


class WallClock:
    """Real time: `time.monotonic()`, and waits that block."""

    @staticmethod
    def now() -> float:
        return time.monotonic()

    @staticmethod
    def wait(event: threading.Event, timeout: float) -> bool:
        return event.wait(timeout)

    @staticmethod
    def sleep(seconds: float) -> None:
        time.sleep(seconds)
