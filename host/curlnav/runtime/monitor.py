"""`curlnav monitor --port PORT`: a live, read-only terminal view of the firmware's telemetry and status.

    curlnav monitor --port /dev/ttyACM0            # redrawn view on a terminal
    curlnav monitor --port /dev/ttyACM0 --plain    # one line per refresh (logs, pipes)

The monitor never drives the motors: it sends only HELLO (the handshake), GET_CONFIG and
GET_STATUS. It reuses the runtime's `FirmwarePort` (handshake, reader thread, lost-link
detection) and taps the bytes that port's reader reads, so every frame is seen: TELEMETRY,
STATUS, CONFIG, NACK, and every bad frame by the reason the decoder gives. A lost link (unplugged
cable, silent firmware, a firmware reset seen as its clock going back) is shown and retried with
a fresh handshake; Ctrl-C ends it cleanly.
"""

from __future__ import annotations

import argparse
import enum
import math
import os
import shutil
import sys
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field

from curlnav.protocol import (
    PROTOCOL_VERSION,
    REASONS,
    Config,
    FrameError,
    GetConfig,
    GetStatus,
    Hello,
    HelloReply,
    Message,
    Nack,
    Status,
    StreamDecoder,
    Telemetry,
    encode,
)
from curlnav.protocol.messages import (
    MESSAGES_BY_ID,
    CapabilityFlag,
    ControlMode,
    EncoderMode,
    NackError,
    ResetCauseFlag,
    StatusFlag,
    StopMode,
)
from curlnav.runtime.firmware_port import FirmwareLinkLost, FirmwarePort

STATUS_PERIOD_S = 1.0  # GET_STATUS this often
RATE_WINDOW_S = 2.0  # telemetry rate over the last this many seconds
HANDSHAKE_TIMEOUT_S = 2.5  # opening an UNO's port resets it (DTR): leave room for its boot loader
MIN_SILENCE_S = 0.5  # no byte for this long: the link is lost (longer for slow telemetry)


def flag_names(value: int, flags: type[enum.IntFlag]) -> list[str]:
    """The names of the bits set in value; a bit the protocol does not name shows as bitN."""
    known = {member.value: name.lower() for name, member in flags.__members__.items()}
    return [known.get(1 << bit, f"bit{bit}") for bit in range(16) if value & (1 << bit)]


def _enum_name(enum_type, value: int) -> str:
    try:
        return enum_type(value).name.lower()
    except ValueError:
        return f"?{value}"


class _Tap:
    """The serial port as the port's reader sees it, with every byte read also handed to `sink`;
    everything else (in_waiting, timeouts...) is the port's own."""

    def __init__(self, ser, sink):
        self._ser, self._sink = ser, sink

    def read(self, size: int = 1) -> bytes:
        data = self._ser.read(size)
        if data:
            self._sink(data)
        return data

    def __getattr__(self, name):
        return getattr(self._ser, name)


@dataclass
class View:
    """Everything one refresh shows, taken at one instant."""

    port: str
    baudrate: int
    elapsed_s: float
    link_up: bool
    link_error: str
    handshakes: int
    up_s: float | None
    last_rx_age_s: float | None
    hello: HelloReply | None
    config: Config | None
    telemetry: Telemetry | None
    telemetry_hz: float | None
    status: Status | None
    status_age_s: float | None
    frames: dict[str, int] = field(default_factory=dict)
    bad: dict[str, int] = field(default_factory=dict)
    restarts: int = 0
    joined_mid_frame: int = 0
    last_nack: str = ""

    @property
    def bad_total(self) -> int:
        return sum(self.bad.values())


