"""The virtual UNO from Python: the real firmware ELF in the simavr harness (tools/vuno).

    with VirtualUno(firmware_path()) as uno:          # starts build/vuno/vuno, opens its pty
        link = FirmwareLink(uno)
        link.hello()                                   # HELLO -> HELLO_REPLY over the pty
        link.send(Drive(16384, 16384, 500))
        link.step(100)                                 # 100 ms of simulated time, lockstep
        print(uno.wheels()["left_rps"], link.telemetry[-1])

`VirtualUno` owns the harness process: every call has a timeout, a harness that dies or stops
answering raises `VunoError` carrying its last output, and no process outlives its object
(close(), the context manager, a finaliser and an atexit hook all stop it).
`FirmwareLink` speaks the protocol over the pty with `curlnav.protocol`.
`FirmwarePlant` is a `curlnav.sim.plant.Plant` whose wheel speeds come from the firmware.
"""

from __future__ import annotations

import atexit
import math
import os
import queue
import subprocess
import threading
import time
import weakref
from collections import deque
from pathlib import Path
from typing import Iterable, NamedTuple

import serial

from curlnav.calibration.fit import encode_branch
from curlnav.protocol import (
    PROTOCOL_VERSION,
    Ack,
    Config,
    Drive,
    Frame,
    GetConfig,
    GetStatus,
    Hello,
    HelloReply,
    Message,
    Nack,
    SetCalibration,
    Status,
    StreamDecoder,
    Telemetry,
    encode,
    next_seq,
)

F_CPU_HZ = 16_000_000
REPO_ROOT = Path(__file__).resolve().parents[3]

_live: "weakref.WeakSet[VirtualUno]" = weakref.WeakSet()


class VunoError(RuntimeError):
    """The harness failed: it exited, stopped answering, or refused a command.

    `output` holds the harness's last lines of stderr (simavr's messages, watchdog resets)."""

    def __init__(self, message: str, output: str = ""):
        super().__init__(message + (f"\n--- harness output ---\n{output}" if output else ""))
        self.output = output


def harness_path() -> Path:
    """The vuno binary: $CURLNAV_VUNO, else vuno/vuno in a build folder ($CURLNAV_BUILD, the
    source tree's, ./build), else on PATH (curlnav.sim.builds)."""
    from curlnav.sim import builds

    return builds.harness()


def firmware_path() -> Path:
    """The firmware ELF: $CURLNAV_FIRMWARE, else firmware/curlnav.elf in a build folder
    ($CURLNAV_BUILD, the source tree's, ./build: curlnav.sim.builds)."""
    from curlnav.sim import builds

    return builds.firmware()


class RxDelimiters(NamedTuple):
    """`VirtualUno.rx_delimiter_times()`: delimiters `first`.. of the `total` received so far."""

    total: int
    first: int
    wall_s: list[float]
    cycles: list[int]


def _parse_reply(line: str) -> dict[str, str]:
    fields: dict[str, str] = {}
    for word in line.split()[1:]:
        key, sep, value = word.partition("=")
        if sep:
            fields[key] = value
    return fields


