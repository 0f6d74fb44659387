"""A fake Hokuyo URG-04LX on a pty: answers SCIP 2.0 byte for byte and streams MD/MS scans.

Scans come from a source: `LogReplay` (a recorded log such as the Mines exp1.dat) or
`RaycastSource` (any callable pose -> ranges in metres, e.g. the simulator's LIDAR).
Faults: bad_checksum, truncated, error_status, garbage, unplug_mid_scan, laser_malfunction;
`silent = True` mutes the device; `unplug()`/`replug()` pull and reconnect the cable.
"""

from __future__ import annotations

import math
import random
import time
from collections import deque
from collections.abc import Callable

import numpy as np

from curlnav.drivers.fakes.pty import PtyDevice
from curlnav.drivers.urg04lx import (
    FIRST_STEP,
    LAST_STEP,
    MAX_STEP,
    RANGE_MAX_MM,
    TIMESTAMP_WRAP_MS,
    checksum,
    data_lines,
    encode,
    encode_ranges,
    status_line,
)
from curlnav.drivers.urglog import N_STEPS, UrgLog

ScanSource = Callable[[int, float], np.ndarray]  # (scan index, seconds since start) -> 682 ranges in mm


class LogReplay(UrgLog):
    """The scans of a recorded log (see `curlnav.drivers.urglog`), served in a loop."""

    def __call__(self, index: int, t: float) -> np.ndarray:
        return self.ranges_mm[index % len(self)]


class RaycastSource:
    """Scans ray-cast by any `ranges_fn(pose) -> ranges in metres` at the pose `pose_fn(t)`.

    Ranges beyond DMAX or without an echo (inf/nan) become 0, which the URG-04LX reports for
    "no object within range" (its error code 0); ranges are rounded to millimetres.
    """

    def __init__(self, ranges_fn: Callable, pose_fn: Callable[[float], object]):
        self.ranges_fn = ranges_fn
        self.pose_fn = pose_fn

    def __call__(self, index: int, t: float) -> np.ndarray:
        r = np.asarray(self.ranges_fn(self.pose_fn(t)), dtype=float)
        if r.shape != (N_STEPS,):
            raise ValueError(f"ranges_fn returned shape {r.shape}, the URG-04LX has {N_STEPS} steps")
        mm = np.where(np.isfinite(r), np.rint(r * 1000.0), 0.0)
        mm = np.where((mm > RANGE_MAX_MM) | (mm < 0), 0.0, mm)
        return mm.astype(np.int32)


#: a scan is due when the clock is within this of its time (a simulated clock's float steps)
DUE_TOLERANCE_S = 1e-6