class MonitorPort(FirmwarePort):
    """The runtime's firmware port, plus what a monitor wants to see of everything it reads."""

    def __init__(self, port: str, baudrate: int = 115200):
        super().__init__(port, baudrate, handshake_timeout_s=HANDSHAKE_TIMEOUT_S, silence_s=MIN_SILENCE_S)
        self._view_lock = threading.Lock()
        self._decoder = StreamDecoder()
        self.frames: Counter[str] = Counter()  # good frames by message, over every connection
        self.bad: Counter[str] = Counter()  # bad frames by reason, over every connection
        self.last_hello: HelloReply | None = None
        self.telemetry: Telemetry | None = None
        self.status: Status | None = None
        self.status_at = 0.0
        self.config: Config | None = None
        self.restarts = 0  # firmware resets seen as its clock going back
        self.joined_mid_frame = 0  # partial frames a connection began inside
        self.restart_pending = ""  # why a new handshake is due on the open port
        self._synced = False
        self.last_nack = ""
        self.connected_at = 0.0
        self.status_requested_at = 0.0
        self._arrivals: deque[float] = deque()
        self._config_seen = threading.Event()
        self._telemetry_seen = threading.Event()

    def connect(self) -> HelloReply:
        """Open, handshake, then ask for the configuration and the counters."""
        self.close()
        with self._view_lock:
            # a partial frame of the old connection must not be glued to the new one's bytes
            self._decoder = StreamDecoder()
            self._synced = False
            self._arrivals.clear()
            self.telemetry = self.status = self.config = None
            self._config_seen.clear()
            self._telemetry_seen.clear()
        try:
            reply = super().connect()
        except FirmwareLinkLost as exc:
            if not os.path.exists(self.port):
                raise FirmwareLinkLost(f"{self.port}: no such device") from None
            if self.last_nack.startswith("HELLO "):
                raise FirmwareLinkLost(f"{exc} (the firmware refused HELLO: {self.last_nack})") from None
            raise
        self.connected_at = time.monotonic()
        self.restart_pending = ""
        self._after_hello(reply)
        return reply

    def rehandshake(self) -> HelloReply:
        """HELLO again on the port as it is open, after the firmware restarted. Reopening would
        reset a real UNO once more (DTR) and hide the cause of the reset that happened."""
        self.restart_pending = ""
        self._hello_seen.clear()
        deadline = time.monotonic() + self.handshake_timeout_s
        while time.monotonic() < deadline:
            self.request(Hello(PROTOCOL_VERSION))
            if self._hello_seen.wait(0.1) and (reply := self.hello) is not None:
                self.handshakes += 1
                self._after_hello(reply)
                return reply
        self._lost(f"no HELLO_REPLY within {self.handshake_timeout_s:g} s after a restart")
        raise FirmwareLinkLost(f"{self.port}: {self.last_error}")

    def _after_hello(self, reply: HelloReply) -> None:
        self.last_hello = reply
        self._config_seen.clear()
        self._telemetry_seen.clear()
        self.request(GetConfig())
        self.request_status()
        # so that the first view already shows the configuration and a telemetry frame
        config = self.config if self._config_seen.wait(0.3) else None
        if config is not None and config.telemetry_period_ms:
            self._telemetry_seen.wait(min(0.5, 2.0 * config.telemetry_period_ms / 1000.0))

    def request(self, msg: Message) -> None:
        """Send one query (never a command that moves anything)."""
        self._write(encode(msg, self._next()))

    def request_status(self) -> None:
        self.status_requested_at = time.monotonic()
        self.request(GetStatus())

    def _read_loop(self, ser) -> None:
        # what waited in the OS buffer before the port was opened is old news: a view shows
        # now (a HELLO_REPLY lost to this is asked for again in 0.1 s)
        try:
            ser.reset_input_buffer()
        except (OSError, ValueError):
            pass  # a port that cannot do this fails its first read, which the reader reports
        super()._read_loop(_Tap(ser, self._on_bytes))

    def _on_bytes(self, data: bytes) -> None:
        now = time.monotonic()
        with self._view_lock:
            for event in self._decoder.feed_events(data):
                synced, self._synced = self._synced, True
                if isinstance(event, FrameError):
                    # the port was opened in the middle of a frame: its tail is no fault of
                    # the link, so it is shown apart from the bad frames
                    if synced:
                        self.bad[event.reason] += 1
                    else:
                        self.joined_mid_frame += 1
                    continue
                msg = event.message
                self.frames[msg.NAME] += 1
                if isinstance(msg, Telemetry):
                    self._on_telemetry_frame(now, msg)
                elif isinstance(msg, Status):
                    self.status, self.status_at = msg, now
                elif isinstance(msg, Config):
                    self.config = msg
                    self.silence_s = self._silence_for(msg)
                    self._config_seen.set()
                elif isinstance(msg, Nack):
                    about = MESSAGES_BY_ID.get(msg.msg_id)
                    self.last_nack = (
                        f"{about.NAME if about else hex(msg.msg_id)} seq {msg.seq}: {_enum_name(NackError, msg.error)}"
                    )

    def _on_telemetry_frame(self, now: float, msg: Telemetry) -> None:
        old = self.telemetry
        self.telemetry = msg
        self._telemetry_seen.set()
        self._arrivals.append(now)
        while self._arrivals and self._arrivals[0] < now - RATE_WINDOW_S:
            self._arrivals.popleft()
        # time_ms wraps after 49 days; a step back of less than half the range is a reset
        if old is not None and 0 < old.time_ms - msg.time_ms < 2**31:
            self.restarts += 1
            self.status = self.config = None
            self.restart_pending = f"its clock went from {old.time_ms} ms to {msg.time_ms} ms"

    @staticmethod
    def _silence_for(config: Config) -> float:
        """How long without a byte means lost: three telemetry periods, or three STATUS polls
        when telemetry is off, never less than MIN_SILENCE_S."""
        period = config.telemetry_period_ms / 1000.0 if config.telemetry_period_ms else STATUS_PERIOD_S
        return max(MIN_SILENCE_S, 3.0 * period)

    def snapshot(self, started: float) -> View:
        now = time.monotonic()
        up = self.connected
        with self._view_lock:
            hz = None
            if self._arrivals and up:
                window = min(RATE_WINDOW_S, now - self.connected_at)
                recent = sum(1 for t in self._arrivals if t >= now - window)
                hz = recent / window if window > 0.2 else None
            return View(
                port=self.port,
                baudrate=self.baudrate,
                elapsed_s=now - started,
                link_up=up,
                link_error="" if up else (self.last_error or "not connected"),
                handshakes=self.handshakes,
                up_s=now - self.connected_at if up else None,
                last_rx_age_s=now - self.last_rx if self.last_rx else None,
                hello=self.last_hello,
                config=self.config,
                telemetry=self.telemetry,
                telemetry_hz=hz,
                status=self.status,
                status_age_s=now - self.status_at if self.status else None,
                frames=dict(self.frames),
                bad=dict(self.bad),
                restarts=self.restarts,
                joined_mid_frame=self.joined_mid_frame,
                last_nack=self.last_nack,
            )


