"""What recording a run costs a control cycle: the MCAP log and the Foxglove live view, against
the guidance step of the same cycle as the baseline.

Run with `make bench-logs` (or `.venv/bin/python tools/bench/log_bench.py`). Each cycle is one
URG-04LX scan (682 beams) and N world-frame hits in front of the robot; the robot steps along a
line so that every cycle is new. Timed per cycle, medians over the cycles:
  guidance   ControlCycle.step (estimate + hits -> wheel command): the baseline
  messages   RunTopics.cycle (the cycle's messages as dicts, the T/H/S split included)
  log        McapRecorder.cycle (messages, JSON, MCAP write)
  log+live   Sinks(McapRecorder, LiveView).cycle, with a WebSocket client subscribed to every
             topic and reading all it is sent
and, between cycles, what the IMU thread's recording costs: one BNO055 reading (100 a second)
through McapRecorder.imu, against the same baseline per 100 ms scan period.
Prints a table and writes build/bench/logs.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import struct
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from curlnav.drivers.urg04lx import Scan
from curlnav.estimation.ekf import Estimate
from curlnav.guidance import GuidanceConfig
from curlnav.runtime.cycle import ControlCycle
from curlnav.runtime.live import LiveView, Sinks
from curlnav.runtime.log import McapRecorder
from curlnav.runtime.topics import SCHEMAS, RunTopics

TARGET = (20.0, 0.0)
CYCLES = 300
HITS = (100, 300, 682)


def _inputs(n_hits: int, cycles: int):
    rng = np.random.default_rng(n_hits)
    ranges = rng.integers(300, 4000, size=682).astype(np.int32)
    out = []
    for k in range(cycles):
        t = 100.0 + 0.1 * k
        x = 0.01 * k
        est = Estimate(t, x, 0.0, 0.0, 0.3, 0.0, 0.0, np.eye(6), {}, frozenset(), True, "")
        a = rng.uniform(-2.0, 2.0, n_hits)
        r = rng.uniform(0.5, 4.0, n_hits)
        hits = np.column_stack((x + r * np.cos(a), r * np.sin(a)))
        out.append((t, Scan(ranges, 44, 1, 0, t, t, k), est, hits))
    return out


class _Client(threading.Thread):
    """A Foxglove WebSocket client subscribed to every topic, counting what arrives."""

    def __init__(self, url: str):
        super().__init__(daemon=True)
        from websockets.sync.client import connect

        self.ws = connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"])
        channels = {}
        while len(channels) < len(SCHEMAS):
            msg = json.loads(self.ws.recv(timeout=5))
            if msg["op"] == "advertise":
                channels.update({c["id"]: c["topic"] for c in msg["channels"]})
        self.ws.send(
            json.dumps({"op": "subscribe", "subscriptions": [{"id": cid, "channelId": cid} for cid in channels]})
        )
        self.received = 0
        self.bytes = 0
        self.start()

    def run(self) -> None:
        try:
            while True:
                raw = self.ws.recv()
                if isinstance(raw, bytes) and raw[0] == 0x01:
                    struct.unpack_from("<IQ", raw, 1)
                    self.received += 1
                    self.bytes += len(raw)
        except Exception:
            return


def _time(fn, inputs) -> list[float]:
    out = []
    for args in inputs:
        t0 = time.perf_counter()
        fn(*args)
        out.append(time.perf_counter() - t0)
    return out


def measure(n_hits: int, cycles: int, folder: Path) -> dict:
    cfg = GuidanceConfig()
    inputs = _inputs(n_hits, cycles)
    cycle = ControlCycle(TARGET, config=cfg, cruise=0.5)
    steps = []  # the guidance of each cycle, reused by every sink below

    def guide(t, scan, est, hits):
        cmd = cycle.step(est, hits)
        steps.append((t, scan, est, hits, cmd, cycle.last_result))

    guidance = _time(guide, inputs)
    topics = RunTopics(TARGET, cfg)
    messages = _time(lambda *a: topics.cycle(*a), steps)
    rec = McapRecorder(folder / f"log-{n_hits}.mcap", TARGET, cfg)
    log = _time(rec.cycle, steps)
    rec.close()
    view = LiveView(TARGET, cfg, port=0)
    client = _Client(view.url)
    time.sleep(0.3)  # the server takes in the subscription on its own thread
    both = Sinks([McapRecorder(folder / f"both-{n_hits}.mcap", TARGET, cfg), view], TARGET, cfg)
    both_t = _time(both.cycle, steps)
    sent = both.messages
    deadline = time.monotonic() + 5.0
    while client.received < sent and time.monotonic() < deadline:
        time.sleep(0.05)
    both.close()
    size = (folder / f"log-{n_hits}.mcap").stat().st_size

    def us(v):
        return round(statistics.median(v) * 1e6, 1)

    row = {
        "hits": n_hits,
        "cycles": cycles,
        "guidance_us": us(guidance),
        "messages_us": us(messages),
        "log_us": us(log),
        "log_live_us": us(both_t),
        "log_p99_us": round(float(np.percentile(log, 99)) * 1e6, 1),
        "log_live_p99_us": round(float(np.percentile(both_t, 99)) * 1e6, 1),
        "log_bytes_per_cycle": round(size / cycles),
        "live_messages_sent": sent,
        "live_messages_received": client.received,
        "live_bytes_per_cycle": round(client.bytes / cycles),
    }
    row["log_over_guidance"] = round(row["log_us"] / row["guidance_us"], 2)
    return row


def measure_imu(readings: int, folder: Path) -> dict:
    """McapRecorder.imu per reading, medians; 10 readings fall in each 100 ms cycle."""
    from curlnav.drivers.bno055 import MotionReading

    rng = np.random.default_rng(7)
    inputs = []
    for k in range(readings):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        gyr = tuple(rng.normal(0.0, 20.0, 3))
        acc = tuple(rng.normal(0.0, 1.0, 3) + (0.0, 0.0, 9.81))
        t = 100.0 + 0.01 * k
        inputs.append((t, MotionReading(rng.uniform(0, 360), 0.0, 0.0, tuple(q), gyr, acc, t)))
    rec = McapRecorder(folder / "imu.mcap", TARGET, GuidanceConfig())
    per = _time(rec.imu, inputs)
    rec.close()
    return {
        "readings": readings,
        "imu_us": round(statistics.median(per) * 1e6, 1),
        "imu_p99_us": round(float(np.percentile(per, 99)) * 1e6, 1),
        "imu_bytes_per_reading": round((folder / "imu.mcap").stat().st_size / readings),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("build/bench/logs.json"))
    p.add_argument("--cycles", type=int, default=CYCLES)
    args = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in HITS:
            rows.append(measure(n, args.cycles, Path(tmp)))
        imu = measure_imu(10 * args.cycles, Path(tmp))
    print(
        f"Recording cost per control cycle (682-beam scan + N hits; medians of {args.cycles} "
        f"cycles, microseconds; {os.cpu_count()} cores, Python {platform.python_version()})"
    )
    print(
        "| hits | guidance (baseline) | messages | MCAP log | log / guidance | log + live view "
        "| log p99 | log + live p99 | log bytes/cycle | live received/sent |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['hits']} | {r['guidance_us']:.0f} | {r['messages_us']:.0f} | "
            f"{r['log_us']:.0f} | {r['log_over_guidance']:.1f}x | {r['log_live_us']:.0f} | "
            f"{r['log_p99_us']:.0f} | {r['log_live_p99_us']:.0f} | {r['log_bytes_per_cycle']} | "
            f"{r['live_messages_received']}/{r['live_messages_sent']} |"
        )
    per_cycle = 10 * imu["imu_us"]  # the IMU's 100 Hz: ten readings per 100 ms scan period
    imu["imu_per_cycle_us"] = round(per_cycle, 1)
    imu["imu_per_cycle_over_guidance"] = round(per_cycle / rows[0]["guidance_us"], 2)
    print(
        f"IMU readings (recorded from the IMU thread, 100 a second): {imu['imu_us']:.0f} us each "
        f"(p99 {imu['imu_p99_us']:.0f}), {per_cycle:.0f} us per 100 ms cycle = "
        f"{imu['imu_per_cycle_over_guidance']:.2f}x the guidance step with {rows[0]['hits']} hits; "
        f"{imu['imu_bytes_per_reading']} log bytes each"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps({"rows": rows, "imu": imu, "cycles": args.cycles, "python": platform.python_version()}, indent=2)
        + "\n"
    )
    print(f"numbers: {args.out}")
    lost = [r for r in rows if r["live_messages_received"] != r["live_messages_sent"]]
    return 1 if lost else 0


if __name__ == "__main__":
    raise SystemExit(main())
