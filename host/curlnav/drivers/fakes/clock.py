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

`time_to_give_up` times a driver's call on a fake fallen silent, on this clock or the wall's:
the silence-timeout tests, the same on both clocks.
"""

from __future__ import annotations

import re
import threading
import time

from curlnav.drivers.errors import DeviceTimeout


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


def time_to_give_up(fake, call, now, match: str, tries: int = 1) -> float:
    """Silence `fake`, then call `call()` (up to `tries` times: a stream's buffered input still
    arrives) until it raises `DeviceTimeout` with a message matching `match`; returns how long
    that last call took on `now` (a `WaitClock`'s `now`, or `time.monotonic` for the wall).
    AssertionError if no call times out, or the timeout says something else."""
    fake.silent = True
    for _ in range(tries):
        t0 = now()
        try:
            call()
        except DeviceTimeout as exc:
            elapsed = now() - t0
            if not re.search(match, str(exc)):
                raise AssertionError(f"the timeout {str(exc)!r} does not match {match!r}") from exc
            return elapsed
    raise AssertionError(f"{tries} call(s) to a silent device and none timed out")
