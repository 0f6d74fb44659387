"""A driver timer for tests: time that passes by the waits the driver asks for, not by how fast
the machine serves them, so a timeout is checked to the millisecond on any load.

Give it as a driver's `timer` (see `curlnav.drivers._link.WallTimer`). The driver still talks to
its device over the real port and every wait still happens; only the clock its deadlines are
kept on differs from the wall clock:
  - a wait for input that ends with none counts exactly the timeout asked for (however late a
    loaded machine ended it);
  - a wait that ends with input counts the real time it took (a device that trickles bytes
    uses up a deadline as it would on the robot);
  - a pause counts exactly its length.
`now()` starts at `start` (a robot's uptime, not 0).
"""

from __future__ import annotations

import threading
import time


class WaitClock:
    def __init__(self, start: float = 0.0):
        self.t = start
        self.silent_waits = 0  # waits that ended with no input
        self._lock = threading.Lock()

    def now(self) -> float:
        return self.t

    def _advance(self, seconds: float) -> None:
        with self._lock:
            self.t += max(seconds, 0.0)

    def read(self, ser, timeout: float) -> bytes:
        timeout = max(timeout, 0.0)
        ser.timeout = timeout
        t0 = time.monotonic()
        chunk = ser.read(max(1, ser.in_waiting))
        if chunk:
            self._advance(min(time.monotonic() - t0, timeout))
        else:
            self.silent_waits += 1
            self._advance(timeout)
        return chunk

    def sleep(self, seconds: float) -> None:
        time.sleep(seconds)
        self._advance(seconds)
