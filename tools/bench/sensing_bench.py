"""Sensing benchmark: the host-side cost of the sensor path, each against a baseline in the same run.

- SCIP 2.0 scan decoding (682 ranges, 3-character encoding): the vectorised decoder against a
  per-value Python loop, checked to give the same ranges;
- scan -> world-frame hits: the vectorised transform against a per-beam loop, same hits;
- driver throughput over a real pty (fake URG streaming the Mines log as fast as it can): the
  driver's buffered line reader against pyserial's own `read_until` (one byte per system call);
- one EKF control step (predict + odometry + IMU updates, a UWB update every fifth step)
  against the 20 ms period of the 50 Hz control loop.

  .venv/bin/python tools/bench/sensing_bench.py [--out build/bench/sensing.json] [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from curlnav.drivers import urg04lx as scip
from curlnav.drivers._link import SerialLink
from curlnav.drivers.errors import DeviceTimeout
from curlnav.drivers.fakes.urg import FakeUrg04lx, LogReplay
from curlnav.estimation.ekf import PoseEkf
from curlnav.perception.lidar import LidarFilter, LidarMount, scan_to_hits
from curlnav.perception.replay import DEFAULT_LOG


def median_us(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6


def decode_loop(payload: bytes, width: int) -> list[int]:
    """Baseline: one value at a time."""
    return [scip.decode(payload[i : i + width]) for i in range(0, len(payload), width)]


def hits_loop(ranges_mm, angles, pose, mount: LidarMount, filt: LidarFilter) -> np.ndarray:
    """Baseline: one beam at a time, the same filters and transforms."""
    x, y, th = pose
    out = []
    x0, x1, y0, y1 = filt.body
    for r_mm, a in zip(ranges_mm, angles):
        r = r_mm / 1000.0
        if not (filt.min_range_m <= r <= filt.max_range_m):
            continue
        px, py = mount.x + r * math.cos(a + mount.yaw), mount.y + r * math.sin(a + mount.yaw)
        if x0 <= px <= x1 and y0 <= py <= y1:
            continue
        out.append((x + px * math.cos(th) - py * math.sin(th), y + px * math.sin(th) + py * math.cos(th)))
    return np.array(out)


class ReadUntilLink(SerialLink):
    """Baseline link: pyserial's read_until for lines, which reads one byte per system call."""

    def read_line(self, what, timeout=None, max_len=4096):
        ser = self._require()
        ser.timeout = self.timeout if timeout is None else timeout
        line = ser.read_until(b"\n", max_len)
        if not line.endswith(b"\n") and len(line) < max_len:
            raise DeviceTimeout(self.port, f"timed out waiting for {what}")
        return line


def driver_throughput(log: LogReplay, link_cls, scans: int) -> float:
    """Scans per second the driver delivers when the fake streams without pause."""
    with FakeUrg04lx(log, scan_period=0.0) as fake:
        urg = scip.Urg04lx(fake.path, timeout=2.0)
        urg.link = link_cls(fake.path, 115200, 2.0)
        urg.open()
        urg.start()
        urg.read_scan()
        t0 = time.perf_counter()
        for _ in range(scans):
            urg.read_scan()
        rate = scans / (time.perf_counter() - t0)
        urg.close()
    return rate


def ekf_step_us(repeat: int) -> float:
    ekf = PoseEkf()
    ekf.initialise(0.0, 0.0, 0.0, 0.0, 0.1)
    state = {"k": 0}

    def step():
        state["k"] += 1
        t = state["k"] * 0.02
        ekf.update_odometry(t, 0.4, 0.1)
        ekf.update_imu(t, 0.1 * t - 0.1)
        if state["k"] % 5 == 0:
            ekf.update_uwb(t, 0.4 * t, 0.0)
        ekf.estimate(t)

    return median_us(step, repeat)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("build/bench/sensing.json"))
    ap.add_argument("--repeat", type=int, default=200)
    args = ap.parse_args()
    if not DEFAULT_LOG.exists():
        raise SystemExit(f"sensing_bench: the Mines log is needed at {DEFAULT_LOG}")
    log = LogReplay(DEFAULT_LOG)
    ranges = log.ranges_mm[100]
    payload = scip.encode_ranges(ranges, 3)
    assert decode_loop(payload, 3) == scip.decode_ranges(payload, 3).tolist()
    pose, mount, filt = (1.0, 2.0, 0.7), LidarMount(), LidarFilter()
    vec = scan_to_hits(ranges, log.angles, pose, mount, filt).points
    np.testing.assert_allclose(hits_loop(ranges, log.angles, pose, mount, filt), vec, atol=1e-9)

    results = {
        "decode_scan_us": {
            "vectorised": median_us(lambda: scip.decode_ranges(payload, 3), args.repeat),
            "per_value_loop": median_us(lambda: decode_loop(payload, 3), max(20, args.repeat // 10)),
        },
        "scan_to_hits_us": {
            "vectorised": median_us(lambda: scan_to_hits(ranges, log.angles, pose, mount, filt), args.repeat),
            "per_beam_loop": median_us(
                lambda: hits_loop(ranges, log.angles, pose, mount, filt), max(20, args.repeat // 10)
            ),
        },
        "driver_scans_per_s": {
            "buffered_link": driver_throughput(log, SerialLink, 300),
            "pyserial_read_until": driver_throughput(log, ReadUntilLink, 100),
        },
        "ekf_step_us": {"median": ekf_step_us(args.repeat * 5), "budget_50hz": 20000.0},
    }
    print(f"sensing benchmark ({platform.machine()}, Python {platform.python_version()}), medians")
    d, h, r, e = (results[k] for k in ("decode_scan_us", "scan_to_hits_us", "driver_scans_per_s", "ekf_step_us"))
    print(
        f"  decode one MD scan (682 ranges)   {d['vectorised']:8.1f} us   per-value loop {d['per_value_loop']:8.1f} us   "
        f"x{d['per_value_loop'] / d['vectorised']:.0f}"
    )
    print(
        f"  scan -> world hits                {h['vectorised']:8.1f} us   per-beam loop  {h['per_beam_loop']:8.1f} us   "
        f"x{h['per_beam_loop'] / h['vectorised']:.0f}"
    )
    print(
        f"  driver over a pty                 {r['buffered_link']:8.0f} scans/s   read_until {r['pyserial_read_until']:6.0f} scans/s   "
        f"x{r['buffered_link'] / r['pyserial_read_until']:.1f} (the sensor makes 10)"
    )
    print(f"  EKF control step                  {e['median']:8.1f} us   budget at 50 Hz {e['budget_50hz']:.0f} us")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"saved {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
