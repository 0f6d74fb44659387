"""Reference guidance: the same formulas as curlnav.guidance, one Python loop iteration per hit.

The benchmark's baseline and the tests' second opinion: written for clarity, not speed, from
docs/algorithm.md rather than from the vectorized code, so the two can disagree when one is wrong.
"""

from __future__ import annotations

import math

from curlnav.geometry import wrap_angle
from curlnav.guidance import GuidanceConfig


class LoopGuidance:
    """Per-hit loop version of CurlGuidance.step (same state: mode and dense sign)."""

    def __init__(self, config: GuidanceConfig | None = None):
        self.config = config or GuidanceConfig()
        self.mode = "sparse"
        self.dense_sign = 0.0
        self.last_gap = math.inf  # the passage width the last step measured, m

    def step(self, position, heading, velocity, target, hard_hits, soft_hits=()):
        cfg = self.config
        sigma2 = cfg.sigma2_effective
        x0, y0 = float(position[0]), float(position[1])
        vx, vy = float(velocity[0]), float(velocity[1])
        xt, yt = float(target[0]), float(target[1])
        hits = [(float(x), float(y), cfg.h0) for x, y in hard_hits]
        hits += [(float(x), float(y), cfg.s0) for x, y in (soft_hits if soft_hits is not None else ())]

        distance = math.hypot(xt - x0, yt - y0)
        if distance > 0.0:
            tx, ty = (xt - x0) / distance, (yt - y0) / distance
            gx, gy = cfg.t0 * tx, cfg.t0 * ty
        else:
            tx, ty = math.cos(heading), math.sin(heading)
            gx = gy = 0.0
        if math.hypot(vx, vy) < cfg.standstill_speed:
            mx, my = math.cos(heading), math.sin(heading)
        else:
            mx, my = vx, vy

        # Geometry of every hit relative to the robot and the robot-to-target line.
        rel = []
        for xi, yi, k in hits:
            dx, dy = xi - x0, yi - y0
            along = tx * dx + ty * dy  # distance along the line
            side = tx * dy - ty * dx  # signed distance from the line, left positive
            rel.append((dx, dy, along, side, k, mx * dx + my * dy > 0.0))

        # Mode switch with hysteresis.
        previous = self.mode
        width = cfg.pass_width_effective if self.mode == "sparse" else cfg.exit_width
        gap = self._gap(rel, width, distance)
        self.last_gap = gap
        if self.mode == "sparse" and gap < cfg.pass_width_effective:
            self.mode = "dense"
            self.dense_sign = self._first_sign(rel, sigma2, tx, ty, mx, my)
        elif self.mode == "dense" and gap > cfg.exit_width:
            self.mode = "sparse"
            self.dense_sign = 0.0

        factors = []
        for dx, dy, along, side, k, ahead in rel:
            if not ahead:
                d = 0.0
            elif self.mode == "dense":
                d = self.dense_sign
            else:
                d = math.copysign(1.0, side)  # -0.0 counts as the right side
            factors.append(d)
            fade = math.exp(-(dx * dx + dy * dy) / sigma2)
            gx += k * d * dy * fade
            gy += k * d * -dx * fade

        n = len(hard_hits)
        theta = math.atan2(gy, gx) if (gx, gy) != (0.0, 0.0) else wrap_angle(heading)
        return {
            "field": (gx, gy),
            "theta_target": theta,
            "mode": self.mode,
            "d_hard": factors[:n],
            "d_soft": factors[n:],
            "mode_switched": self.mode != previous,
        }

    @staticmethod
    def _gap(rel, width, distance):
        half = distance / 2.0
        band = [r for r in rel if abs(r[3]) <= width and abs(r[2] - half) <= half]
        lefts = [r for r in band if math.copysign(1.0, r[3]) > 0.0]
        rights = [r for r in band if math.copysign(1.0, r[3]) < 0.0]
        if not lefts or not rights:
            return math.inf
        ref_left = lefts[0]
        for r in lefts:
            if r[3] < ref_left[3]:
                ref_left = r
        ref_right = rights[0]
        for r in rights:
            if r[3] > ref_right[3]:
                ref_right = r
        best = math.inf
        for ref, others in ((ref_left, rights), (ref_right, lefts)):
            for r in others:
                best = min(best, math.hypot(r[0] - ref[0], r[1] - ref[1]))
        return best

    @staticmethod
    def _first_sign(rel, sigma2, tx, ty, mx, my):
        vote = total = 0.0
        for dx, dy, along, side, k, ahead in rel:
            if ahead:
                r2 = dx * dx + dy * dy
                strength = k * math.sqrt(r2) * math.exp(-r2 / sigma2)
                total += strength
                vote += math.copysign(strength, side)
        if abs(vote) > 1e-9 * total:
            return 1.0 if vote > 0.0 else -1.0
        return -1.0 if tx * my - ty * mx > 0.0 else 1.0
