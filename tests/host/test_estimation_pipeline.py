"""The whole sensing path: three fake devices on ptys, their drivers, the Estimator, LIDAR hits at
the scan's time, and the stop when a sensor goes away. The devices and drivers run on a
simulated clock that starts at a robot's uptime and moves 10 ms a control tick, so a loaded
machine cannot fail the timings and a slow one cannot hide a late stop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from curlnav.drivers import DeviceDisconnected
from curlnav.drivers.bno055 import Bno055
from curlnav.drivers.dwm1001 import Dwm1001
from curlnav.drivers.fakes.bno import FakeBno055
from curlnav.drivers.fakes.dwm import FakeDwm1001
from curlnav.drivers.fakes.simlidar import sensor_pose, urg_raycaster
from curlnav.drivers.fakes.urg import FakeUrg04lx, RaycastSource
from curlnav.drivers.urg04lx import Urg04lx
from curlnav.estimation import EkfConfig, Estimator, StaleEstimate, require_usable
from curlnav.estimation.alignment import HeadingAlignment
from curlnav.estimation.history import ClockSync, PoseHistory
from curlnav.estimation.odometry import WheelGeometry
from curlnav.perception.lidar import LidarMount, scan_hits, scan_time

pytestmark = pytest.mark.timeout(60)

GEOM = WheelGeometry(wheel_radius_m=0.05, track_m=0.2, ticks_per_rev=1000)
HEADING = math.radians(30.0)  # the robot drives straight along 30 degrees ...
IMU_OFFSET = math.radians(10.0)  # ... and the IMU's frame is turned by 10 degrees from the world's
SPEED = 1.0
UPTIME_S = 86400.0 * 3 + 1234.5  # the host booted three days ago


def test_fakes_drivers_estimator_and_hits_on_a_simulated_clock():
    from curlnav.sim.world import World

    sim = [UPTIME_S]
    t0 = sim[0]
    clock = lambda: sim[0]  # noqa: E731

    def truth(t=None):
        d = SPEED * (clock() - t0)
        return d * math.cos(HEADING), d * math.sin(HEADING), HEADING

    circles = np.array([[3.0, 3.0, 0.3], [4.0, 0.5, 0.25], [1.0, 3.5, 0.2]])
    mount = LidarMount(x=0.145)
    dwm = FakeDwm1001(position_fn=lambda t: (*truth()[:2], 0.0)).start()
    bno = FakeBno055(heading_fn=lambda t: -math.degrees(HEADING - IMU_OFFSET)).start()
    urg_fake = FakeUrg04lx(
        RaycastSource(urg_raycaster(World(circles=circles)), lambda t: sensor_pose(truth(), mount.x)),
        clock=clock,
        timestamp_start_ms=(1 << 24) - 800,
    ).start()
    try:
        uwb = Dwm1001(dwm.path, timeout=1.0, clock=clock).open()
        imu = Bno055(bno.path, timeout=0.3, clock=clock).open()
        urg = Urg04lx(urg_fake.path, clock=clock).open()
        urg.start()
        config = EkfConfig(max_position_age_s=0.4)
        est = Estimator(GEOM, config, HeadingAlignment(min_distance_m=1.0))
        history, sync = PoseHistory(), ClockSync()
        ticks_per_m = GEOM.ticks_per_rev / (2 * math.pi * GEOM.wheel_radius_m)
        last_uwb = [0.0]

        def tick(est, imu, uwb):
            """One control tick's readings, each stamped when it arrived."""
            heading = imu.heading_deg()
            est.on_imu_heading_deg(clock(), heading)
            now = clock()
            ticks = round(SPEED * (now - t0) * ticks_per_m)
            est.on_encoders(now, ticks, ticks)
            if now - last_uwb[0] >= 0.1:
                pos = uwb.pos_get()
                est.on_uwb(pos.host_time, pos.x_m, pos.y_m)
                last_uwb[0] = now

        while est.aligned is None and clock() - t0 < 10:
            tick(est, imu, uwb)
            sim[0] += 0.01
        assert est.aligned is not None, "no heading alignment within 10 s"
        assert est.aligned.offset_rad == pytest.approx(IMU_OFFSET, abs=math.radians(3))
        scan = None
        for k in range(60):  # control ticks after the alignment; a scan every tenth tick
            tick(est, imu, uwb)
            now = clock()
            e, true_pose = require_usable(est.estimate(now)), truth()
            history.add(now, *e.pose)
            if k % 10 == 9:
                scan = urg.read_latest_scan()
                scan_time(scan, sync)  # the clock offset settles on the fastest transfer seen
            sim[0] += 0.01
        x, y, th = true_pose
        assert math.hypot(e.x - x, e.y - y) < 0.1 and abs(e.theta - th) < math.radians(3)
        # LIDAR hits at the scan's own time land on the simulated obstacles.
        t_scan, hits = scan_hits(scan, history.at, sync, mount)
        assert len(hits) > 20
        d = (
            np.hypot(hits.points[:, None, 0] - circles[None, :, 0], hits.points[:, None, 1] - circles[None, :, 1])
            - circles[:, 2]
        )
        assert np.median(np.abs(d).min(axis=1)) < 0.1
        # The UWB tag goes away: its driver says so, and the estimate soon refuses to be steered on.
        dwm.unplug()
        with pytest.raises(DeviceDisconnected):
            uwb.pos_get()
        lost = clock()
        with pytest.raises(StaleEstimate, match="no UWB position"):
            while clock() < lost + 2.0:
                now = clock()
                est.on_imu_heading_deg(now, imu.heading_deg())
                require_usable(est.estimate(now))
                sim[0] += 0.02
        # stale once the last fix is older than its limit, not a tick later
        last_fix = est.ekf.last["uwb"]
        assert clock() - last_fix <= config.max_position_age_s + 0.02 + 1e-9
        assert urg.stats.timestamp_wraps == 1  # the URG's 24-bit stamp wrapped on the way
        urg.close()
    finally:
        for fake in (dwm, bno, urg_fake):
            fake.close()
