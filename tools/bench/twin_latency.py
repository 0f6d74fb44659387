"""Latency in the digital twin from a scan's last byte to its DRIVE frame's last byte on the
wire, per stage, against the transport floor of the same ptys and processes.

Run with `make bench-latency` (or `.venv/bin/python tools/bench/twin_latency.py`). The twin runs
paced to the wall clock (`run_twin(..., realtime=True)`): the runtime's own threads and
drivers, the fake URG-04LX, BNO055 and DWM1001 on ptys, the firmware ELF in the virtual UNO.
Three clocks are read, all of them `time.monotonic()` (CLOCK_MONOTONIC):
  - each scan the fake URG-04LX writes to its pty is stamped as its write starts (a probe on
    its `send`; see `probe_scan_writes`), keyed by the scan's sensor timestamp, which the
    driver's `Scan.timestamp_ms` carries;
  - the runtime keeps its per-stage times for each cycle, and the driver stamps each scan
    (`Scan.wall_time`) as it finishes parsing it; two probes, wrapped around the runtime's own
    methods in this process only, note each cycle's scan (`Runtime.step`) and time each frame
    the firmware port writes, as the write starts and as it returns (`FirmwarePort._write`);
  - the harness stamps each 0x00 from the host as it goes into the emulated UART
    (`get rx-delims`): the end of its stop bit, paced to the clock and never sooner than a
    115200-baud line would carry it from the host's write.
The runtime writes one frame per cycle, HELLOs when it connects and a STOP at the end; every
frame it writes is matched to one delimiter, in order, after all of them have reached the UART.

The floor: once the run is over, with the same fake URG and the same harness still running, a
bare pyserial reader takes the URG's stream (no parsing beyond finding each scan's end) and
writes a DRIVE-sized frame to the virtual UNO's pty the moment a scan is complete; those are
timed in the same way. What the runtime adds is its total minus the floor's.

Prints a table and writes build/bench/latency.txt (the same text) and build/bench/latency.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import serial

from curlnav.drivers.urg04lx import FIRST_STEP, LAST_STEP, decode
from curlnav.protocol import Drive, encode
from curlnav.runtime import firmware_port, loop
from curlnav.runtime.twin import run_twin
from curlnav.sim.scenario import ScenarioError, load_scenario
from curlnav.sim.vuno import VunoError

REPO = Path(__file__).resolve().parents[2]
DRIVE_FRAME = encode(Drive(16384, 16384, 300), 0)  # the size of the runtime's DRIVE frames

# the rows of the table: (key, what it is); the floor's rows sit beside their counterparts
STAGES = (
    ("driver", "scan last byte -> driver has the scan"),
    ("wait", "driver -> cycle start (wait)"),
    ("estimate", "estimate"),
    ("perceive", "perceive"),
    ("guide", "guide (+ steer)"),
    ("send", "send: guide done -> DRIVE write starts"),
    ("wire", "DRIVE write -> its last byte into the MCU's UART"),
    ("total", "total: scan last byte -> DRIVE last byte"),
)
FLOOR_OF = {"driver": "reader", "send": "write", "wire": "wire", "total": "total"}
# not a stage of its own (it overlaps "wire"): how long the write call takes as Python sees it,
# until the writing thread holds the interpreter again
WRITE_CALL = ("write_call", "the write call itself, start -> return as Python sees it")


class BenchError(RuntimeError):
    pass


# ---- the probes ----------------------------------------------------------------------------


def probe_firmware_writes() -> None:
    """Time every frame the firmware port writes, as the write starts and as it returns (in
    this process only: the port's own code is unchanged, the wrapper adds two clock reads)."""
    original = firmware_port.FirmwarePort._write

    def timed_write(self, data: bytes) -> None:
        start = time.monotonic()
        original(self, data)
        if not hasattr(self, "bench_writes"):
            self.bench_writes = []
        self.bench_writes.append((start, time.monotonic(), data.count(0), len(data)))

    firmware_port.FirmwarePort._write = timed_write


def probe_scan_writes() -> None:
    """Stamp each scan the fake URG sends as its write starts. The whole scan (about 2 KB) goes
    in one write to a pty that takes 20 KB, so its last byte is in within the system call; the
    fake's own `sent_log` stamp, taken after the write returns, waits for the interpreter lock
    and can come after the runtime has already sent the scan's DRIVE."""
    from curlnav.drivers.fakes.urg import FakeUrg04lx

    original = FakeUrg04lx.send

    def stamped_send(self, data: bytes) -> None:
        start = time.monotonic()
        original(self, data)
        lines = data.split(b"\n", 3)
        if len(lines) > 2 and lines[0][:2] in (b"MD", b"MS") and lines[1][:2] == b"99":
            if not hasattr(self, "bench_sent"):
                self.bench_sent = {}
            self.bench_sent[self._last_ts] = start

    FakeUrg04lx.send = stamped_send


def lateness(urg) -> list[float]:
    """How much later than the write's start the fake's own sent_log stamps are."""
    own = dict(urg.sent_log)
    return [own[ts] - t for ts, t in getattr(urg, "bench_sent", {}).items() if ts in own]


def probe_cycles() -> None:
    """Note each cycle's scan (sensor timestamp, `Scan.wall_time`) once the cycle is done, in
    the order of the runtime's own per-stage lists."""
    original = loop.Runtime.step

    def noted_step(self, scan):
        command = original(self, scan)
        if not hasattr(self, "bench_scans"):
            self.bench_scans = []
        self.bench_scans.append((scan.timestamp_ms, scan.wall_time))
        return command

    loop.Runtime.step = noted_step


def wait_delivered(uno, host_bytes: int, timeout: float = 5.0) -> dict[str, str]:
    """Until the harness has taken `host_bytes` from the pty and put every one on the wire."""
    deadline = time.monotonic() + timeout
    while True:
        faults = uno.get("faults")
        if int(faults["host_bytes"]) >= host_bytes and int(faults["queued"]) == 0:
            lost = {k: faults[k] for k in ("dropped", "silenced", "lost_rx_disabled") if faults[k] != "0"}
            if lost:
                raise BenchError(f"the harness lost host bytes: {lost}")
            return faults
        if time.monotonic() > deadline:
            raise BenchError(
                f"the harness took {faults['host_bytes']} of {host_bytes} host bytes "
                f"({faults['queued']} still queued) within {timeout:g} s"
            )
        time.sleep(0.01)


def delimiters(uno, since: int):
    got = uno.rx_delimiter_times(since)
    if got.first != since:
        raise BenchError(f"the harness kept delimiters from {got.first} on, {since} were wanted")
    return got


# ---- the twin run --------------------------------------------------------------------------


def runtime_samples(devices) -> tuple[dict[str, list[float]], dict]:
    uno, urg, rt = devices["uno"], devices["urg"], devices["runtime"]
    port = rt.firmware
    scans = getattr(rt, "bench_scans", [])
    writes = getattr(port, "bench_writes", [])
    if any(n != 1 for _, _, n, _ in writes):
        raise BenchError("a firmware port write held other than one frame")
    # the runtime opened the pty after the set-up's bytes (handshake, calibration) had gone in
    wait_delivered(uno, uno.host_bytes + port.tx_bytes)
    total = uno.rx_delimiter_times(0).total
    offset = total - len(writes)
    dl = delimiters(uno, max(offset - 1, 0))
    wire = dl.wall_s[1:] if offset > 0 else dl.wall_s
    if len(wire) != len(writes):
        raise BenchError(f"{len(wire)} delimiters for the runtime's {len(writes)} frames")
    if offset > 0 and dl.wall_s[0] >= writes[0][0]:
        raise BenchError("a set-up delimiter came after the runtime's first write: cannot align")
    # the write's return is stamped once this thread has the interpreter again, which can be
    # after the frame is through; its start cannot be
    for k, ((began, _, _, _), arrived) in enumerate(zip(writes, wire)):
        if arrived <= began:
            raise BenchError(
                f"frame {k}: its delimiter ({arrived:.6f}) precedes its write "
                f"({began:.6f}): frames and delimiters are misaligned"
            )
    starts = np.array([w[0] for w in writes])
    returns = np.array([w[1] for w in writes])
    sizes = set()
    sent = getattr(urg, "bench_sent", {})
    timing = rt.stats.timing_s
    if len(scans) != len(timing["total"]):
        raise BenchError(f"{len(scans)} cycles noted, {len(timing['total'])} timed")
    out: dict[str, list[float]] = {key: [] for key, _ in STAGES + (WRITE_CALL,)}
    unmatched = {"scan": 0, "frame": 0}
    for i, (ts, have) in enumerate(scans):
        t0 = have + timing["wait"][i]
        t3 = t0 + timing["estimate"][i] + timing["perceive"][i] + timing["guide"][i]
        t4 = have + timing["total"][i]
        # this cycle's frame: the one write that started between its guide and its send's end
        k = int(np.searchsorted(starts, t3 - 1e-7))
        if not (k < len(starts) and starts[k] <= t4 + 1e-7):
            unmatched["frame"] += 1  # the link was lost: no frame went out
            continue
        if ts not in sent:
            unmatched["scan"] += 1
            continue
        last_byte = sent[ts]
        out["driver"].append(have - last_byte)
        for stage in ("wait", "estimate", "perceive", "guide"):
            out[stage].append(timing[stage][i])
        out["send"].append(starts[k] - t3)
        out["wire"].append(wire[k] - starts[k])
        out["total"].append(wire[k] - last_byte)
        out["write_call"].append(returns[k] - starts[k])
        sizes.add(writes[k][3])
    info = {
        "cycles": len(scans),
        "frames": len(writes),
        "setup_frames": offset,
        "unmatched_cycles": unmatched,
        "cycle_frame_bytes": sorted(sizes),
    }
    return out, info


# ---- the floor -----------------------------------------------------------------------------


def floor_samples(devices, scans: int) -> tuple[dict[str, list[float]], dict]:
    """A bare reader on the fake URG's stream writes a DRIVE-sized frame per scan to the UNO."""
    uno, urg = devices["uno"], devices["urg"]
    start = uno.rx_delimiter_times(0).total
    md = b"MD%04d%04d%02d000" % (FIRST_STEP, LAST_STEP, 1)
    taken = []  # (sensor timestamp ms, reader has it, write started, write returned)
    with serial.Serial(urg.path, 115200, timeout=0.5) as lidar, serial.Serial(uno.pty, 115200, timeout=0) as fw:
        lidar.reset_input_buffer()
        lidar.write(md + b"\n")
        buf = bytearray()
        deadline = time.monotonic() + scans * urg.scan_period + 5.0
        while len(taken) < scans:
            if time.monotonic() > deadline:
                raise BenchError(f"the fake URG streamed {len(taken)} of {scans} scans in time")
            data = lidar.read(max(1, lidar.in_waiting))
            buf += data
            while (end := buf.find(b"\n\n")) >= 0:
                have = time.monotonic()
                block, buf = bytes(buf[:end]), buf[end + 2 :]
                lines = block.split(b"\n")
                if len(lines) < 3 or lines[1][:2] != b"99":
                    continue  # the MD command's own reply
                began = time.monotonic()
                fw.write(DRIVE_FRAME)
                taken.append((decode(lines[2][:4]), have, began, time.monotonic()))
            fw.reset_input_buffer()  # the firmware's telemetry: not what is timed here
        lidar.write(b"QT\n")
    deadline = time.monotonic() + 5.0
    while (got := delimiters(uno, start)).total < start + len(taken):
        if time.monotonic() > deadline:
            raise BenchError(f"{got.total - start} delimiters for the floor's {len(taken)} frames")
        time.sleep(0.01)
    sent = getattr(urg, "bench_sent", {})
    out: dict[str, list[float]] = {"reader": [], "write": [], "wire": [], "total": [], "write_call": []}
    for (ts, have, began, returned), arrived in zip(taken, got.wall_s):
        if arrived <= began:
            raise BenchError("a floor frame's delimiter precedes its write: misaligned")
        if ts not in sent:
            continue
        out["reader"].append(have - sent[ts])
        out["write"].append(began - have)
        out["wire"].append(arrived - began)
        out["total"].append(arrived - sent[ts])
        out["write_call"].append(returned - began)
    return out, {"scans": len(taken)}


# ---- numbers -------------------------------------------------------------------------------


def summary(values: list[float]) -> dict[str, float]:
    if not values:
        return {"n": 0}
    a = np.asarray(values) * 1000.0
    return {
        "n": int(a.size),
        "median_ms": float(np.median(a)),
        "p99_ms": float(np.percentile(a, 99)),
        "min_ms": float(a.min()),
        "max_ms": float(a.max()),
    }


def fmt(s: dict, key: str) -> str:
    return f"{s[key]:.3f}" if s.get("n") else "-"


def table(run: dict, floor: dict) -> list[str]:
    lines = [
        "| stage | n | median ms | p99 ms | floor n | floor median ms | floor p99 ms |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for key, label in STAGES + (WRITE_CALL,):
        r, f = run[key], floor.get(FLOOR_OF.get(key, key))
        if key == WRITE_CALL[0]:
            label = f"({label})"
        floor_cells = f"{f['n']} | {fmt(f, 'median_ms')} | {fmt(f, 'p99_ms')}" if f else "- | - | -"
        lines.append(f"| {label} | {r['n']} | {fmt(r, 'median_ms')} | {fmt(r, 'p99_ms')} | {floor_cells} |")
    return lines


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="single-obstacle", help="packaged scenario or .toml")
    p.add_argument(
        "--max-time", type=float, metavar="S", help="stop each twin run after S wall seconds (default: the scenario's)"
    )
    p.add_argument("--runs", type=int, default=3, metavar="N", help="twin runs whose cycles are pooled (default 3)")
    p.add_argument(
        "--floor-scans",
        type=int,
        default=40,
        metavar="N",
        help="scans timed for the transport floor after each run (default 40, 4 s)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=REPO / "build" / "bench",
        help="folder for latency.txt, latency.json and the runs' output (twin-latency/runN: MCAP log)",
    )
    args = p.parse_args()
    if args.max_time is not None and not (math.isfinite(args.max_time) and args.max_time > 0):
        p.error(f"--max-time must be a positive number of seconds, got {args.max_time}")
    if not 1 <= args.runs <= 100:
        p.error(f"--runs must be in 1..100, got {args.runs}")
    if not 10 <= args.floor_scans <= 10000:
        p.error(f"--floor-scans must be in 10..10000, got {args.floor_scans}")
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        p.error(str(exc))
    run_dir = args.out / "twin-latency"

    out_lines: list[str] = []

    def say(line: str = "") -> None:
        print(line, flush=True)
        out_lines.append(line)

    load0 = os.getloadavg()
    say(
        f"twin latency: scenario {scenario.name}, {args.runs} run(s) paced to the wall clock; "
        f"{os.cpu_count()} CPUs, load average at start {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}"
    )
    probe_scan_writes()
    probe_firmware_writes()
    probe_cycles()
    t_start = time.monotonic()
    pooled: dict[str, list[float]] = {}
    pooled_floor: dict[str, list[float]] = {}
    runs = []
    for n in range(args.runs):
        measured: dict = {}

        def before_close(devices):
            measured["run"], measured["run_info"] = runtime_samples(devices)
            measured["floor"], measured["floor_info"] = floor_samples(devices, args.floor_scans)
            measured["late"] = lateness(devices["urg"])

        result, rt = run_twin(
            scenario, run_dir / f"run{n + 1}", max_time=args.max_time, realtime=True, before_close=before_close
        )
        if "floor" not in measured:
            raise BenchError("the twin ended before its measurements were taken")
        info = measured["run_info"]
        other = info["frames"] - rt.stats.drives - rt.stats.stops
        say(
            f"run {n + 1}: {result.outcome} after {result.summary()['simulated_time_s']:.1f} s, "
            f"{info['cycles']} cycles, {info['frames']} frames from the runtime ({rt.stats.drives} "
            f"DRIVE, {rt.stats.stops} STOP, {other} handshake and set-up), "
            f"{sum(info['unmatched_cycles'].values())} cycles unmatched, cycle frames of "
            f"{'/'.join(map(str, info['cycle_frame_bytes']))} bytes; floor "
            f"{measured['floor_info']['scans']} scans, {len(DRIVE_FRAME)}-byte frames"
        )
        for key, values in measured["run"].items():
            pooled.setdefault(key, []).extend(values)
        pooled.setdefault("sent_log_late", []).extend(measured["late"])
        for key, values in measured["floor"].items():
            pooled_floor.setdefault(key, []).extend(values)
        runs.append(
            {
                "outcome": result.outcome,
                **info,
                "floor_scans": measured["floor_info"]["scans"],
                "events": [[e.kind, e.detail] for e in rt.events],
            }
        )
    wall_s = time.monotonic() - t_start
    load1 = os.getloadavg()

    # the stages partition each cycle's total (a check on the arithmetic, not a measurement)
    parts = sum(np.asarray(pooled[key]) for key, _ in STAGES[:-1])
    if not np.allclose(parts, pooled["total"], atol=1e-6):
        raise BenchError("the stages do not add up to the total")
    run = {key: summary(pooled[key]) for key, _ in STAGES + (WRITE_CALL,)}
    floor = {key: summary(v) for key, v in pooled_floor.items()}
    say(f"load average at end {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}, {wall_s:.0f} s in all")
    say()
    for line in table(run, floor):
        say(line)
    say()
    say(
        "floor: a bare reader on the same fake URG writes a DRIVE-sized frame to the same virtual UNO"
        " as soon as a scan's end is in; its rows: the scan's end read, reader -> write starts, the"
        " write -> its last byte into the UART, and the total"
    )
    late = summary(pooled["sent_log_late"])
    say()
    say(
        f"scan times: stamped as the fake URG's write of the scan starts; its own sent_log stamp "
        f"(after the write returns) is later by median {late['median_ms']:.3f} ms, p99 "
        f"{late['p99_ms']:.3f} ms, max {late['max_ms']:.3f} ms (n {late['n']})"
    )
    say()
    rt_total, fl_total = run["total"], floor["total"]
    if rt_total["n"] and fl_total["n"]:
        say(
            f"runtime total median {rt_total['median_ms']:.3f} ms against a transport floor of "
            f"{fl_total['median_ms']:.3f} ms: the runtime adds {rt_total['median_ms'] - fl_total['median_ms']:.3f} ms "
            f"(p99 {rt_total['p99_ms']:.3f} ms against {fl_total['p99_ms']:.3f} ms)"
        )

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "latency.txt").write_text("\n".join(out_lines) + "\n")
    doc = {
        "scenario": scenario.name,
        "runs": runs,
        "wall_s": wall_s,
        "cpus": os.cpu_count(),
        "load_average_start": load0,
        "load_average_end": load1,
        "python": platform.python_version(),
        "stages": {key: {"label": label, **run[key]} for key, label in STAGES + (WRITE_CALL,)},
        "floor": floor,
        "sent_log_late": late,
        "samples_ms": {
            "run": {k: [round(v * 1000.0, 4) for v in vals] for k, vals in pooled.items()},
            "floor": {k: [round(v * 1000.0, 4) for v in vals] for k, vals in pooled_floor.items()},
        },
    }
    (args.out / "latency.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(f"numbers: {args.out / 'latency.txt'}, {args.out / 'latency.json'}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (BenchError, VunoError) as exc:
        print(f"twin_latency: {exc}", file=sys.stderr)
        sys.exit(1)