# ---- rendering -----------------------------------------------------------------------------


def describe_hello(h: HelloReply) -> str:
    caps = " ".join(flag_names(h.capabilities, CapabilityFlag)) or "none"
    cause = " ".join(flag_names(h.reset_cause, ResetCauseFlag)) or "none"
    return (
        f"firmware {h.fw_major}.{h.fw_minor}.{h.fw_patch} (build {h.build_id:08x}), "
        f"protocol {h.protocol_version}, reset cause {cause}, capabilities {caps}"
    )


def describe_config(c: Config) -> str:
    telem = f"every {c.telemetry_period_ms} ms" if c.telemetry_period_ms else "off"
    return (
        f"telemetry {telem}, default TTL {c.default_ttl_ms} ms, stop {_enum_name(StopMode, c.stop_mode)}, "
        f"encoders {_enum_name(EncoderMode, c.encoder_mode)}, "
        f"{_enum_name(ControlMode, c.control_mode)}, {c.ticks_per_rev} ticks/rev"
    )


def _direction(pwm: int) -> str:
    return "fwd" if pwm > 0 else "rev" if pwm < 0 else "stop"


def _ms(seconds: float | None) -> str:
    return "-" if seconds is None else f"{1000.0 * seconds:.0f}ms"


def _bad(view: View) -> str:
    kinds = ",".join(f"{k}:{n}" for k, n in sorted(view.bad.items()) if n)
    return f"{view.bad_total}" + (f"({kinds})" if kinds else "")


