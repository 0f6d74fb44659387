"""Replay a recorded URG-04LX log through the fake URG on a pty, the real driver and perception.

The log's wheel encoder counts are integrated into the robot's trajectory; each scan becomes
world-frame hits at its odometry pose; the LIDAR axes are checked against the odometry. The
result can be drawn: one scan in the robot frame, and every scan's hits in the world frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from curlnav.drivers.fakes.urg import FakeUrg04lx, LogReplay
from curlnav.drivers.urg04lx import Urg04lx, UrgStats
from curlnav.estimation.odometry import MINES_ROBOT, WheelGeometry, integrate
from curlnav.perception.axes import AxesCheck, check_lidar_axes
from curlnav.perception.lidar import Hits, LidarFilter, LidarMount, scan_to_hits

DEFAULT_LOG = Path(__file__).resolve().parents[4] / "shared" / "data" / "urg04lx-mines" / "exp1.dat"


@dataclass
class Replay:
    log: LogReplay
    scans_mm: np.ndarray  # (K, 682) as the driver returned them
    poses: np.ndarray  # (K, 3) odometry
    hits: list[Hits]
    driver_stats: UrgStats
    axes: AxesCheck
    totals: dict = field(default_factory=dict)


def replay_log(
    path: str | Path = DEFAULT_LOG,
    mount: LidarMount = LidarMount(),
    filt: LidarFilter = LidarFilter(),
    geometry: WheelGeometry = MINES_ROBOT,
    limit: int | None = None,
) -> Replay:
    log = LogReplay(path)
    n = len(log) if limit is None else min(limit, len(log))
    with FakeUrg04lx(log, scan_period=0.0) as fake, Urg04lx(fake.path, timeout=2.0) as urg:
        urg.start()
        scans = [urg.read_scan() for _ in range(n)]
        stats = replace(urg.stats)  # as of the last scan, before closing skips the scans in flight
    scans_mm = np.array([s.ranges_mm for s in scans])
    poses = integrate(log.left_ticks[:n], log.right_ticks[:n], geometry)
    angles = scans[0].angles
    hits = [scan_to_hits(r, angles, p, mount, filt) for r, p in zip(scans_mm, poses)]
    totals = {k: sum(h.counts[k] for h in hits) for k in hits[0].counts}
    totals["scans"] = n
    d = np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()
    totals["path_length_m"] = float(d)
    axes = check_lidar_axes(scans_mm, angles, poses, mount, filt)
    return Replay(log, scans_mm, poses, hits, stats, axes, totals)


def plot_replay(
    rep: Replay, scan: int, path: str | Path, mount: LidarMount = LidarMount(), filt: LidarFilter = LidarFilter()
) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    if not 0 <= scan < len(rep.hits):
        raise ValueError(f"scan {scan} is not in the log (0..{len(rep.hits) - 1})")
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(14, 6.5))
    # Left: one scan in the robot frame, with what was dropped.
    pose = rep.poses[scan]
    h = rep.hits[scan]
    c, s = np.cos(-pose[2]), np.sin(-pose[2])
    local = (h.points - pose[:2]) @ np.array([[c, s], [-s, c]])
    raw = rep.scans_mm[scan]
    angles = rep.log.angles
    bad = raw < filt.min_range_m * 1000
    ax1.plot(
        mount.x + 0.3 * np.cos(angles[bad]),
        mount.y + 0.3 * np.sin(angles[bad]),
        ".",
        ms=2,
        color="tab:red",
        label=f"error codes ({int(bad.sum())} beams, drawn at 0.3 m)",
    )
    ax1.plot(local[:, 0], local[:, 1], ".", ms=3, color="tab:blue", label=f"hits ({len(h)})")
    x0, x1, y0, y1 = filt.body
    ax1.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, color="k", label="robot body (self hits dropped)"))
    ax1.plot([mount.x], [mount.y], "k^", label="LIDAR")
    ax1.annotate("", xy=(0.5, 0), xytext=(0, 0), arrowprops={"arrowstyle": "->"})
    ax1.set_title(f"scan {scan} in the robot frame (x forward, y left)")
    ax1.set_xlabel("x [m]")
    ax1.set_ylabel("y [m]")
    ax1.set_aspect("equal")
    ax1.grid(alpha=0.3)
    ax1.legend(loc="lower left", fontsize=8)
    # Right: every scan's hits at its odometry pose: walls line up if axes and odometry are right.
    allpts = np.vstack([hh.points[::3] for hh in rep.hits])
    ax2.plot(allpts[:, 0], allpts[:, 1], ",", color="0.4", alpha=0.5)
    ax2.plot(h.points[:, 0], h.points[:, 1], ".", ms=3, color="tab:blue", label=f"scan {scan}")
    ax2.plot(rep.poses[:, 0], rep.poses[:, 1], "-", color="tab:green", label="odometry trajectory")
    ax2.plot(*rep.poses[scan, :2], "ko")
    ax2.set_title(f"all {len(rep.hits)} scans at their odometry poses (world frame)")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_aspect("equal")
    ax2.grid(alpha=0.3)
    ax2.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
