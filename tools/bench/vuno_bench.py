#!/usr/bin/env python3
"""Firmware measurements in the virtual UNO (simavr's cycle counter), printed and saved as JSON.

    .venv/bin/python tools/bench/vuno_bench.py [--out build/bench/firmware.json] [--frames N]

- frame-end-to-PWM latency: cycles from the end of a DRIVE frame's last byte on the wire to
  both OCR1A and OCR1B holding the new duty (median, p99, max; target max <= 1600 cycles), on a
  quiet line (telemetry off, wheels still) as the baseline and under load (telemetry every 10 ms, the shortest period,
  both encoders at speed), with the frames landing at random phases of the 1 kHz tick;
- main-loop idle fraction (from the wdr once per pass; see tools/vuno/README.md), idle firmware
  as the baseline against normal operation (DRIVE at 50 Hz, telemetry at 20 ms, wheels turning);
- cycles per ISR (count, mean, max) under load;
- achieved telemetry rate for several configured periods, with STATUS.tx_dropped;
- the emulator's speed relative to real time, idle and under load;
- frame-end-to-PWM latency at each offered baud rate (`--baud-firmware BAUD=ELF`, the builds
  of `make firmware-baud`), quiet line, against the default 115200 build in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import random
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "host"))

from curlnav.protocol import Drive, SetConfig  # noqa: E402
from curlnav.sim.vuno import F_CPU_HZ, FirmwareLink, VirtualUno, firmware_path, q15  # noqa: E402

TARGET_CYCLES = 1600


def boot(firmware: Path, seed: int) -> tuple[VirtualUno, FirmwareLink]:
    uno = VirtualUno(firmware, seed=seed)
    link = FirmwareLink(uno)
    link.step(20)
    link.hello()
    return uno, link


def set_telemetry(link: FirmwareLink, period_ms: int, ramp_pwm_per_ms: int | None = None) -> None:
    cfg = link.config()
    fields = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    if ramp_pwm_per_ms is not None:
        fields["ramp_pwm_per_ms"] = ramp_pwm_per_ms
    link.expect_ack(SetConfig(**{**fields, "telemetry_period_ms": period_ms}))


def numbers(reply: dict[str, str], *keys: str) -> dict[str, float]:
    return {k: float(reply[k]) for k in keys}


def measure_latency(firmware: Path, frames: int, loaded: bool, seed: int) -> dict:
    """DRIVEs with a new duty on both wheels each time, arriving at random phases."""
    rng = random.Random(seed)
    uno, link = boot(firmware, seed)
    try:
        # the slew limit at 1000 permille/ms: every frame's new duty reaches the registers in
        # the frame's own step (at the default 10, a frame that asks for the duty the ramp has
        # just reached changes nothing); the path the frame takes is the same code at any rate
        set_telemetry(link, 10 if loaded else 0, ramp_pwm_per_ms=1000)
        base = 0.8 if loaded else 0.0
        for _ in range(2):  # within the 500 ms TTL ceiling
            link.send(Drive(q15(base), q15(-base), 300))
            link.step(250)  # wheels up to speed (or still)
        uno.command("stats reset")
        wall0 = time.perf_counter()
        for k in range(frames):
            # a small new duty each time; loaded: around 80 % of full speed, so the wheels keep
            # their speed and the encoders keep interrupting
            delta = 0.01 + 0.04 * (k % 5) / 4
            u = base + delta if k % 2 else base - delta if loaded else delta
            link.send(Drive(q15(u), q15(-u), 60000))
            # 2..6 ms between frames, in whole cycles: every phase of the tick and the main loop
            uno.step_cycles(rng.randrange(2 * F_CPU_HZ // 1000, 6 * F_CPU_HZ // 1000))
        wall = time.perf_counter() - wall0
        lat = uno.get("latency")
        isr = uno.get("isr")
        load = uno.get("load")
        cycles = uno.command("cycles")
        link.step(1)
        status = link.status()
    finally:
        uno.close()
    if int(lat["n"]) != frames:
        raise SystemExit(f"latency: {lat['n']} of {frames} DRIVE frames changed the PWM registers ({lat['_line']})")
    return {
        "frames": frames,
        "telemetry_period_ms": 10 if loaded else 0,
        "wheels": "turning, both encoders interrupting" if loaded else "still",
        "latency_cycles": numbers(lat, "min", "median", "mean", "p99", "max"),
        "first_register_cycles": numbers(lat, "first_median", "first_max"),
        "latency_us_max": float(lat["max"]) / (F_CPU_HZ / 1e6),
        "isr": parse_isr(isr),
        "idle_fraction": float(load["idle_fraction"]),
        "emulator_speed_x_realtime": float(cycles["speed"]),
        "wall_s": wall,
        "status": dataclasses.asdict(status),
    }


def parse_isr(reply: dict[str, str]) -> dict[str, dict[str, float]]:
    out = {}
    for name, value in reply.items():
        if name.startswith("_") or name == "total_cycles":
            continue
        count, mean, worst = value.split("/")
        out[name] = {"count": int(count), "mean_cycles": float(mean), "max_cycles": int(worst)}
    return out


def measure_idle(firmware: Path, seed: int) -> dict:
    """Two seconds idle (no commands), then two seconds of normal driving."""
    uno, link = boot(firmware, seed)
    out = {}
    try:
        link.step(100)
        uno.command("stats reset")
        link.step(2000)
        out["idle"] = {
            **numbers(uno.get("load"), "idle_fraction", "isr_fraction", "min_pass", "mean_pass"),
            "emulator_speed_x_realtime": float(uno.command("cycles")["speed"]),
        }
        rng = random.Random(seed)
        uno.command("stats reset")
        for _ in range(100):  # DRIVE at 50 Hz, default telemetry (20 ms)
            link.send(Drive(q15(rng.uniform(0.3, 1)), q15(rng.uniform(-1, -0.3)), 500))
            link.step(20)
        out["driving"] = {
            **numbers(uno.get("load"), "idle_fraction", "isr_fraction", "min_pass", "mean_pass"),
            "emulator_speed_x_realtime": float(uno.command("cycles")["speed"]),
            "isr": parse_isr(uno.get("isr")),
        }
    finally:
        uno.close()
    return out


def measure_telemetry(firmware: Path, seed: int, periods: tuple[int, ...]) -> list[dict]:
    rows = []
    for period in periods:
        uno, link = boot(firmware, seed)
        try:
            set_telemetry(link, period)
            link.step(50)
            start = len(link.telemetry)
            link.step(2000)
            got = len(link.telemetry) - start
            status = link.status()
        finally:
            uno.close()
        rows.append(
            {
                "period_ms": period,
                "configured_hz": 1000.0 / period,
                "achieved_hz": got / 2.0,
                "tx_dropped": status.tx_dropped,
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--firmware", type=Path, default=firmware_path())
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "bench" / "firmware.json")
    ap.add_argument("--frames", type=int, default=1000, help="DRIVE frames per latency run")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--baud-firmware",
        action="append",
        default=[],
        metavar="BAUD=ELF",
        help="also measure the quiet latency of this build (UART at BAUD)",
    )
    ap.add_argument("--baud-frames", type=int, default=300, help="DRIVE frames per baud run")
    args = ap.parse_args(argv)
    bauds = []
    for spec in args.baud_firmware:
        baud, _, elf = spec.partition("=")
        if not baud.isdigit() or not elf:
            ap.error(f"--baud-firmware {spec!r}: expected BAUD=ELF, e.g. 250000=build/x.elf")
        if not Path(elf).is_file():
            ap.error(f"--baud-firmware {spec!r}: {elf} not found (make firmware-baud)")
        bauds.append((int(baud), Path(elf)))
    if args.frames < 10:
        ap.error(f"--frames must be at least 10, got {args.frames}")
    if not args.firmware.is_file():
        ap.error(f"firmware {args.firmware} not found (make firmware)")

    quiet = measure_latency(args.firmware, args.frames, loaded=False, seed=args.seed)
    loaded = measure_latency(args.firmware, args.frames, loaded=True, seed=args.seed + 1)
    idle = measure_idle(args.firmware, args.seed)
    telemetry = measure_telemetry(args.firmware, args.seed, (100, 50, 20, 10))
    per_baud = [{"baud": 115200, "firmware": str(args.firmware), **quiet["latency_cycles"]}]
    for baud, elf in bauds:
        run = measure_latency(elf, args.baud_frames, loaded=False, seed=args.seed + 2)
        per_baud.append({"baud": baud, "firmware": str(elf), **run["latency_cycles"]})
    worst = max([quiet["latency_cycles"]["max"], loaded["latency_cycles"]["max"]] + [row["max"] for row in per_baud])
    result = {
        "firmware": str(args.firmware),
        "host": platform.node(),
        "python": platform.python_version(),
        "target_latency_cycles": TARGET_CYCLES,
        "latency_target_met": worst <= TARGET_CYCLES,
        "latency_quiet": quiet,
        "latency_loaded": loaded,
        "main_loop": idle,
        "telemetry": telemetry,
        "latency_by_baud": per_baud,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")

    shown = os.path.relpath(args.firmware) if args.firmware.is_absolute() else args.firmware
    print(f"firmware {shown} in the virtual UNO (ATmega328P at 16 MHz, simavr cycles)")
    print("frame end -> PWM registers (cycles; 16 cycles = 1 us):")
    for name, run in (("quiet line (baseline)", quiet), ("loaded", loaded)):
        c = run["latency_cycles"]
        f = run["first_register_cycles"]
        print(
            f"  {name:<22} n={run['frames']:<5} median {c['median']:7.0f}  p99 {c['p99']:7.0f}"
            f"  max {c['max']:7.0f}  ({run['latency_us_max']:.1f} us); first of the two "
            f"registers: median {f['first_median']:.0f}, max {f['first_max']:.0f}"
        )
    if len(per_baud) > 1:
        print("frame end -> PWM by UART baud rate (quiet line, cycles):")
        for row in per_baud:
            verdict = "met" if row["max"] <= TARGET_CYCLES else "NOT MET"
            print(
                f"  {row['baud']:>7} baud  median {row['median']:7.0f}  p99 {row['p99']:7.0f}"
                f"  max {row['max']:7.0f}  target {TARGET_CYCLES}: {verdict}"
            )
    print(f"  worst {worst:.0f} cycles vs target {TARGET_CYCLES}: {'met' if worst <= TARGET_CYCLES else 'NOT MET'}")
    print("main-loop idle fraction (wdr per pass):")
    for name in ("idle", "driving"):
        m = idle[name]
        print(
            f"  {name:<22} idle {m['idle_fraction']:.3f}  in ISRs {m['isr_fraction']:.4f}  "
            f"pass {m['min_pass']:.0f}..{m['mean_pass']:.0f} cycles  "
            f"emulator {m['emulator_speed_x_realtime']:.2f}x real time"
        )
    print("ISR cycles under load (count, mean, max):")
    for name, v in sorted(loaded["isr"].items()):
        print(f"  {name:<14} {v['count']:7d} {v['mean_cycles']:8.1f} {v['max_cycles']:6d}")
    print("telemetry rate (2 s simulated):")
    for row in telemetry:
        print(
            f"  period {row['period_ms']:3d} ms: configured {row['configured_hz']:6.1f} Hz, "
            f"achieved {row['achieved_hz']:6.1f} Hz, tx_dropped {row['tx_dropped']}"
        )
    print(
        f"emulator speed: {quiet['emulator_speed_x_realtime']:.2f}x real time quiet, "
        f"{loaded['emulator_speed_x_realtime']:.2f}x loaded"
    )
    print(f"saved {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