def plain_line(view: View) -> str:
    """One refresh as one line of key=value words."""
    head = f"t={view.elapsed_s:.2f}"
    if not view.link_up:
        return (
            f"{head} link=lost reason={view.link_error!r} handshakes={view.handshakes} "
            f"last_rx={_ms(view.last_rx_age_s)} bad={_bad(view)}"
        )
    words = [head, "link=up"]
    t = view.telemetry
    if t is None:
        words.append("telemetry=none")
    else:
        for side, ticks, tps, pwm in (
            ("L", t.left_ticks, t.left_speed_tps, t.left_pwm),
            ("R", t.right_ticks, t.right_speed_tps, t.right_pwm),
        ):
            words.append(f"{side}={ticks}t,{tps:+d}tps,{pwm:+d}pwm,{_direction(pwm)}")
        words.append(f"seq={t.command_seq}")
        words.append(f"flags={','.join(flag_names(t.flags, StatusFlag)) or 'none'}")
    words.append("telem=" + ("-" if view.telemetry_hz is None else f"{view.telemetry_hz:.1f}Hz"))
    s = view.status
    if s is not None:
        words.append(
            f"crc={s.crc_errors} framing={s.framing_errors} overruns={s.rx_overruns} "
            f"stale={s.stale_drives_dropped} invalid={s.invalid_commands} "
            f"ttl_expiries={s.ttl_expiries} tx_dropped={s.tx_dropped} resets={s.resets}"
        )
    words.append(f"frames={sum(view.frames.values())} bad={_bad(view)} last_rx={_ms(view.last_rx_age_s)}")
    return " ".join(words)


def screen_lines(view: View) -> list[str]:
    """The fixed layout, in 80 columns: the same lines in the same places whatever is known yet."""
    t, s, h, c = view.telemetry, view.status, view.hello, view.config
    up = f"up {view.up_s:.1f} s" if view.up_s is not None else "down"
    lines = [
        f"curlnav monitor  {view.port} at {view.baudrate} baud, {view.elapsed_s:.1f} s",
        "read-only: sends HELLO, GET_CONFIG and GET_STATUS, never a drive.  Ctrl-C quits",
        f"link      {'UP' if view.link_up else 'LOST, retrying'}, handshakes {view.handshakes}, "
        f"{up}, last byte {_ms(view.last_rx_age_s)} ago",
        "          "
        + (
            f"firmware restarts seen {view.restarts}, last NACK {view.last_nack or '-'}"
            if view.link_up
            else view.link_error
        ),
    ]
    if h is None:
        lines += ["firmware  -", "          capabilities -"]
    else:
        cause = " ".join(flag_names(h.reset_cause, ResetCauseFlag)) or "none"
        caps = " ".join(flag_names(h.capabilities, CapabilityFlag)) or "none"
        lines += [
            f"firmware  {h.fw_major}.{h.fw_minor}.{h.fw_patch} build {h.build_id:08x}, "
            f"protocol {h.protocol_version}, reset cause {cause}",
            f"          capabilities {caps}",
        ]
    if c is None:
        lines += ["config    -", "          -"]
    else:
        telem = f"every {c.telemetry_period_ms} ms" if c.telemetry_period_ms else "off"
        lines += [
            f"config    telemetry {telem}, default TTL {c.default_ttl_ms} ms, stop {_enum_name(StopMode, c.stop_mode)}",
            f"          encoders {_enum_name(EncoderMode, c.encoder_mode)}, "
            f"{_enum_name(ControlMode, c.control_mode)}, {c.ticks_per_rev} ticks/rev",
        ]
    lines += ["", f"{'':10}{'ticks':>12}{'speed t/s':>12}{'PWM permille':>14}  direction"]
    for side in ("left", "right"):
        if t is None:
            lines.append(f"{side:10}{'-':>12}{'-':>12}{'-':>14}  -")
        else:
            pwm = getattr(t, f"{side}_pwm")
            lines.append(
                f"{side:10}{getattr(t, f'{side}_ticks'):>12}"
                f"{getattr(t, f'{side}_speed_tps'):>12}{pwm:>+14d}  {_direction(pwm)}"
            )
    if t is None:
        lines += ["command   -", "flags     -", "          -", "          -"]
    else:
        lines.append(f"command   seq {t.command_seq}, firmware clock {t.time_ms / 1000.0:.3f} s")
        marks = [f"[{'x' if t.flags & f else ' '}] {name.lower()}" for name, f in StatusFlag.__members__.items()]
        unnamed = flag_names(t.flags & ~sum(StatusFlag), StatusFlag)
        half = len(marks) // 2
        lines.append("flags     " + "  ".join(marks[:half]))
        lines.append("          " + "  ".join(marks[half:]))
        lines.append("          " + ("  ".join(f"+{b}" for b in unnamed) or "-"))
    configured = f" (configured {1000.0 / c.telemetry_period_ms:.1f} Hz)" if c and c.telemetry_period_ms else ""
    rate = "-" if view.telemetry_hz is None else f"{view.telemetry_hz:.1f} Hz"
    lines.append(f"telemetry {rate}{configured}")
    if s is None:
        lines += ["status    -", "          -"]
    else:
        cause = " ".join(flag_names(s.reset_cause, ResetCauseFlag)) or "none"
        lines += [
            f"status    crc {s.crc_errors}, framing {s.framing_errors}, overruns "
            f"{s.rx_overruns}, stale drives {s.stale_drives_dropped}, invalid "
            f"{s.invalid_commands} ({_ms(view.status_age_s)} ago)",
            f"          TTL expiries {s.ttl_expiries}, tx dropped {s.tx_dropped}, resets "
            f"{s.resets}, last reset cause {cause}",
        ]
    frames = ", ".join(f"{name.lower()} {n}" for name, n in sorted(view.frames.items())) or "none"
    counts = [f"{r} {view.bad.get(r, 0)}" for r in REASONS]
    lines += [
        f"frames    {frames}",
        f"bad       {view.bad_total}: " + ", ".join(counts[:5]),
        "          " + ", ".join(counts[5:]) + f"; partial at connect {view.joined_mid_frame}",
    ]
    return lines


