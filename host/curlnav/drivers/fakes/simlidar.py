"""Ray-casting for the fake URG from a simulator world, on the URG-04LX's own beam angles.

The simulator's LIDAR spreads its beams evenly over its field of view, centred on the heading;
the URG-04LX's measured steps 44..725 span 681 steps of 360/1024 degrees centred half a step to
the left of its front. A simulator LIDAR with that span, turned by half a step, casts exactly
the URG's beams. Only `curlnav.sim`'s public `Lidar.scan(world, pose)` is used.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from curlnav.drivers.urg04lx import FIRST_STEP, FRONT_STEP, LAST_STEP, STEPS_PER_TURN

STEP_RAD = 2 * math.pi / STEPS_PER_TURN
CENTRE_RAD = ((FIRST_STEP + LAST_STEP) / 2 - FRONT_STEP) * STEP_RAD  # half a step left of the front


def urg_raycaster(world, range_noise_m: float = 0.0, dropout: float = 0.0, seed: int = 0) -> Callable:
    """`ranges_fn(sensor_pose) -> 682 ranges in metres (NaN: no return)` for `RaycastSource`."""
    from curlnav.sim.sensors import Lidar

    lidar = Lidar(
        fov_deg=math.degrees((LAST_STEP - FIRST_STEP) * STEP_RAD),
        steps=LAST_STEP - FIRST_STEP + 1,
        range_noise_m=range_noise_m,
        dropout=dropout,
        seed=seed,
    )

    def ranges(sensor_pose) -> np.ndarray:
        x, y, heading = (float(v) for v in sensor_pose)
        return lidar.scan(world, (x, y, heading + CENTRE_RAD))

    return ranges


SCAN_PERIOD_S = 0.1  # 600 rpm: one turn of 1024 steps


def swept_urg_raycaster(
    world, range_noise_m: float = 0.0, dropout: float = 0.0, seed: int = 0, sectors: int = 16
) -> Callable:
    """`ranges_fn(sensor_pose_before) -> 682 ranges in metres` for `RaycastSource`, with the
    sweep as the sensor really takes it: step k is measured (1024 - k) / 1024 of a turn before
    the scan is sent, so a robot that moves or turns during the 100 ms sees each part of the
    scan from where it was then. `sensor_pose_before(dt)` gives the sensor's pose dt seconds
    before the scan goes out; the sweep is cast in `sectors` pieces, each from its middle's pose.
    (Casting the whole scan from one pose would put the hits of a turning robot where the
    driver's timing says they are not.)"""
    from curlnav.sim.sensors import Lidar

    bounds = np.linspace(FIRST_STEP, LAST_STEP + 1, sectors + 1).round().astype(int)
    pieces = []
    for k, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        n = int(b - a)
        lidar = Lidar(
            fov_deg=math.degrees((n - 1) * STEP_RAD),
            steps=n,
            range_noise_m=range_noise_m,
            dropout=dropout,
            seed=seed + k,
        )
        centre = ((a + b - 1) / 2 - FRONT_STEP) * STEP_RAD
        before = (STEPS_PER_TURN - (a + b - 1) / 2) / STEPS_PER_TURN * SCAN_PERIOD_S
        pieces.append((lidar, centre, before))

    def ranges(sensor_pose_before) -> np.ndarray:
        out = []
        for lidar, centre, before in pieces:
            x, y, heading = (float(v) for v in sensor_pose_before(before))
            out.append(lidar.scan(world, (x, y, heading + centre)))
        return np.concatenate(out)

    return ranges


def sensor_pose(robot_pose, mount_x: float = 0.145, mount_y: float = 0.0, mount_yaw: float = 0.0):
    x, y, th = (float(v) for v in robot_pose)
    c, s = math.cos(th), math.sin(th)
    return x + c * mount_x - s * mount_y, y + s * mount_x + c * mount_y, th + mount_yaw
