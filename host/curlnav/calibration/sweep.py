"""Calibration against a board: the RAW_PWM sweep, the DRIVE agreement check, the upload.

Everything here talks through a link with `send(msg) -> seq` and `step(ms) -> [Frame]`:
`curlnav.sim.vuno.FirmwareLink` (the virtual UNO, stepped in lockstep) or `SerialBoard` (a
real board on a serial port, where `step` waits in real time). Speeds come from the encoder
counts of TELEMETRY over a window (count difference / firmware time difference), which is far
finer than the firmware's 40 ms speed estimate.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Protocol, Sequence, TypeVar, overload

import serial

from curlnav.calibration.fit import (
    BRANCH_NAMES,
    BranchFit,
    CalibrationError,
    FixedPoint,
    common_top_speed,
    deadband_edge,
    fit_branch,
    fixed_point,
)
from curlnav.protocol import (
    PROTOCOL_VERSION,
    Ack,
    Calibration,
    Config,
    Drive,
    EncoderMode,
    Frame,
    GetCalibration,
    GetConfig,
    Hello,
    HelloReply,
    Message,
    Nack,
    RawPwm,
    SaveCalibration,
    SetCalibration,
    SetConfig,
    Stop,
    StreamDecoder,
    Telemetry,
    encode,
    next_seq,
)

COARSE_LOW = (40, 80, 120, 160, 200)  # where dead bands usually end
COARSE_HIGH = tuple(range(280, 1001, 90))  # 280 .. 1000
BISECT_STEPS = 4  # 40 permille / 2^4 = 2.5 permille
CHECK_RATIOS = (0.1, 0.25, 0.4, 0.55, 0.7, 0.85, 1.0)


class Link(Protocol):
    def send(self, msg: Message) -> int: ...
    def step(self, ms: float) -> list[Frame]: ...


class SerialBoard:
    """The firmware on a serial port: the same send/step as FirmwareLink, in real time."""

    def __init__(self, port: str, baudrate: int = 115200, boot_s: float = 2.0):
        try:
            self.serial = serial.Serial(port, baudrate, timeout=0)
        except (serial.SerialException, OSError) as exc:
            raise CalibrationError(f"cannot open serial port {port}: {exc}") from None
        self.port = port
        self.seq = 0
        self.decoder = StreamDecoder()
        time.sleep(boot_s)  # opening the port resets an UNO; its bootloader waits first
        self.serial.reset_input_buffer()

    def send(self, msg: Message) -> int:
        use = self.seq
        try:
            self.serial.write(encode(msg, use))
        except (serial.SerialException, OSError) as exc:
            raise CalibrationError(f"serial port {self.port}: write failed: {exc}") from None
        self.seq = next_seq(self.seq)
        return use

    def step(self, ms: float) -> list[Frame]:
        deadline = time.monotonic() + ms / 1000.0
        frames: list[Frame] = []
        while True:
            try:
                data = self.serial.read(4096)
            except (serial.SerialException, OSError) as exc:
                raise CalibrationError(f"serial port {self.port}: read failed: {exc}") from None
            if data:
                frames += self.decoder.feed(data)
            if time.monotonic() >= deadline:
                return frames
            time.sleep(0.002)

    def close(self) -> None:
        self.serial.close()


M = TypeVar("M", bound=Message)


@overload
def request(link: Link, msg: Message, want: type[M], within_ms: float = ..., poll_ms: float = ...) -> M: ...
@overload
def request(
    link: Link, msg: Message, want: tuple[type[Message], ...], within_ms: float = ..., poll_ms: float = ...
) -> Message: ...


def request(
    link: Link,
    msg: Message,
    want: type[Message] | tuple[type[Message], ...],
    within_ms: float = 500.0,
    poll_ms: float = 5.0,
) -> Message:
    """Send msg; step until a reply of the wanted type(s) or a NACK naming it arrives."""
    types = want if isinstance(want, tuple) else (want,)
    seq = link.send(msg)
    waited = 0.0
    while waited < within_ms:
        for frame in link.step(poll_ms):
            m = frame.message
            if isinstance(m, Nack) and m.seq == seq:
                raise CalibrationError(f"the board refused {msg.NAME}: {m}")
            if isinstance(m, types):
                if isinstance(m, Ack) and m.seq != seq:
                    continue
                return m
        waited += poll_ms
    raise CalibrationError(f"no {'/'.join(t.__name__ for t in types)} reply to {msg.NAME} within {within_ms:g} ms")


def hello(link: Link) -> HelloReply:
    got = request(link, Hello(PROTOCOL_VERSION), HelloReply)
    assert isinstance(got, HelloReply)
    return got


class Progress:
    """A one-line progress bar on stderr (redrawn in place on a terminal)."""

    def __init__(self, total: int, stream=None, width: int = 30, enabled: bool = True):
        self.total, self.done, self.width = max(total, 1), 0, width
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def advance(self, label: str) -> None:
        self.done = min(self.done + 1, self.total)
        if not self.enabled:
            return
        filled = self.width * self.done // self.total
        line = f"calibrate [{'#' * filled}{'.' * (self.width - filled)}] {self.done:3d}/{self.total} {label}"
        self.stream.write(("\r" + line.ljust(78)) if self.tty else line + "\n")
        if self.tty and self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


# ---- steady speeds ----------------------------------------------------------------------------


@dataclass
class Meter:
    """Encoder counts and firmware time from TELEMETRY, for windowed speeds."""

    link: Link
    last: Telemetry | None = None

    def run(self, command: Callable[[], Message], ms: float, chunk_ms: float = 50.0) -> Telemetry:
        """Keep `command` in force for ms (sent anew each chunk); return the last TELEMETRY."""
        spent = 0.0
        while spent < ms - 1e-9:
            self.link.send(command())
            for frame in self.link.step(min(chunk_ms, ms - spent)):
                if isinstance(frame.message, Telemetry):
                    self.last = frame.message
            spent += chunk_ms
        if self.last is None:
            raise CalibrationError("no TELEMETRY from the board (is telemetry_period_ms 0?)")
        return self.last

    def steady(
        self,
        command: Callable[[], Message],
        *,
        window_ms: float = 100.0,
        measure_ms: float = 300.0,
        max_settle_ms: float = 3000.0,
        tol_rel: float = 0.01,
        tol_tps: float = 25.0,
    ) -> tuple[float, float]:
        """Hold the command until both wheel speeds stop changing, then measure them (ticks/s)."""

        def window(ms: float) -> tuple[float, float]:
            start = self.run(command, 0.0) if self.last is not None else self.run(command, 20.0)
            end = self.run(command, ms)
            # time_ms is 32 bits of milliseconds since the board's reset: it wraps (49.7 days)
            dt = ((end.time_ms - start.time_ms) % (1 << 32)) / 1000.0
            if dt <= 0:
                raise CalibrationError("TELEMETRY time did not advance over a window")
            return ((end.left_ticks - start.left_ticks) / dt, (end.right_ticks - start.right_ticks) / dt)

        before = window(window_ms)
        settled = window_ms
        while settled < max_settle_ms:
            now = window(window_ms)
            settled += window_ms
            if all(abs(a - b) <= max(tol_rel * abs(b), tol_tps) for a, b in zip(before, now)):
                break
            before = now
        return window(measure_ms)


@dataclass
class Polarity:
    """`find_polarity`: CONFIG.encoder_polarity before and after, and the ticks that decided."""

    before: int
    after: int
    ticks: tuple[int, int]


def find_polarity(link: Link, pwm: int = 400, ms: float = 300.0, apply: bool = True) -> Polarity | None:
    """Quadrature encoders: turn both wheels forward for a moment (RAW_PWM, outside the closed
    loop) and set each wheel's bit of CONFIG.encoder_polarity so that forward counts up (in
    RAM; SAVE_CALIBRATION persists it with the rest). None with single-channel encoders,
    whose count takes its sign from the drive and cannot be wrong."""
    cfg = request(link, GetConfig(), Config)
    if cfg.encoder_mode != EncoderMode.QUADRATURE:
        return None
    link.send(Stop())  # clears a runaway fault that would refuse RAW_PWM
    meter = Meter(link)
    start = meter.run(raw(0, 0), 100.0)
    end = meter.run(raw(pwm, pwm), ms)
    meter.run(raw(0, 0), 300.0)
    ticks = (end.left_ticks - start.left_ticks, end.right_ticks - start.right_ticks)
    if min(abs(t) for t in ticks) < 4:
        raise CalibrationError(
            f"encoder polarity: a wheel hardly turned under RAW_PWM {pwm} for "
            f"{ms:g} ms (ticks left {ticks[0]}, right {ticks[1]})"
        )
    after = cfg.encoder_polarity
    for bit, t in zip((1, 2), ticks):
        if t < 0:
            after ^= bit
    if apply and after != cfg.encoder_polarity:
        fields = {f.name: getattr(cfg, f.name) for f in SetConfig.FIELDS}
        request(link, SetConfig(**{**fields, "encoder_polarity": after}), Ack)
    return Polarity(cfg.encoder_polarity, after, ticks)


def raw(left: float, right: float, ttl_ms: int = 500) -> Callable[[], Message]:
    return lambda: RawPwm(int(left), int(right), ttl_ms)


def drive(ratio: float, ttl_ms: int = 500) -> Callable[[], Message]:
    q = max(-32767, min(32767, round(ratio * 32767)))
    return lambda: Drive(q, q, ttl_ms)


# ---- the sweep --------------------------------------------------------------------------------


@dataclass
class Sweep:
    """The steady speeds of one direction: per motor, (PWM, ticks/s) pairs, and the edges."""

    direction: int
    samples: list[list[tuple[float, float]]] = field(default_factory=lambda: [[], []])
    edges: list[float] = field(default_factory=lambda: [0.0, 0.0])


def sweep_direction(meter: Meter, direction: int, progress: Progress | None = None, moving_tps: float = 10.0) -> Sweep:
    """RAW_PWM up through the dead band, bisect its edge per motor, then up to full PWM."""
    sign = 1 if direction == 0 else -1
    out = Sweep(direction)
    label = "forward" if direction == 0 else "reverse"

    def measure(left: float, right: float) -> tuple[float, float]:
        speeds = meter.steady(raw(sign * left, sign * right))
        for motor, (pwm, w) in enumerate(zip((left, right), speeds)):
            out.samples[motor].append((float(pwm), abs(w)))
        if progress:
            progress.advance(f"{label} PWM {left:.0f}/{right:.0f}")
        return speeds

    for pwm in COARSE_LOW:
        measure(pwm, pwm)
    # bounds[motor] = [highest still PWM, lowest turning PWM]; a wheel still at the top of the
    # low range has no bracket (None) and its edge comes from the high range, coarser
    bounds: list[list] = []
    for motor in range(2):
        pts = out.samples[motor]
        turning = [p for p, w in pts if w > moving_tps]
        if not turning:
            bounds.append([max(p for p, _ in pts), None])
        else:
            lo = max([p for p, w in pts if w <= moving_tps and p < min(turning)], default=0.0)
            bounds.append([lo, min(turning)])
    for _ in range(BISECT_STEPS):
        probe = [round((lo + hi) / 2.0) if hi is not None else 0 for lo, hi in bounds]
        speeds = measure(*probe)
        for motor in range(2):
            if bounds[motor][1] is None:
                continue
            if abs(speeds[motor]) > moving_tps:
                bounds[motor][1] = probe[motor]
            else:
                bounds[motor][0] = probe[motor]
    for pwm in COARSE_HIGH:
        measure(pwm, pwm)
    meter.steady(raw(0, 0), measure_ms=50.0)
    for motor in range(2):
        pts = out.samples[motor]
        out.edges[motor] = deadband_edge([p for p, _ in pts], [w for _, w in pts], moving_tps)
    return out


def sweep_steps() -> int:
    return 2 * (len(COARSE_LOW) + BISECT_STEPS + len(COARSE_HIGH))


@dataclass
class Result:
    """What a calibration found: the fits, their fixed point, and whether they may be saved."""

    sweeps: list[Sweep]
    w_common: float  # ticks/s
    fits: list[BranchFit]
    fixed: list[FixedPoint]
    min_r2: float
    refusals: list[str]

    @property
    def ok(self) -> bool:
        return not self.refusals

    def messages(self) -> list[SetCalibration]:
        return [f.message() for f in self.fixed]


def fit_sweeps(sweeps: Sequence[Sweep], min_r2: float = 0.99, max_error: float = 0.01) -> Result:
    """Fit every branch against the slowest branch's top speed; list why any fit is refused."""
    branches: list[tuple[int, list[tuple[float, float]], float]] = []
    for sw in sweeps:
        for motor in range(2):
            branches.append((motor * 2 + sw.direction, sw.samples[motor], sw.edges[motor]))
    branches.sort(key=lambda b: b[0])
    if [b[0] for b in branches] != [0, 1, 2, 3]:
        raise CalibrationError(f"need all four branches, got {[b[0] for b in branches]}")
    tops = [max(s, key=lambda pw: pw[0])[1] for _, s, _ in branches]
    w_c = common_top_speed(tops)
    fits = [fit_branch(i, [p for p, _ in s], [w for _, w in s], w_c, edge) for i, s, edge in branches]
    fixed = [fixed_point(f, max_error) for f in fits]
    refusals = []
    for f, q in zip(fits, fixed):
        if not f.r2 >= min_r2:
            refusals.append(
                f"{f.name}: R^2 = {_r2(f.r2)} is below the threshold {min_r2!r} "
                f"(largest residual {f.max_residual:.1f} permille): the wheel's "
                "speed does not follow a cubic in PWM; check the wheel turns freely "
                "and the encoder counts cleanly"
            )
        if not q.ok:
            refusals.append(
                f"{f.name}: Q16.16 rounding costs {100 * q.max_error_speed:.2f}% "
                f"of full speed (limit {100 * q.limit:g}%)"
            )
    return Result(list(sweeps), w_c, fits, fixed, min_r2, refusals)