class Display:
    """Where refreshes go: an ANSI-redrawn screen on a terminal, else one line each."""

    def __init__(self, out, plain: bool):
        self.out = out
        self.plain = plain or not out.isatty()
        self._drawn = False

    def event(self, text: str) -> None:
        """A handshake or a loss: its own line in plain mode; on a terminal the view shows it."""
        if self.plain:
            self.out.write(text + "\n")
            self.out.flush()

    def refresh(self, view: View) -> None:
        if self.plain:
            self.out.write(plain_line(view) + "\n")
        else:
            # home, each line cleared to its end, the rest of the screen cleared: no flicker
            # a line wider than the terminal would wrap and push the layout down: cut it
            width = max(20, shutil.get_terminal_size().columns - 1)
            prefix = "\x1b[H" if self._drawn else "\x1b[?25l\x1b[2J\x1b[H"
            self.out.write(prefix + "".join(f"{line[:width]}\x1b[K\n" for line in screen_lines(view)) + "\x1b[J")
            self._drawn = True
        self.out.flush()

    def close(self) -> None:
        if self._drawn:
            self.out.write("\x1b[?25h")
            self.out.flush()


# ---- the command -----------------------------------------------------------------------------


def _positive(kind, what: str):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be a number, got {text!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{what} must be positive, got {text!r}")
        return value

    return parse


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "monitor",
        help="live view of the firmware's telemetry and status (read-only)",
        description="Handshake with the firmware on PORT and show its telemetry (ticks, speed, "
        "PWM and direction per wheel, command sequence number, flags), its STATUS counters "
        "(polled every second) and the link's health, refreshed a few times a second. "
        "Read-only: it sends only HELLO, GET_CONFIG and GET_STATUS and never drives the motors. "
        "A lost link is shown and retried. On a terminal the view is redrawn in place; with "
        "--plain or when the output is not a terminal, one line per refresh.",
    )
    p.add_argument(
        "--port", required=True, help="the board's serial port (e.g. /dev/ttyACM0, or the pty `curlnav vuno` prints)"
    )
    p.add_argument("--baud", type=_positive(int, "--baud"), default=115200, help="baud rate (default 115200)")
    p.add_argument(
        "--rate-hz",
        type=_positive(float, "--rate-hz"),
        default=4.0,
        help="refreshes per second (default 4, at most 50)",
    )
    stop = p.add_mutually_exclusive_group()
    stop.add_argument("--count", type=_positive(int, "--count"), metavar="N", help="stop after N refreshes")
    stop.add_argument("--duration", type=_positive(float, "--max-time"), metavar="S", help="stop after S seconds")
    p.add_argument(
        "--plain", action="store_true", help="one line per refresh, no redrawing (the default when not on a terminal)"
    )
    p.set_defaults(func=main)


