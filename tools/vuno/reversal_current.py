"""Peak armature current of a full reversal (full forward at steady speed -> full reverse) in
the virtual UNO's motor model, for slew limits from none to 2 permille/ms: a braked zero first,
then the reverse PWM rising at the limit. Current as a fraction of stall current (supply / R):
the applied voltage less the back-EMF (wheel speed over the branch's gain).

The numbers are read from plant_defaults() in tools/vuno/plant.c (the left motor), so the table
follows the model. Usage: python tools/vuno/reversal_current.py"""

from __future__ import annotations

import math
import re
from pathlib import Path

PLANT_C = Path(__file__).with_name("plant.c")


def plant_numbers() -> dict[str, float]:
    src = PLANT_C.read_text()
    out: dict[str, float] = {}
    for branch in ("fwd", "rev"):
        m = re.search(
            r"p->m\[0\]\.%s = \(struct plant_branch\)\{\.gain_rps_per_v = ([0-9.]+), "
            r"\.deadband_v = ([0-9.]+)\}" % branch,
            src,
        )
        out[f"gain_{branch}"], out[f"deadband_{branch}"] = float(m.group(1)), float(m.group(2))
    for key, pat in (
        ("gamma", r"p->m\[0\]\.gamma = ([0-9.]+);"),
        ("gamma_brake", r"p->gamma_brake = ([0-9.]+);"),
        ("supply_v", r"p->supply_v = ([0-9.]+);"),
    ):
        out[key] = float(re.search(pat, src).group(1))
    return out


def peak_current(p: dict[str, float], ramp_per_ms: int, dt: float = 1e-4) -> float:
    def steady(v: float) -> float:
        if v >= 0:
            return p["gain_fwd"] * max(0.0, v - p["deadband_fwd"])
        return -p["gain_rev"] * max(0.0, -v - p["deadband_rev"])

    vs = p["supply_v"]
    w = steady(vs)
    peak = 0.0
    for k in range(int(0.6 / dt)):
        t_ms = k * dt * 1000
        # the firmware's steps: a braked zero when the reversal arrives, then +ramp each ms
        u = 1.0 if ramp_per_ms >= 1000 else min(1.0, ramp_per_ms * (math.floor(t_ms) + 1) / 1000)
        if ramp_per_ms < 1000 and t_ms < 1.0 and k == 0:
            u = 0.0
        v = -vs * u
        emf = w / (p["gain_fwd"] if w >= 0 else p["gain_rev"])
        peak = max(peak, abs(v - emf) / vs)
        gamma, target = (p["gamma"], steady(v)) if u > 0 else (p["gamma_brake"], 0.0)
        w = target + (w - target) * math.exp(-gamma * dt)
    return peak


def main() -> None:
    p = plant_numbers()
    print(
        f"plant (left motor): supply {p['supply_v']} V, driven time constant "
        f"{1000 / p['gamma']:.0f} ms, full-speed back-EMF "
        f"{(p['supply_v'] - p['deadband_fwd']) / p['supply_v']:.2f} of the supply"
    )
    print("ramp_pwm_per_ms  0->full_ms  peak_current_x_stall")
    for r in (1000, 100, 50, 20, 10, 5, 2):
        print(f"{r:15d}  {1000 / r:10.0f}  {peak_current(p, r):20.2f}")


if __name__ == "__main__":
    main()
