"""The drivers' silence timeouts on the wall clock (`make test-twin`, not `make test`).

In `make test` the same timeouts are checked on the drivers' own clock (`WaitClock`: each wait
counted as asked), to 5 ms and on any load (tests/host/test_drivers_*.py). Here the real
`WallTimer` waits on the real port: the driver gives up no sooner than its timeout allows and not
much later, as a loaded machine can make it. Both sets time the call with
`curlnav.drivers.fakes.clock.time_to_give_up`, given the clock to keep it on."""

from __future__ import annotations

import time

import pytest

from curlnav.drivers.bno055 import Bno055
from curlnav.drivers.dwm1001 import Dwm1001
from curlnav.drivers.fakes.bno import FakeBno055
from curlnav.drivers.fakes.clock import time_to_give_up
from curlnav.drivers.fakes.dwm import FakeDwm1001
from curlnav.drivers.fakes.urg import FakeUrg04lx
from curlnav.drivers.urg04lx import Urg04lx

pytestmark = [pytest.mark.twin, pytest.mark.timeout(30)]


def test_bno055_silence_is_a_timeout_on_the_wall_clock():
    with FakeBno055(heading_fn=lambda t: 12.5) as fake, Bno055(fake.path, timeout=0.1) as imu:
        elapsed = time_to_give_up(fake, imu.heading_deg, time.monotonic, match="after 4 attempts")
    assert 0.4 <= elapsed < 1.5, elapsed


def test_dwm1001_silence_is_a_timeout_on_the_wall_clock():
    with FakeDwm1001(position_fn=lambda t: (1.0, 2.0, 0.0)) as fake, Dwm1001(fake.path, timeout=0.3) as uwb:
        elapsed = time_to_give_up(fake, uwb.pos_get, time.monotonic, match="return value")
    assert 0.3 <= elapsed < 1.0, elapsed


def test_urg04lx_silence_is_a_timeout_on_the_wall_clock():
    import numpy as np

    from curlnav.drivers.fakes.urg import N_STEPS

    with (
        FakeUrg04lx(lambda i, t: np.full(N_STEPS, 1500), scan_period=0.01) as fake,
        Urg04lx(fake.path, timeout=0.5) as urg,
    ):
        urg.start()
        urg.read_scan()
        # scans already in the pty buffer still arrive
        elapsed = time_to_give_up(fake, urg.read_scan, time.monotonic, match="no complete scan within 0.5 s", tries=200)
    assert 0.5 <= elapsed < 1.5, elapsed