def _check_port(port: str) -> None:
    from curlnav.errors import CliError

    if not os.path.exists(port):
        raise CliError(
            f"monitor: {port}: no such device (is the board plugged in? for the "
            "virtual UNO, use the pty `curlnav vuno` prints)"
        )
    if not os.access(port, os.R_OK | os.W_OK):
        raise CliError(f"monitor: {port}: permission denied (on Linux, join the dialout group)")


class _Session:
    """One monitor run: refreshes until --count, --duration or Ctrl-C."""

    def __init__(self, args: argparse.Namespace, display: Display):
        self.args, self.display = args, display
        self.port = MonitorPort(args.port, args.baud)
        self.started = time.monotonic()
        self.end = None if args.duration is None else self.started + args.duration
        self.refreshes = 0
        self._was_up = False
        self._shown_config: Config | None = None

    def _reconnect(self, tick: float) -> None:
        port = self.port
        if self.end is not None:  # a handshake that cannot answer must not outlast --duration
            port.handshake_timeout_s = round(min(HANDSHAKE_TIMEOUT_S, max(0.2, self.end - tick)), 1)
        if self._was_up:
            self.display.event(f"link lost: {port.last_error or 'no reply'}; reconnecting")
            self._was_up = False
        try:
            reply = port.connect()
        except FirmwareLinkLost as exc:
            port.last_error = str(exc)
            return
        self._was_up = True
        self.display.event(f"handshake {port.handshakes} on {port.port}: {describe_hello(reply)}")

    def _rehandshake(self) -> None:
        self.display.event(f"firmware restarted ({self.port.restart_pending}); handshaking again")
        try:
            reply = self.port.rehandshake()
        except FirmwareLinkLost:
            return  # not connected now: the next step reopens the port
        self.display.event(f"handshake {self.port.handshakes} on {self.port.port}: {describe_hello(reply)}")

    def run(self) -> None:
        period = 1.0 / self.args.rate_hz
        while True:
            tick = time.monotonic()
            if self.port.restart_pending and self.port.connected:
                self._rehandshake()
            if not self.port.connected:
                self._reconnect(tick)
            elif tick - self.port.status_requested_at >= STATUS_PERIOD_S:
                try:
                    self.port.request_status()
                except FirmwareLinkLost:
                    pass  # shown by this refresh; reconnected by the next one
            view = self.port.snapshot(self.started)
            if view.config is not None and view.config is not self._shown_config:
                self._shown_config = view.config
                self.display.event(f"config: {describe_config(view.config)}")
            self.display.refresh(view)
            self.refreshes += 1
            now = time.monotonic()
            if (self.args.count is not None and self.refreshes >= self.args.count) or (
                self.end is not None and now >= self.end
            ):
                return
            time.sleep(max(0.0, min(tick + period, self.end or math.inf) - now))

    def summary(self) -> str:
        view = self.port.snapshot(self.started)
        return (
            f"monitor: {self.refreshes} refreshes in {view.elapsed_s:.1f} s; handshakes "
            f"{self.port.handshakes}, telemetry frames {view.frames.get('TELEMETRY', 0)}, "
            f"bad frames {view.bad_total}"
        )


def main(args: argparse.Namespace, out=None) -> int:
    from curlnav.errors import CliError

    out = out or sys.stdout
    if args.rate_hz > 50:
        raise CliError(f"monitor: --rate-hz must be at most 50, got {args.rate_hz:g}")
    _check_port(args.port)
    display = Display(out, args.plain)
    session = _Session(args, display)
    try:
        try:
            session.run()
        except KeyboardInterrupt:
            pass  # Ctrl-C is how a live view is meant to end
        finally:
            session.port.close()
            display.close()
        out.write(session.summary() + "\n")
        out.flush()
    except BrokenPipeError:
        # the reader went away (`| head`): stop quietly, and keep the interpreter's final
        # flush of stdout from failing too
        os.dup2(os.open(os.devnull, os.O_WRONLY), out.fileno())
    if session.port.handshakes == 0:  # nothing was monitored: not a success
        print(
            f"curlnav: monitor: {args.port}: the firmware never answered HELLO "
            f"({session.port.last_error or 'no reply'})",
            file=sys.stderr,
        )
        return 1
    return 0


__all__ = ["Display", "MonitorPort", "View", "describe_hello", "flag_names", "plain_line", "register", "screen_lines"]
