"""Recorded URG-04LX logs with wheel odometry, in the layout of the Mines ParisTech exp1.dat.

One scan per line, whitespace-separated: token 0 the time in microseconds, tokens 2 and 3 the
left and right wheel encoder counts, tokens 24..705 the 682 ranges (steps 44..725) in mm, error
codes below 20 kept as recorded.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from curlnav.drivers.urg04lx import FIRST_STEP, LAST_STEP, step_angle

N_STEPS = LAST_STEP - FIRST_STEP + 1  # 682 measured steps
FIRST_RANGE_TOKEN = 24


class UrgLog:
    def __init__(self, path: str | Path):
        self.path = Path(path)
        times, left, right, scans = [], [], [], []
        try:
            fh = open(self.path, encoding="ascii")
        except OSError as exc:
            raise ValueError(f"{self.path}: cannot read the URG log: {exc.strerror}") from exc
        with fh:
            for lineno, line in enumerate(fh, 1):
                tokens = line.split()
                if not tokens:
                    continue
                if len(tokens) < FIRST_RANGE_TOKEN + N_STEPS:
                    raise ValueError(
                        f"{self.path}:{lineno}: {len(tokens)} tokens, a scan line needs "
                        f"at least {FIRST_RANGE_TOKEN + N_STEPS}"
                    )
                try:
                    times.append(int(tokens[0]))
                    left.append(int(tokens[2]))
                    right.append(int(tokens[3]))
                    scans.append([int(float(v)) for v in tokens[FIRST_RANGE_TOKEN : FIRST_RANGE_TOKEN + N_STEPS]])
                except ValueError as exc:
                    raise ValueError(f"{self.path}:{lineno}: {exc}") from exc
        if not scans:
            raise ValueError(f"{self.path}: no scans")
        self.time_s = np.array(times, dtype=np.int64) / 1e6
        self.left_ticks = np.array(left, dtype=np.int64)
        self.right_ticks = np.array(right, dtype=np.int64)
        self.ranges_mm = np.array(scans, dtype=np.int32)
        if self.ranges_mm.min() < 0:
            raise ValueError(f"{self.path}: negative range values")
        self.angles = step_angle(np.arange(FIRST_STEP, LAST_STEP + 1))

    def __len__(self) -> int:
        return len(self.ranges_mm)
