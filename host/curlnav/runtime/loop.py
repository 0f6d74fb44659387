"""The robot's real-time loop: a LIDAR scan's arrival drives one cycle, one DRIVE goes out.

    rt = Runtime(load_config("robot.toml"), target=(4.0, 0.0))
    rt.run(duration_s=60)                      # or until the target is reached / Ctrl-C

Each cycle: estimate (the estimator at the scan's time), perceive (the scan's world-frame hits),
guide + steer (`ControlCycle`), send (one DRIVE with a time-to-live, or a STOP). Latest wins end
to end: the LIDAR driver skips scans that a newer one has overtaken, and the firmware link
writes each command at once, never queueing one behind another. The IMU, the UWB tag and the
firmware's telemetry are read continuously by their own threads into the estimator.

Faults: the LIDAR going silent or away, or a stale estimate, stop the robot at once (a STOP
frame; the DRIVE's time-to-live stops it anyway if even that is lost) and are reported in
`events`; the LIDAR is reopened and the loop resumes. A lost firmware link stops driving, is
reopened and re-handshaken (HELLO) before the next DRIVE. Ctrl-C sends STOP, then closes all.
Until the estimator has its start-up heading alignment, the robot drives straight ahead at
`alignment_speed`, and stops if anything is within `clearance_m` + its length ahead.

The firmware's serial link is `firmware_port.FirmwarePort`, its set-up at connect
`firmware_setup.configure_firmware`.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from curlnav.drivers.bno055 import Bno055
from curlnav.drivers.dwm1001 import Dwm1001
from curlnav.drivers.errors import DriverError
from curlnav.drivers.urg04lx import Urg04lx
from curlnav.estimation.alignment import HeadingAlignment
from curlnav.estimation.ekf import EkfConfig, Estimate
from curlnav.estimation.estimator import Estimator
from curlnav.estimation.history import PoseHistory
from curlnav.estimation.odometry import WheelGeometry
from curlnav.guidance import GuidanceConfig
from curlnav.perception.lidar import (
    LidarFilter,
    LidarMount,
    mount_poses,
    scan_time,
    scan_to_hits,
    scan_to_robot_frame,
    sweep_poses,
)
from curlnav.planners.base import OdomScan
from curlnav.protocol import Telemetry
from curlnav.runtime.clock import WallClock
from curlnav.runtime.config import RuntimeConfig
from curlnav.runtime.cycle import WheelCommand, control_cycle
from curlnav.runtime.firmware_port import FirmwareLinkLost, FirmwarePort
from curlnav.runtime.firmware_setup import FirmwareSetupError, configure_firmware
from curlnav.runtime.request_link import RequestLink

log = logging.getLogger("curlnav.runtime")

STAGES = ("wait", "estimate", "perceive", "guide", "send", "total")
FINAL_REASONS = ("target reached", "no way through")  # a STOP that ends the run


def _kind(reason: str) -> str:
    """A stop reason without its numbers: a reason whose ages grow each cycle is one event."""
    return "".join(c for c in reason if not (c.isdigit() or c == "."))


def robot_body(length_m: float, width_m: float, mount: LidarMount) -> tuple[float, float, float, float]:
    """The robot's own body in its frame (x_min, x_max, y_min, y_max), for the LIDAR's self-hit
    filter: the configured length and width about the robot's centre, stretched to take in the
    sensor itself where it sits out beyond them (its own bracket and cable are in view)."""
    hl, hw = length_m / 2.0, width_m / 2.0
    return (min(-hl, mount.x), max(hl, mount.x), min(-hw, mount.y), max(hw, mount.y))


def odom_scan(scan, history: PoseHistory, now, mount: LidarMount, filt: LidarFilter) -> OdomScan:
    """A driver scan in the odometry frame, where the planner's mover tracker compares it with
    later ones: its hits placed, and its beams started, from the odometry-frame poses of each
    beam's moment (`history`; `now`, the cycle's pose there, where it does not reach)."""

    def pose_at(t):
        return history.at_or(t, now)

    poses = sweep_poses(scan, pose_at, scan_time(scan))
    hits = scan_to_hits(scan.ranges_mm, scan.angles, poses, mount, filt).points
    return OdomScan(np.asarray(now, dtype=float), hits, mount_poses(poses, mount))


@dataclass
class Event:
    t: float
    kind: str  # "stop", "resume", "lidar_lost", "lidar_back", "firmware_lost", "firmware_back", "end"
    detail: str


@dataclass
class RuntimeStats:
    cycles: int = 0
    drives: int = 0
    stops: int = 0
    timing_s: dict[str, list[float]] = field(default_factory=lambda: {s: [] for s in STAGES})

    def summary(self) -> dict[str, dict[str, float]]:
        """Per stage: n, median and 99th percentile in milliseconds."""
        out = {}
        for stage, values in self.timing_s.items():
            if values:
                a = np.asarray(values) * 1000.0
                out[stage] = {"n": len(a), "median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99))}
        return out


class Runtime:
    """The loop, its drivers, the estimator and the control cycle, built from one configuration."""

    def __init__(
        self,
        config: RuntimeConfig,
        target,
        *,
        lidar_timeout_s: float = 0.2,
        estimator: Estimator | None = None,
        guidance: GuidanceConfig | None = None,
        recorder=None,
        clock=None,
        camera=None,
    ):
        self.config = config
        self.clock = clock or WallClock()
        # camera(t, estimate) -> (M, 2) world-frame soft obstacles, or None: the soft hits of a
        # cycle (the twin's simulated camera; None: the robot sees hard obstacles only)
        self.camera = camera
        r, g = config.robot, config.guidance
        self.geometry = WheelGeometry(r.wheel_radius_m, r.track_m, r.ticks_per_rev)
        ekf = EkfConfig(max_heading_age_s=g.stale_after_s)
        self.estimator = estimator or Estimator(
            self.geometry, ekf, HeadingAlignment(min_distance_m=g.alignment_distance_m, sigma_uwb_m=ekf.sigma_uwb_m)
        )
        self.history = PoseHistory()
        self.odom_history = PoseHistory()  # the same moments in the odometry frame
        self.mount = LidarMount(
            config.lidar.mount_x_m,
            config.lidar.mount_y_m,
            math.radians(config.lidar.mount_yaw_deg),
            config.lidar.upside_down,
        )
        self.lidar_filter = LidarFilter(body=robot_body(r.length_m, r.width_m, self.mount))
        self.cycle = control_cycle(config, target, guidance)
        now = self.clock.now
        self.lidar = Urg04lx(config.lidar.port, config.lidar.baudrate, timeout=lidar_timeout_s, clock=now)
        self.imu = Bno055(config.imu.port, clock=now)
        self.uwb = Dwm1001(config.uwb.port, clock=now)
        self.firmware = FirmwarePort(
            config.firmware.port, config.firmware.baudrate, on_telemetry=self._on_telemetry, clock=self.clock
        )
        # both calibration files are read now, so a bad one is refused before any port opens
        self.imu_calibration = self.motor_calibration = None
        if config.imu.calibration:
            from curlnav.drivers.bno055 import Calibration

            self.imu_calibration = Calibration.load(config.imu.calibration)
        if config.firmware.calibration:
            from curlnav.calibration.files import load_file

            self.motor_calibration = load_file(Path(config.firmware.calibration))
        self.recorder = recorder
        self.stats = RuntimeStats()
        self.events: list[Event] = []
        self.last_command: WheelCommand | None = None
        self.last_estimate: Estimate | None = None
        self.outcome = ""
        self._est_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._stopped_for = ""  # why the robot is standing, "" while it drives
        self._lidar_lost = False
        self.rejected_readings: dict[str, int] = {}  # per sensor: readings counted and dropped
        self._late: dict[str, float] = {}
        self.started_at: float | None = None  # clock.now() when run() began
        self.finished = False
        self.self_hits = 0  # returns dropped as the robot's own body (its box), in all
        # the digital twin's report: the simulated robot's clocks at the start, the faults injected
        self.clocks: dict = {}
        self.faults: list = []

    # ---- sensors, read continuously ----------------------------------------------------------

    def _on_telemetry(self, t: float, msg: Telemetry) -> None:
        with self._est_lock:
            self.estimator.on_telemetry(t, msg)
        if self.recorder:
            self.recorder.telemetry(t, msg)

    def _poll_once(self, name: str, driver, read) -> bool:
        """One reading into the estimator; a failing device is logged and reconnected, a
        reading the estimator refuses (older than the filter: the thread was late) is counted,
        logged and dropped. Nothing a reading does ends the reader."""
        try:
            read()
            return True
        except DriverError as exc:
            log.warning("%s: %s", name, exc)
            try:
                driver.reconnect(attempts=3, delay=0.1)
            except DriverError:
                self._stop.wait(0.2)
            return False
        except Exception as exc:  # noqa: BLE001 - a reader thread must outlive any one reading
            n = self.rejected_readings[name] = self.rejected_readings.get(name, 0) + 1
            log.warning("%s: reading dropped (%d so far): %s", name, n, exc)
            if n == 1:
                self._event("reading_dropped", f"{name}: {exc}")
            return False

    def _poll(self, name: str, driver, read, period_s: float) -> None:
        while not self._stop.is_set():
            self._poll_once(name, driver, read)
            self._stop.wait(period_s)

    def take_reading(self, name: str) -> tuple:
        """One reading of a sensor ("imu" or "uwb"), stamped, not yet given to the estimator."""
        if name == "imu":
            motion = self.imu.motion()  # one transfer: heading for the estimator, the rest logged
            t = motion.host_time  # stamped when it was asked for (the runtime's clock)
            if self.recorder:
                self.recorder.imu(t, motion)
            return (t, motion.heading_deg)
        pos = self.uwb.pos_get()
        return (pos.host_time, pos.x_m, pos.y_m)

    def give_reading(self, name: str, reading: tuple) -> None:
        """A reading taken by `take_reading` (maybe a while ago) into the estimator."""
        with self._est_lock:
            if name == "imu":
                self.estimator.on_imu_heading_deg(*reading)
            else:
                self.estimator.on_uwb(*reading)

    def _read(self, name: str) -> None:
        reading = self.take_reading(name)
        late = self._late.pop(name, 0.0)
        if late > 0.0:  # a fault the twin injects: the thread is descheduled mid-reading
            self._stop.wait(late)
        self.give_reading(name, reading)

    def _read_imu(self) -> None:
        self._read("imu")

    def _read_uwb(self) -> None:
        self._read("uwb")

    def make_late(self, name: str, seconds: float) -> None:
        """The reader thread of `name` stalls for `seconds` between taking its next reading and
        giving it to the estimator (what a busy host does to a thread): a fault for tests."""
        self._late[name] = float(seconds)

    def poll_imu(self) -> bool:
        """One IMU heading now (what the IMU thread does every 10 ms; a lockstep twin calls it)."""
        return self._poll_once("imu", self.imu, self._read_imu)

    def poll_uwb(self) -> bool:
        """One UWB position now (the UWB thread's 10 Hz reading)."""
        return self._poll_once("uwb", self.uwb, self._read_uwb)

    def give_late(self, name: str, reading: tuple) -> bool:
        """A reading taken a while ago given now, as a late reader thread does (lockstep)."""
        driver = self.imu if name == "imu" else self.uwb
        return self._poll_once(name, driver, lambda: self.give_reading(name, reading))

    # ---- life cycle ---------------------------------------------------------------------------

    def start(self, sensor_threads: bool = True) -> None:
        """Open every device (the firmware handshake first, so nothing moves unannounced).
        Without `sensor_threads` the IMU and UWB are read only by `poll_imu`/`poll_uwb`."""
        self.firmware.connect()
        self._setup_firmware()
        self.lidar.open()
        self.lidar.start()
        self.imu.open()
        if self.imu_calibration is not None:
            self.imu.write_calibration(self.imu_calibration)
            self._event("imu_calibrated", f"offsets from {self.config.imu.calibration}")
        self.uwb.open()
        if not sensor_threads:
            return
        for name, driver, read, period in (
            ("imu", self.imu, self._read_imu, 0.01),
            ("uwb", self.uwb, self._read_uwb, 0.1),
        ):
            th = threading.Thread(
                target=self._poll, args=(name, driver, read, period), name=f"curlnav-{name}", daemon=True
            )
            th.start()
            self._threads.append(th)

    def close(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=2.0)
        self._threads.clear()
        for dev in (self.lidar, self.imu, self.uwb):
            try:
                dev.close()
            except DriverError:
                pass
        self.firmware.close()

    def _event(self, kind: str, detail: str) -> None:
        self.events.append(Event(self.clock.now(), kind, detail))
        log.info("%s: %s", kind, detail)

    def _send(self, command: WheelCommand, t: float | None = None) -> None:
        """One frame to the firmware now. A lost link is reported once and left to `_ensure_firmware`."""
        try:
            self.firmware.send(command)
        except FirmwareLinkLost as exc:
            if not any(e.kind == "firmware_lost" for e in self.events[-1:]):
                self._event("firmware_lost", str(exc))
            return
        self.last_command = command
        if command.stop:
            self.stats.stops += 1
            if _kind(self._stopped_for) != _kind(command.reason):
                self._stopped_for = command.reason
                self._event("stop", command.reason)
        else:
            self.stats.drives += 1
            if self._stopped_for:
                self._event("resume", f"driving again (was: {self._stopped_for})")
                self._stopped_for = ""
        if self.recorder:
            self.recorder.command(self.clock.now() if t is None else t, command)

    def stop_robot(self, reason: str) -> None:
        self._send(WheelCommand(0.0, 0.0, 0, True, reason, ""))

    def _ensure_firmware(self) -> bool:
        if self.firmware.connected:
            return True
        if not any(e.kind == "firmware_lost" for e in self.events[-1:]):
            self._event("firmware_lost", self.firmware.last_error or "link lost")
        try:
            reply = self.firmware.connect()
        except FirmwareLinkLost:
            self._stop.wait(0.1)
            return False
        self._event(
            "firmware_back",
            f"handshake again: firmware {reply.fw_major}."
            f"{reply.fw_minor}.{reply.fw_patch}, reset cause {reply.reset_cause:#x}",
        )
        try:
            self._setup_firmware()  # a board that reset has its defaults back
        except (FirmwareSetupError, FirmwareLinkLost) as exc:
            self._event("firmware_lost", str(exc))
            self.firmware.close()
            return False
        return True

    def _setup_firmware(self) -> None:
        fw = self.config.firmware
        changed = configure_firmware(
            RequestLink(self.firmware), fw.ttl_ms, fw.telemetry_period_ms, self.motor_calibration
        )
        if changed:
            self._event("firmware_configured", ", ".join(changed))

    # ---- one cycle ----------------------------------------------------------------------------

    def _alignment_command(self, scan) -> WheelCommand:
        """Straight ahead until the estimator has its heading, unless the way is blocked: a
        return within 30 degrees of the robot's heading (the beams turned by the LIDAR's mount,
        measured from the robot's centre, its own body left out) closer than half its length
        + its length + the clearance."""
        speed = self.config.guidance.alignment_speed
        r = scan.ranges_mm / 1000.0
        valid = scan.ranges_mm >= 20  # below 20: the sensor's error codes
        p = scan_to_robot_frame(r[valid], scan.angles[valid], self.mount)
        x0, x1, y0, y1 = self.lidar_filter.body
        off_body = ~((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1))
        ahead = off_body & (np.abs(np.arctan2(p[:, 1], p[:, 0])) < math.radians(30.0))
        length = self.config.robot.length_m
        limit = self.config.guidance.clearance_m + 1.5 * length
        near = np.hypot(p[ahead, 0], p[ahead, 1]) < limit
        if speed <= 0.0 or near.any():
            return WheelCommand(0.0, 0.0, 0, True, "aligning: the way ahead is blocked", "")
        return WheelCommand(speed, speed, self.config.firmware.ttl_ms, False, "", "align")

    def step(self, scan) -> WheelCommand:
        """Run one cycle for a scan that has just arrived, and send its command."""
        timing = self.stats.timing_s
        now = self.clock.now()  # the cycle's time: its estimate, its hits and its command
        arrived = scan.wall_time or scan.host_time
        t0 = time.monotonic()
        timing["wait"].append(t0 - arrived)
        with self._est_lock:
            est = self.estimator.estimate(now)
            odom = self.estimator.odom.pose(est.t)
        self.last_estimate = est
        t1 = time.monotonic()
        soft = None
        if est.usable:
            self.history.add(est.t, est.x, est.y, est.theta)
            self.odom_history.add(est.t, *odom)

            def pose_at(t):
                return self.history.at_or(t, (est.x, est.y, est.theta))

            # each beam placed from the pose of its own moment in the sweep
            robot_poses = sweep_poses(scan, pose_at, scan_time(scan))
            seen = scan_to_hits(scan.ranges_mm, scan.angles, robot_poses, self.mount, self.lidar_filter)
            hits = seen.points
            # the scan in the odometry frame, for a planner that compares one scan with the next
            in_odom = None
            if self.cycle.compares_scans:
                in_odom = odom_scan(scan, self.odom_history, odom, self.mount, self.lidar_filter)
            self.self_hits += seen.self_hits
            if self.camera is not None:
                soft = self.camera(now, est)
        else:
            hits = None
        t2 = time.monotonic()
        if est.usable:
            ranges = scan.ranges_mm / 1000.0
            ranges[scan.ranges_mm < 20] = np.nan  # below 20: the sensor's error codes
            beams = (scan.angles + self.mount.yaw, ranges)
            command = self.cycle.step(est, hits, soft, beams, odom=in_odom)
        elif est.reason.startswith("aligning"):
            command = self._alignment_command(scan)
        else:
            command = self.cycle.step(est, hits)  # a STOP with the estimate's reason
        t3 = time.monotonic()
        self._send(command, now)
        t4 = time.monotonic()
        for stage, dt in (
            ("estimate", t1 - t0),
            ("perceive", t2 - t1),
            ("guide", t3 - t2),
            ("send", t4 - t3),
            ("total", t4 - arrived),
        ):
            timing[stage].append(dt)
        self.stats.cycles += 1
        if self.recorder:
            self.recorder.cycle(
                now, scan, est, hits, command, self.cycle.last_result, soft, field_hits=self.cycle.last_hits, odom=odom
            )
        return command

    def cycle_once(self) -> WheelCommand | None:
        """One pass of the loop: make sure the firmware is there, take the latest scan, run its
        cycle. A lost LIDAR stops the robot and is retried. Returns the command sent, if any."""
        if not self._ensure_firmware():
            return None
        try:
            scan = self.lidar.read_latest_scan()
        except DriverError as exc:
            self.stop_robot(f"lidar lost: {exc}")
            if not self._lidar_lost:
                self._event("lidar_lost", str(exc))
                self._lidar_lost = True
            try:
                self.lidar.reconnect(attempts=1, delay=0.05)
            except DriverError:
                self._stop.wait(0.05)
            return None
        if self._lidar_lost:
            self._event("lidar_back", f"scans again (reconnects {self.lidar.stats.reconnects})")
            self._lidar_lost = False
        return self.step(scan)

    def finish(self) -> None:
        """STOP (when the firmware is there), record the end, close every device. Once: a
        second call (a Ctrl-C that came while the first was under way) does nothing."""
        if self.finished:
            return
        self.finished = True
        if self.firmware.connected:
            self.stop_robot(self.outcome or "runtime ending")
        self._event("end", self.outcome or "error")
        self.close()

    def run(self, duration_s: float | None = None, until=None) -> str:
        """Start, loop until the target is reached, `duration_s` passes, `until()` is true or
        Ctrl-C; always STOP and close at the end. Returns the outcome."""
        end = None if duration_s is None else time.monotonic() + duration_s
        self.started_at = self.clock.now()
        try:
            self.start()  # inside: a device that fails to open closes the ones before it
            while not self._stop.is_set():
                if end is not None and time.monotonic() >= end:
                    self.outcome = "duration"
                    break
                if until is not None and until():
                    self.outcome = "stopped"
                    break
                command = self.cycle_once()
                if command is not None and command.stop and command.reason in FINAL_REASONS:
                    self.outcome = command.reason  # "target reached" or "no way through"
                    break
        except KeyboardInterrupt:
            self.outcome = "interrupted"
        finally:
            self.finish()
        return self.outcome

    def request_stop(self) -> None:
        """From another thread: end the loop after the current cycle."""
        self._stop.set()