class VirtualUno:
    """One harness process running one firmware ELF, with its pty open.

    The harness runs only when stepped (lockstep): `step(ms)` first makes sure the harness has
    read every byte written to the pty so far, and afterwards reads every byte the firmware sent
    during the step, so a run is deterministic for a given seed."""

    def __init__(
        self,
        firmware: str | os.PathLike,
        *,
        harness: str | os.PathLike | None = None,
        seed: int = 1,
        ppr: int | None = None,
        quadrature: bool = False,
        bridge: str = "l298n",
        timeout: float = 20.0,
        extra_args: Iterable[str] = (),
    ):
        self.firmware = Path(firmware)
        self.harness = Path(harness) if harness else harness_path()
        self.timeout = timeout
        if not self.harness.exists():
            from curlnav.sim.builds import HOW_TO_BUILD

            raise VunoError(
                f"virtual UNO harness {self.harness} not found: {HOW_TO_BUILD} (or CURLNAV_VUNO=/path/to/vuno)"
            )
        if not self.firmware.is_file():
            from curlnav.sim.builds import HOW_TO_BUILD

            raise VunoError(
                f"firmware {self.firmware} not found: {HOW_TO_BUILD} (or --firmware ELF, CURLNAV_FIRMWARE=ELF)"
            )
        args = [str(self.harness), "--seed", str(int(seed)), "--bridge", bridge]
        if ppr is not None:
            args += ["--ppr", str(int(ppr))]
        if quadrature:
            args.append("--quadrature")
        args += list(extra_args) + [str(self.firmware)]
        self._stderr: deque[str] = deque(maxlen=200)
        self._lines: queue.Queue[str | None] = queue.Queue()
        self._serial: serial.Serial | None = None
        # a session of its own: Ctrl-C at the terminal is the controller's to handle (it stops
        # the robot through this harness, then closes it), not a signal that kills the board
        self.proc = subprocess.Popen(
            args,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
        _live.add(self)
        self._finalizer = weakref.finalize(self, _kill, self.proc)
        # the reader threads hold the streams, not self, so a forgotten VirtualUno is collected
        # and its finaliser kills the process
        self._readers = [
            threading.Thread(target=_pump_lines, args=(self.proc.stdout, self._lines.put, True), daemon=True),
            threading.Thread(target=_pump_lines, args=(self.proc.stderr, self._stderr.append, False), daemon=True),
        ]
        for t in self._readers:
            t.start()
        self.host_bytes = 0  # bytes written to the pty, in all
        self.fw_bytes = 0  # bytes read from the pty, in all
        self._rx = bytearray()
        try:
            ready = self._read_line(self.timeout, "start-up")
            if not ready.startswith("ready "):
                raise VunoError(f"harness did not start: {ready!r}", self.output())
            info = _parse_reply(ready)
            self.pty = info["pty"]
            self._serial = serial.Serial(self.pty, 115200, timeout=0)
        except BaseException:
            self.close()
            raise

    # ---- process plumbing ------------------------------------------------------------------

    def output(self) -> str:
        """The harness's last lines of stderr."""
        time.sleep(0.05)  # let the reader catch the last lines of a dying process
        return "\n".join(self._stderr)

    def _read_line(self, timeout: float, what: str) -> str:
        try:
            line = self._lines.get(timeout=timeout)
        except queue.Empty:
            _kill(self.proc)  # it stopped answering: asking it to quit would only wait longer
            self.close()
            raise VunoError(
                f"harness gave no answer to {what!r} within {timeout:g} s (stopped it)", self.output()
            ) from None
        if line is None:
            status = self.proc.wait(timeout=5)
            raise VunoError(f"harness exited with status {status} during {what!r}", self.output())
        return line

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def command(self, line: str, timeout: float | None = None) -> dict[str, str]:
        """Send one control line; return the reply's key=value fields, or raise VunoError."""
        if not self.alive:
            raise VunoError(
                f"harness is not running (exit status {self.proc.returncode}); cannot send {line!r}", self.output()
            )
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(line + "\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            raise VunoError(f"harness closed its input while sending {line!r}", self.output()) from None
        reply = self._read_line(self.timeout if timeout is None else timeout, line)
        if reply.startswith("error"):
            raise VunoError(f"harness refused {line!r}: {reply[6:]}", self.output())
        if not reply.startswith("ok"):
            raise VunoError(f"harness gave a malformed reply to {line!r}: {reply!r}", self.output())
        fields = _parse_reply(reply)
        fields["_line"] = reply
        return fields

    def close(self) -> None:
        """Stop the harness (asking first, then killing) and close the pty. Idempotent."""
        if self._serial is not None:
            try:
                self._serial.close()
            except OSError:
                pass
            self._serial = None
        if self.proc.poll() is None:
            try:
                assert self.proc.stdin is not None
                self.proc.stdin.write("quit\n")
                self.proc.stdin.flush()
                self.proc.stdin.close()
            except (BrokenPipeError, OSError, ValueError):
                pass
            try:
                self.proc.wait(timeout=3)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        for t in self._readers:
            t.join(timeout=2)
        _live.discard(self)

    def __enter__(self) -> "VirtualUno":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- the serial line -------------------------------------------------------------------

    def write(self, data: bytes) -> None:
        """Bytes from the host to the firmware's UART (they go on the wire during the next step)."""
        if self._serial is None:
            raise VunoError("the pty is closed")
        self._serial.write(data)
        self.host_bytes += len(data)

    def _collect(self, total: int, timeout: float) -> None:
        assert self._serial is not None
        deadline = time.monotonic() + timeout
        while self.fw_bytes < total:
            chunk = self._serial.read(65536)
            if chunk:
                self._rx += chunk
                self.fw_bytes += len(chunk)
            elif time.monotonic() > deadline:
                raise VunoError(f"pty delivered {self.fw_bytes} of the {total} bytes the firmware sent", self.output())
            else:
                time.sleep(0.0005)

    def read_live(self, wait: float = 0.0) -> bytes:
        """In real-time mode: what the firmware has sent by now (waiting up to `wait` s for a
        first byte), together with anything a step left unread."""
        assert self._serial is not None
        deadline = time.monotonic() + wait
        while True:
            chunk = self._serial.read(65536)
            if chunk:
                self._rx += chunk
                self.fw_bytes += len(chunk)
            if self._rx or time.monotonic() >= deadline:
                return self.read()
            time.sleep(0.005)

    def read(self) -> bytes:
        """Every byte the firmware has sent up to the last step, once."""
        data = bytes(self._rx)
        self._rx.clear()
        return data

    # ---- simulated time --------------------------------------------------------------------

    def step(self, ms: float) -> dict[str, str]:
        """Advance ms of simulated time in lockstep; afterwards read() has what the firmware sent."""
        reply = self.command(f"step {ms:.6f} {self.host_bytes}", timeout=self.timeout + ms / 1000.0)
        self._collect(int(reply["tx"]), self.timeout)
        return reply

    def step_for(self, ms: float, host_bytes: int) -> int:
        """Advance ms in lockstep for another program that owns the pty's traffic (the runtime's
        own serial port): first wait until `host_bytes` bytes in all have reached the harness,
        and read nothing back. Returns the firmware's bytes sent in all, for the reader to wait on."""
        reply = self.command(f"step {ms:.6f} {int(host_bytes)}", timeout=self.timeout + ms / 1000.0)
        return int(reply["tx"])

    def step_cycles(self, cycles: int) -> dict[str, str]:
        reply = self.command(f"step-cycles {int(cycles)} {self.host_bytes}")
        self._collect(int(reply["tx"]), self.timeout)
        return reply

    def get(self, what: str) -> dict[str, str]:
        return self.command(f"get {what}")

    def wheels(self) -> dict[str, float]:
        """Wheel speeds (rev/s, m/s), angles (rev), encoder edges and the bridge state."""
        out: dict[str, float] = {}
        for key, value in self.get("wheels").items():
            try:
                out[key] = float(value)
            except ValueError:
                pass
        return out

    def params(self) -> dict[str, str]:
        return self.get("params")

    def rx_delimiter_times(self, since: int = 0) -> RxDelimiters:
        """When each 0x00 from the host went into the firmware's UART, from the `since`-th on:
        the host's time.monotonic() (a wire time only while running in real time; in lockstep it
        is when the step ran) and the simulated cycle at the end of its stop bit."""
        reply = self.get(f"rx-delims {int(since)}")
        wall = [float(v) for v in reply["wall_s"].split(",") if v]
        cycles = [int(v) for v in reply["cycles"].split(",") if v]
        if not len(wall) == len(cycles) == int(reply["count"]):
            raise VunoError(
                f"rx-delims reply lists {len(wall)} times and {len(cycles)} cycles for count={reply['count']}"
            )
        return RxDelimiters(int(reply["total"]), int(reply["first"]), wall, cycles)

    def set(self, name: str, value: float | int | str) -> None:
        self.command(f"set {name} {value}")

    def reset(self, kind: str = "external") -> None:
        self.command(f"reset {kind}")


def _pump_lines(stream, put, mark_end: bool) -> None:
    for line in stream:
        put(line.rstrip("\n"))
    if mark_end:
        put(None)


def _kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass


@atexit.register
def _close_all() -> None:
    for uno in list(_live):
        uno.close()


def live_harnesses() -> int:
    """How many harness processes this interpreter still runs (tests check it is 0)."""
    return sum(1 for uno in list(_live) if uno.alive)


# ---- the protocol over the virtual UNO -------------------------------------------------------


def q15(ratio: float) -> int:
    """A ratio in [-1, 1] as the DRIVE's Q15 (-32767..32767)."""
    return max(-32767, min(32767, round(ratio * 32767)))


class FirmwareLink:
    """curlnav.protocol frames to and from the firmware in a VirtualUno."""

    def __init__(self, uno: VirtualUno):
        self.uno = uno
        self.seq = 0
        self.decoder = StreamDecoder()
        self.frames: list[Frame] = []  # every good frame received, in order
        self.telemetry: list[Telemetry] = []

    def send(self, msg: Message, *, seq: int | None = None, check_ranges: bool = True) -> int:
        """Encode and write msg; returns the sequence number used."""
        use = self.seq if seq is None else seq
        self.uno.write(encode(msg, use, check_ranges=check_ranges))
        if seq is None:
            self.seq = next_seq(self.seq)
        return use

    def step(self, ms: float) -> list[Frame]:
        """Advance ms of simulated time; return the frames the firmware sent meanwhile."""
        self.uno.step(ms)
        frames = self.decoder.feed(self.uno.read())
        self.frames += frames
        self.telemetry += [f.message for f in frames if isinstance(f.message, Telemetry)]
        return frames

    def request(
        self, msg: Message, reply: type | tuple[type, ...], *, within_ms: float = 200.0, poll_ms: float = 2.0
    ) -> Message:
        """Send msg and step until a frame of the reply type(s) or a NACK arrives."""
        self.send(msg)
        want = reply if isinstance(reply, tuple) else (reply,)
        waited = 0.0
        while waited < within_ms:
            for frame in self.step(poll_ms):
                if isinstance(frame.message, want + (Nack,)):
                    return frame.message
            waited += poll_ms
        raise VunoError(
            f"no {', '.join(t.__name__ for t in want)} to {type(msg).__name__} "
            f"within {within_ms:g} ms of simulated time",
            self.uno.output(),
        )

    def hello(self, version: int = PROTOCOL_VERSION) -> HelloReply:
        got = self.request(Hello(version), HelloReply)
        if not isinstance(got, HelloReply):
            raise VunoError(f"HELLO refused: {got}")
        return got

    def status(self) -> Status:
        got = self.request(GetStatus(), Status)
        if not isinstance(got, Status):
            raise VunoError(f"GET_STATUS refused: {got}")
        return got

    def config(self) -> Config:
        got = self.request(GetConfig(), Config)
        if not isinstance(got, Config):
            raise VunoError(f"GET_CONFIG refused: {got}")
        return got

    def expect_ack(self, msg: Message, within_ms: float = 200.0) -> Ack:
        got = self.request(msg, (Ack,), within_ms=within_ms)
        if not isinstance(got, Ack):
            raise VunoError(f"{type(msg).__name__} refused: {got}")
        return got


# ---- calibration that makes the harness's motors behave alike --------------------------------

BRANCHES = (("left", "fwd"), ("left", "rev"), ("right", "fwd"), ("right", "rev"))


def plant_calibration(params: dict[str, str], margin: float = 0.98) -> tuple[float, list[SetCalibration]]:
    """The exact lab calibration of the harness's motor model.

    The plant's steady speed is w = gain (V - V_db) above the dead band, V = supply x duty. The
    common top speed w_c is the slowest branch's at full duty (times a margin), and each branch
    gets PWM(u) = 1000 (V_db + u w_c / gain) / supply, a line (c2 = c3 = 0), with its dead band
    at the PWM of V_db. Returns (w_c in rev/s, the four SET_CALIBRATION messages)."""
    supply = float(params["supply_v"])
    gains = [float(params[f"{m}.gain_{d}"]) for m, d in BRANCHES]
    deadbands = [float(params[f"{m}.deadband_{d}"]) for m, d in BRANCHES]
    w_common = margin * min(g * (supply - v) for g, v in zip(gains, deadbands))
    msgs = []
    for branch, (gain, v_db) in enumerate(zip(gains, deadbands)):
        c0 = 1000.0 * v_db / supply
        c1 = 1000.0 * w_common / (gain * supply)
        msgs.append(encode_branch(branch, (c0, c1, 0.0, 0.0), math.ceil(c0)))
    return w_common, msgs


class FirmwarePlant:
    """A sim Plant whose wheels are the virtual UNO's, driven by the real firmware.

    reset() starts a fresh harness, handshakes, and loads `plant_calibration` (what a lab
    calibration of these motors gives); apply() sends one DRIVE, steps dt of simulated time and
    returns the mean wheel speeds over the step, measured from the wheel angles. The wheel radius
    is chosen so that a ratio of 1 is `cruise_speed` (the scenario's V_st)."""

    name = "firmware"

    def __init__(
        self, cruise_speed: float, firmware: str | os.PathLike | None = None, *, seed: int = 1, ttl_ms: int = 500
    ):
        if not (math.isfinite(cruise_speed) and cruise_speed > 0):
            raise ValueError(f"cruise speed must be a positive number (m/s), got {cruise_speed}")
        self.cruise_speed = cruise_speed
        self.firmware = Path(firmware) if firmware else firmware_path()
        self.seed = seed
        self.ttl_ms = ttl_ms
        self.uno: VirtualUno | None = None
        self.link: FirmwareLink | None = None
        self.hello_reply: HelloReply | None = None
        self.final_status: dict[str, str] = {}

    def reset(self) -> None:
        self.close()
        self.uno = VirtualUno(self.firmware, seed=self.seed)
        self.link = FirmwareLink(self.uno)
        self.link.step(20)  # boot
        self.hello_reply = self.link.hello()
        w_common, calibration = plant_calibration(self.uno.params())
        for msg in calibration:
            self.link.expect_ack(msg)
        radius = self.cruise_speed / (2.0 * math.pi * w_common)
        self.uno.set("wheel_radius", f"{radius:.9g}")
        self.radius = float(self.uno.params()["wheel_radius"])
        w = self.uno.wheels()
        self._rev = (w["left_rev"], w["right_rev"])

    def apply(self, left: float, right: float, dt: float) -> tuple[float, float]:
        for side, u in (("left", left), ("right", right)):
            if not (math.isfinite(u) and -1.0 <= u <= 1.0):
                raise ValueError(f"{side} wheel multiplier must be a finite number in [-1, 1], got {u}")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be positive, got {dt}")
        if self.link is None or self.uno is None:
            self.reset()
        assert self.link is not None and self.uno is not None
        ttl = max(self.ttl_ms, int(3 * dt * 1000))
        self.link.send(Drive(q15(left), q15(right), min(ttl, 65535)))
        self.link.step(dt * 1000.0)
        w = self.uno.wheels()
        rev = (w["left_rev"], w["right_rev"])
        circumference = 2.0 * math.pi * self.radius
        speeds = tuple((now - before) * circumference / dt for now, before in zip(rev, self._rev))
        self._rev = rev
        return speeds[0], speeds[1]

    def close(self) -> None:
        """Stop the harness; `final_status` keeps its last `get status` (watchdog resets...)."""
        if self.uno is not None:
            if self.uno.alive:
                try:
                    self.final_status = self.uno.get("status")
                except VunoError:
                    pass
            self.uno.close()
        self.uno = None
        self.link = None


# ---- `curlnav vuno`: the virtual UNO as a stand-in board ------------------------------------


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "vuno",
        help="run the firmware in the virtual UNO on a pty, paced to real time",
        description="Start the virtual UNO with the firmware ELF and run it paced to the clock, "
        "so that host software (or a terminal) can use its pty as it would use the board's "
        "serial port. Stops on Ctrl-C or after --max-time.",
    )
    p.add_argument("--firmware", type=Path, help="firmware ELF (default build/firmware/curlnav.elf)")
    p.add_argument("--speed", type=float, default=1.0, help="times real time (default 1)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S wall-clock seconds")
    p.add_argument("--seed", type=int, default=1, help="fault generator seed")
    p.add_argument("--quadrature", action="store_true", help="drive encoder channel B too")
    p.add_argument("--bridge", choices=("l298n", "tb6612"), default="l298n")
    p.add_argument(
        "--eeprom",
        type=Path,
        metavar="FILE",
        help="EEPROM image (1024 bytes, as this command saves it): loaded at start, "
        "saved at the end; a new name starts with an erased EEPROM; a file that is "
        "not an image is refused and left alone",
    )
    p.set_defaults(func=_cli_main)


def _cli_main(args) -> int:
    from curlnav.errors import CliError

    if not (math.isfinite(args.speed) and 0 < args.speed <= 100):
        raise CliError(f"vuno: --speed must be in (0, 100], got {args.speed}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f"vuno: --max-time must be a positive number of seconds, got {args.duration}")
    firmware = args.firmware or firmware_path()
    extra = []
    if args.eeprom:
        from curlnav.sim.eeprom import EepromImageError, check_image_file

        try:  # the harness writes the image back at exit: never over a file that is not one
            check_image_file(args.eeprom)
        except EepromImageError as exc:
            raise CliError(
                f"vuno: --eeprom {args.eeprom}: {exc}; nothing was changed (give a "
                "new file name to start with an erased EEPROM)"
            ) from None
        extra = ["--eeprom", str(args.eeprom)]
    try:
        uno = VirtualUno(firmware, seed=args.seed, quadrature=args.quadrature, bridge=args.bridge, extra_args=extra)
    except VunoError as exc:
        raise CliError(f"vuno: {exc}") from None
    with uno:
        try:
            uno.command(f"run-realtime {args.speed:g}")
            print(
                f"virtual UNO: {firmware} on {uno.pty} at {args.speed:g}x real time (115200 baud; Ctrl-C to stop)",
                flush=True,
            )
            deadline = None if args.duration is None else time.monotonic() + args.duration
            try:
                while deadline is None or time.monotonic() < deadline:
                    time.sleep(0.1)
                    if not uno.alive:
                        raise VunoError(f"harness exited with status {uno.proc.returncode}", uno.output())
            except KeyboardInterrupt:
                pass
            paused = uno.command("pause")
            status = uno.get("status")
        except VunoError as exc:
            raise CliError(f"vuno: {exc}") from None
    print(
        f"stopped after {float(paused['t_ms']) / 1000:.3f} s simulated: firmware sent "
        f"{status['tx_bytes']} bytes in {status['tx_frames']} frames, "
        f"watchdog resets {status['wdt_resets']}, MCU {status['state']}"
    )
    return 0


__all__ = [
    "F_CPU_HZ",
    "FirmwareLink",
    "FirmwarePlant",
    "RxDelimiters",
    "VirtualUno",
    "VunoError",
    "firmware_path",
    "harness_path",
    "live_harnesses",
    "plant_calibration",
    "q15",
]