def _r2(r2: float) -> str:
    """R^2 with enough digits to show how far from 1 it is."""
    if not math.isfinite(r2) or r2 >= 1.0 or r2 < 0.99:
        return f"{r2:.5f}"
    return f"{r2:.{2 - math.floor(math.log10(1.0 - r2))}f}"


def run_sweeps(link: Link, progress: Progress | None = None) -> list[Sweep]:
    meter = Meter(link)
    try:
        return [sweep_direction(meter, d, progress) for d in (0, 1)]
    finally:
        link.send(Stop())
        link.step(20)


# ---- writing to the board ---------------------------------------------------------------------


def upload(link: Link, messages: Iterable[SetCalibration], save: bool = True) -> list[Calibration]:
    """SET_CALIBRATION each branch, read it back with GET_CALIBRATION, then SAVE_CALIBRATION."""
    back = []
    for msg in messages:
        request(link, msg, Ack)
        got = request(link, GetCalibration(msg.branch), Calibration)
        assert isinstance(got, Calibration)
        sent = (msg.branch, msg.c0, msg.c1, msg.c2, msg.c3, msg.deadband_pwm)
        read = (got.branch, got.c0, got.c1, got.c2, got.c3, got.deadband_pwm)
        if sent != read:
            raise CalibrationError(
                f"{BRANCH_NAMES[msg.branch]}: the board read back {read}, not the {sent} it was sent"
            )
        back.append(got)
    if save:
        request(link, SaveCalibration(), Ack, within_ms=3000.0)
    return back