class FakeUrg04lx(PtyDevice):
    FAULTS = frozenset({"bad_checksum", "truncated", "error_status", "garbage", "unplug_mid_scan", "laser_malfunction"})

    def __init__(
        self,
        source: ScanSource,
        scan_period: float = 0.1,
        timestamp_start_ms: int = 0,
        scip2_at_power_on: bool = False,
        name: str = "urg",
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__(name)
        self.clock = clock  # the sensor's time; a simulation passes its own
        # (sensor timestamp ms, time.monotonic() when the scan's last byte was written): what a
        # latency measurement matches the driver's scans against
        self.sent_log: deque[tuple[int, float]] = deque(maxlen=4096)
        self.source = source
        self.scan_period = scan_period
        self.timestamp_start_ms = timestamp_start_ms
        self.scip2_at_power_on = scip2_at_power_on
        self.scans_sent = 0
        self.commands: list[bytes] = []
        self.reset()

    def reset(self) -> None:
        self._rx = bytearray()
        self.scip2 = self.scip2_at_power_on
        self.laser = False
        self._stream: list | None = None
        self._t0 = self.clock()
        self._next_scan = 0.0

    # -- time --------------------------------------------------------------------------------------
    def timestamp_ms(self) -> int:
        return int(self.timestamp_start_ms + (self.clock() - self._t0) * 1000.0) % TIMESTAMP_WRAP_MS

    # -- commands ----------------------------------------------------------------------------------
    def on_receive(self, data: bytes) -> None:
        self._rx += data
        while b"\n" in self._rx:
            raw, _, rest = self._rx.partition(b"\n")
            self._rx = bytearray(rest)
            line = bytes(raw).rstrip(b"\r")
            if line:
                self.commands.append(line)
                self._command(line)

    def _reply(self, echo: bytes, status: bytes, body: bytes = b"") -> None:
        self.send(echo + b"\n" + status_line(status) + body + b"\n")

    def _command(self, line: bytes) -> None:
        if line == b"SCIP2.0":
            if self.scip2:
                self._reply(line, b"0E")
            else:
                self.scip2 = True
                self.send(b"SCIP2.0\n0\n\n")  # SCIP 1.1 status: one character, no checksum
            return
        if not self.scip2:
            return  # SCIP 1.1 commands are out of scope: stay quiet as to an unknown 1.1 command
        head = line[:2]
        if head == b"VV":
            self._reply(
                line,
                b"00",
                self._info(
                    [
                        "VEND:Hokuyo Automatic Co.,Ltd.",
                        "PROD:SOKUIKI Sensor URG-04LX",
                        "FIRM:3.4.03(fake)",
                        "PROT:SCIP 2.0",
                        "SERI:H0000001",
                    ]
                ),
            )
        elif head == b"PP":
            self._reply(
                line,
                b"00",
                self._info(
                    [
                        "MODL:URG-04LX(Hokuyo Automatic Co.,Ltd.)",
                        "DMIN:20",
                        "DMAX:5600",
                        "ARES:1024",
                        "AMIN:44",
                        "AMAX:725",
                        "AFRT:384",
                        "SCAN:600",
                    ]
                ),
            )
        elif head == b"II":
            self._reply(
                line,
                b"00",
                self._info(
                    [
                        "MODL:URG-04LX(Hokuyo Automatic Co.,Ltd.)",
                        f"LASR:{'ON' if self.laser else 'OFF'}",
                        "SCSP:Initial(600[rpm])",
                        f"MESM:{'Measuring' if self._stream else 'Idle'}",
                        "SBPS:USB only",
                        f"TIME:{self.timestamp_ms():06X}",
                        "STAT:Sensor works well.",
                    ]
                ),
            )
        elif head == b"BM":
            if self.take_fault("laser_malfunction"):
                self._reply(line, b"01")
            elif self.laser:
                self._reply(line, b"02")
            else:
                self.laser = True
                self._reply(line, b"00")
        elif head in (b"QT", b"RS"):
            self._stream = None
            self.laser = False
            if head == b"RS":
                self._t0 = self.clock()
                self.timestamp_start_ms = 0
            self._reply(line, b"00")
        elif head in (b"MD", b"MS"):
            self._start_stream(line)
        elif head in (b"GD", b"GS"):
            self._one_shot(line)
        else:
            self._reply(line, b"0E")

    @staticmethod
    def _info(lines: list[str]) -> bytes:
        out = bytearray()
        for text in lines:
            raw = text.encode("ascii")
            out += raw + b";" + bytes([checksum(raw)]) + b"\n"
        return bytes(out)

    @staticmethod
    def _parse_range(line: bytes, with_scans: bool) -> tuple[bytes, tuple | None]:
        """(status, (first, last, cluster, interval, scans)) as the sensor checks them."""
        fields = [(2, 6, b"01"), (6, 10, b"02"), (10, 12, b"03")]
        if with_scans:
            fields += [(12, 13, b"06"), (13, 15, b"07")]
        if len(line) < fields[-1][1]:
            return b"0C", None
        values = []
        for a, b, bad in fields:
            chunk = line[a:b]
            if not chunk.isdigit():
                return bad, None
            values.append(int(chunk))
        first, last = values[0], values[1]
        if last > MAX_STEP:
            return b"04", None
        if last < first:
            return b"05", None
        values[2] = max(values[2], 1)
        return b"00", tuple(values) + ((0, 0) if not with_scans else ())

    def _start_stream(self, line: bytes) -> None:
        status, p = self._parse_range(line, with_scans=True)
        self._reply(line, status)
        if p is None:  # (exactly when the status is not 00)
            return
        first, last, cluster, interval, scans = p
        del interval  # the fake sends every scan; a real sensor skips `interval` scans between sends
        self.laser = True
        width = 3 if line[:2] == b"MD" else 2
        self._stream = [line[:13], first, last, cluster, width, scans, 0]  # remaining scans, 0 = until QT
        self._next_scan = self.clock() + self.scan_period  # the first scan after one revolution

    def _one_shot(self, line: bytes) -> None:
        status, p = self._parse_range(line, with_scans=False)
        if status == b"00" and not self.laser:
            status = b"10"
        if status != b"00" or p is None:
            self._reply(line, status)
            return
        first, last, cluster = p[:3]
        width = 3 if line[:2] == b"GD" else 2
        self.send(line + b"\n" + status_line(b"00") + self._scan_body(first, last, cluster, width) + b"\n")
        self.scans_sent += 1

    # -- scans -------------------------------------------------------------------------------------
    def _values(self, first: int, last: int, cluster: int, width: int) -> np.ndarray:
        full = np.zeros(MAX_STEP + 1, dtype=np.int64)  # dead zone outside AMIN..AMAX: no reading
        full[FIRST_STEP : LAST_STEP + 1] = self.source(self.scans_sent, self.clock() - self._t0)
        v = full[first : last + 1]
        n = math.ceil(len(v) / cluster)
        padded = np.concatenate([v, np.full(n * cluster - len(v), v[-1])]).reshape(n, cluster)
        # A cluster reports its smallest valid distance, or an error code if it has none.
        valid = np.where(padded >= 20, padded, np.iinfo(np.int64).max)
        out = np.where((padded >= 20).any(axis=1), valid.min(axis=1), padded.max(axis=1))
        if width == 2:
            out = np.minimum(out, (1 << 12) - 1)
        return out

    def _scan_body(self, first: int, last: int, cluster: int, width: int) -> bytes:
        self._last_ts = self.timestamp_ms()
        ts = encode(self._last_ts, 4)
        ts_line = ts + bytes([checksum(ts)]) + b"\n"
        return ts_line + data_lines(encode_ranges(self._values(first, last, cluster, width), width))

    def next_scan_at(self) -> float | None:
        """When the stream sends its next scan (on `clock`), None when not streaming."""
        stream = self._stream
        return None if stream is None else self._next_scan

    def on_tick(self, now: float) -> None:
        now = self.clock()
        if self._stream is None or now + DUE_TOLERANCE_S < self._next_scan:
            return
        self._next_scan += self.scan_period
        if self._next_scan < now:  # fell behind (host not reading): do not burst
            self._next_scan = now + self.scan_period
        head, first, last, cluster, width, scans, sent = self._stream
        remaining = 0 if scans == 0 else scans - sent - 1
        echo = head + b"%02d" % remaining + b"\n"
        if self.take_fault("garbage"):
            rnd = random.Random(self.scans_sent)
            self.send(bytes(rnd.randrange(256) for _ in range(97)) + b"\n" + b"MD garbage\n\n")
        if self.take_fault("error_status"):
            self.send(echo + status_line(b"50") + b"\n")  # hardware trouble: the sensor stops
            self._stream = None
            self.laser = False
            return
        body = self._scan_body(first, last, cluster, width)
        lines = body.split(b"\n")[:-1]
        if self.take_fault("bad_checksum"):
            i = len(lines) // 2
            bad = lines[i][:-1] + bytes([((lines[i][-1] - 0x30 + 1) & 0x3F) + 0x30])
            lines[i] = bad
        if self.take_fault("truncated"):
            self.send(echo + status_line(b"99") + b"\n".join(lines[: len(lines) // 2]) + b"\n")
        elif self.take_fault("unplug_mid_scan"):
            self.send(echo + status_line(b"99") + b"\n".join(lines[: len(lines) // 2]) + b"\n")
            self.unplug()
            return
        else:
            self.send(echo + status_line(b"99") + b"\n".join(lines) + b"\n\n")
            self.sent_log.append((self._last_ts, time.monotonic()))
        self.scans_sent += 1
        self._stream[6] = sent + 1
        if scans and sent + 1 >= scans:
            self._stream = None