def read_calibration(link: Link) -> list[Calibration]:
    out = []
    for branch in range(4):
        got = request(link, GetCalibration(branch), Calibration)
        assert isinstance(got, Calibration)
        out.append(got)
    return out


# ---- do equal commands give equal speeds? -----------------------------------------------------


@dataclass
class Agreement:
    """Steady wheel speeds (ticks/s) for equal DRIVE ratios on both wheels."""

    ratios: list[float]
    left: list[float]
    right: list[float]
    full_speed: float  # ticks/s that a ratio of 1 should give

    def spread(self) -> list[float]:
        """|left - right| per ratio, as a fraction of full speed."""
        return [abs(a - b) / self.full_speed for a, b in zip(self.left, self.right)]

    def relative(self) -> list[float]:
        """|left - right| per ratio, as a fraction of the mean of the two."""
        return [abs(a - b) / max((abs(a) + abs(b)) / 2, 1e-9) for a, b in zip(self.left, self.right)]

    @property
    def worst(self) -> float:
        return max(self.spread())


def agreement(
    link: Link, full_speed: float, ratios: Sequence[float] = CHECK_RATIOS, progress: Progress | None = None
) -> Agreement:
    """DRIVE u, u for each ratio, forward then reverse; the steady speeds."""
    meter = Meter(link)
    used = [u for u in ratios] + [-u for u in ratios]
    left, right = [], []
    try:
        for u in used:
            wl, wr = meter.steady(drive(u))
            left.append(wl)
            right.append(wr)
            if progress:
                progress.advance(f"check DRIVE {u:+.2f}")
    finally:
        link.send(Stop())
        link.step(20)
    return Agreement(used, left, right, full_speed)


def agreement_steps(ratios: Sequence[float] = CHECK_RATIOS) -> int:
    return 2 * len(ratios)
