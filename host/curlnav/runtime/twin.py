"""`curlnav twin SCENARIO`: the whole robot's digital twin.

The runtime (`Runtime`, its real drivers, estimator and control cycle) runs unchanged; only
what is at the other end of its serial ports is simulated: the fake URG-04LX serves scans
ray-cast from the scenario's world at the simulated pose, the fake BNO055 reports its heading
and the fake DWM1001 its position, and the port the runtime takes for the UNO is the virtual
UNO's pty with the firmware ELF in it. The loop closes through physics: the emulated motors'
wheel angles give the wheel speeds, and the kinematic model of `curlnav sim` moves the robot;
collisions and the target are judged as in `curlnav sim`, and the same picture and
result.json are written.

Lockstep (the default): simulated time advances in steps of `STEP_S`. Each step runs the
firmware for that long (after every byte the runtime wrote has reached it, and until every
byte it sent back has been read and handled by the runtime), moves the robot, then reads the
IMU (every step) and the UWB tag (every 100 ms) through their drivers, and runs one control
cycle whenever the URG's stream sends a scan (every 100 ms). The runtime's clock is the
simulated one, so a run gives the same result every time and takes as long as the machine
needs, usually less than the robot would. `--realtime` instead runs the emulator paced to the
wall clock with the runtime's own threads, exactly as on the robot.

The twin is a robot where the runtime's bugs would otherwise hide: its clocks start at a seeded
uptime (the URG's 24-bit stamp just before its wrap), a scenario's [twin] table mounts the LIDAR
off-centre and turned, and `Pause` faults make a reader thread or the whole host late, or pull
the LIDAR's cable, with the result saying what the run did about each. Ctrl-C ends a run as on
the robot: STOP, the log closed, outcome "interrupted".
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from curlnav.drivers.fakes.urg import DUE_TOLERANCE_S
from curlnav.drivers.urg04lx import TIMESTAMP_WRAP_MS
from curlnav.geometry import wrap_angle
from curlnav.runtime.cli import (
    EXIT_INTERRUPTED,
    add_foxglove_option,
    add_log_level_option,
    configure_logging,
    runtime_failure,
)
from curlnav.runtime.loop import FINAL_REASONS

if TYPE_CHECKING:
    from curlnav.runtime.firmware_port import FirmwarePort

STEP_S = 0.01  # lockstep: simulated seconds per step (firmware, physics and the IMU's rate)
UWB_PERIOD_S = 0.1  # the DWM1001's 10 Hz position rate
SCAN_PERIOD_S = 0.1  # the URG-04LX's 10 scans a second
UWB_SIGMA_M = 0.05  # scatter of the simulated DWM1001's fixes (its datasheet gives +-10 cm)
POST_RADIUS_M = 0.05  # a point obstacle of the paper's worlds, as a post the LIDAR can see
SETTLE_S = 1.0  # after the runtime stops at the target: time for the robot to come to rest
LOCKSTEP_LIDAR_TIMEOUT_S = 10.0  # wall seconds a lockstep cycle waits for a scan that is due


class Physics:
    """The simulated robot: wheel speeds from the virtual UNO's motors, pose by Euler steps."""

    def __init__(self, scenario, uno, radius_m: float, period_s: float = 0.02, epoch: float = 0.0):
        from curlnav.sim.kinematics import DiffDriveState

        self.scenario, self.uno, self.radius, self.period = scenario, uno, radius_m, period_s
        x, y = scenario.start
        self.state = DiffDriveState(x, y, scenario.heading)
        self.poses = [np.array(self.state.pose)]
        self.wheel_speeds: list[tuple[float, float]] = []
        self.modes: list[str] = []
        self.outcome = ""
        self.collision_pose: np.ndarray | None = None
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self.error: Exception | None = None
        self.t = 0.0
        self._rev: tuple[float, float] | None = None
        # the robot's speed, turn rate and forward acceleration over the last step (the fake
        # IMU's rates and acceleration), and `on_pose(x, y, theta, v, omega)` after each step
        self.motion = (0.0, 0.0, 0.0)
        self.on_pose: Callable[[float, float, float, float, float], None] | None = None
        # the clock the poses are stamped with (the sensors' clock): `epoch` + simulated time
        self.now = lambda: epoch + self.t
        self.times = [epoch]

    def pose(self, t: float = 0.0):
        with self.lock:
            return self.state.pose

    def pose_at(self, t: float):
        """The true pose at time t (on `now`'s clock), between the steps' poses: what a sensor
        that took a while to measure saw from."""
        with self.lock:
            i = bisect.bisect_right(self.times, t)
            if i <= 0:
                return tuple(self.poses[0])
            if i >= len(self.times):
                return tuple(self.poses[-1])
            t0, t1 = self.times[i - 1], self.times[i]
            p0, p1 = self.poses[i - 1], self.poses[i]
        w = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        dth = wrap_angle(float(p1[2] - p0[2]))
        return (p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1]), p0[2] + w * dth)

    def advance(self, dt: float, mode: str) -> str:
        """Move the robot by the wheels' turning since the last call (dt seconds); returns the
        outcome once there is one: "collision", "reached" or "timeout"."""
        from curlnav.sim.step import WorldStep

        s = self.scenario
        w = self.uno.wheels()
        new_rev = (w["left_rev"], w["right_rev"])
        rev, self._rev = self._rev or new_rev, new_rev
        vl, vr = ((a - b) * 2.0 * math.pi * self.radius / dt for a, b in zip(new_rev, rev))
        self.t += dt
        # the wheel speeds come from the emulated motors: the world step without its plant
        world_step = WorldStep(s.world, s.footprint, s.track, s.target, s.goal_tolerance)
        with self.lock:
            move = world_step.move(self.state, vl, vr, dt)
            self.state = move.state  # at the contact pose when it touched
            self.poses.append(np.array(self.state.pose))
            self.times.append(self.now())
        self.wheel_speeds.append((vl, vr))
        self.modes.append(mode)
        v, omega = 0.5 * (vl + vr), (vr - vl) / s.track
        self.motion = (v, omega, (v - self.motion[0]) / dt if dt > 0 else 0.0)
        if self.on_pose is not None:
            self.on_pose(*self.state.pose, v, omega)
        if move.collided:
            self.collision_pose = move.contact
            self.outcome = "collision"
        elif move.reached:
            self.outcome = "reached"
        elif self.t > s.max_time:
            self.outcome = "timeout"
        return self.outcome

    def start_wheels(self) -> None:
        w = self.uno.wheels()
        self._rev = (w["left_rev"], w["right_rev"])

    def run(self, mode_fn) -> None:
        """Real-time mode: advance every `period` wall seconds until there is an outcome."""
        try:
            self.start_wheels()
            last = time.monotonic()
            self.now = time.monotonic
            self.times[-1] = last
            while not self._stop.wait(self.period):
                now = time.monotonic()
                if self.advance(now - last, mode_fn()):
                    return
                last = now
        except Exception as exc:  # reported by run_twin, never lost
            self.error = exc
            self.outcome = "error"

    def stop(self) -> None:
        self._stop.set()


class LockstepClock:
    """Simulated time for the runtime (see `curlnav.runtime.clock`): waiting advances the world.

    `t` is the runtime's clock; `world_t` is the time the simulated sensors see, moved on only
    once the robot has moved, so a scan is never cast from a pose of the step before."""

    def __init__(self, uno, physics: Physics, step_s: float = STEP_S, start: float = 0.0):
        self.uno, self.physics, self.step_s = uno, physics, step_s
        self.start = start
        self.t = self.world_t = start  # a robot's clock starts at its uptime, not at 0
        self.port: FirmwarePort | None = None  # the runtime's, once it exists
        self.host_offset = uno.host_bytes  # bytes the set-up wrote to the pty before the runtime
        self.fw_offset = uno.fw_bytes  # and read from it
        self.mode = lambda: "stop"
        self.steps = 0

    def now(self) -> float:
        return self.t

    def advance(self) -> str:
        """One step of the world; returns the physics' outcome ("" while running)."""
        port = self.port
        # counted from the start, not summed: at an uptime of weeks, sums of 0.01 drift
        self.t = self.start + round((self.steps + 1) * self.step_s, 9)
        sent = self.host_offset + (port.tx_bytes if port is not None else 0)
        total = self.uno.step_for(self.step_s * 1000.0, sent)
        if port is not None and not port.wait_processed(total - self.fw_offset, 10.0):
            raise RuntimeError(
                f"twin: the runtime read {port.rx_bytes} of the {total - self.fw_offset} bytes the firmware sent"
            )
        outcome = self.physics.advance(self.step_s, self.mode())
        self.world_t = self.t
        self.steps += 1
        return outcome

    def wait(self, event: threading.Event, timeout: float) -> bool:
        end = self.t + timeout - 1e-9
        while not event.is_set() and self.t < end:
            self.advance()
        return event.is_set()

    def sleep(self, seconds: float) -> None:
        end = self.t + seconds - 1e-9
        while self.t < end:
            self.advance()


def _measure_ticks_per_rev(link, uno) -> float:
    """Telemetry ticks per wheel revolution, measured: a short run, ticks against wheel angle
    (what a wheel turned by hand against its encoder count gives on the real robot). Both ends
    are read at a standstill: telemetry is a few milliseconds old when it arrives, which on a
    turning wheel would miss ticks."""
    from curlnav.protocol import Drive, Stop

    link.telemetry.clear()
    link.step(40)
    t0, w0 = link.telemetry[-1], uno.wheels()
    link.send(Drive(16384, 16384, 1000))
    link.step(400)
    link.send(Stop())
    link.step(600)
    t1, w1 = link.telemetry[-1], uno.wheels()
    rev = w1["left_rev"] - w0["left_rev"]
    if rev <= 0.05:
        raise RuntimeError(f"twin: the left wheel turned {rev:.3f} rev in the encoder check")
    return (t1.left_ticks - t0.left_ticks) / rev


FIRMWARE_WRAP_MS = 1 << 32  # the firmware's time_ms: 32 bits of milliseconds, 49.7 days


def robot_clocks_at(seed: int) -> dict:
    """Where a robot's clocks stand when a run starts, drawn from `seed`: the host's monotonic
    clock at an uptime between an hour and three weeks (whole milliseconds), the URG's 24-bit
    millisecond time stamp 1 to 6 s before it wraps, and the firmware's 32-bit time_ms at its
    boot 4 to 8 s before it wraps (the twin's set-up takes about 1.5 s of it, so the run crosses
    the wrap a few seconds in)."""
    rng = np.random.default_rng([seed, 14])
    return {
        "uptime_s": round(float(rng.uniform(3600.0, 21 * 86400.0)), 3),
        "urg_ms": int(TIMESTAMP_WRAP_MS - rng.integers(1000, 6000)),
        "fw_boot_ms": int(FIRMWARE_WRAP_MS - rng.integers(4000, 8000)),
    }


class OffsetClock:
    """The wall clock as a host that booted a while ago has it: monotonic time + an offset."""

    def __init__(self, offset: float):
        self.offset = offset

    def now(self) -> float:
        return time.monotonic() + self.offset

    @staticmethod
    def wait(event: threading.Event, timeout: float) -> bool:
        return event.wait(timeout)

    @staticmethod
    def sleep(seconds: float) -> None:
        time.sleep(seconds)


class _Process:
    def __init__(self, proc):
        self.proc = proc

    def cancel(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()


def _realtime_pauses(rt, urg, pauses) -> list:
    """Real-time faults: a reader made late by `Runtime.make_late`, the LIDAR unplugged and
    plugged back by timers, the host process stopped (SIGSTOP) and continued (SIGCONT) by a
    small process of its own, as a frozen host is. Returns what `cancel()` ends."""
    import os
    import subprocess

    def timer(at, fn, *args):
        t = threading.Timer(at, fn, args)
        t.daemon = True
        t.start()
        return t

    out = []
    for p in pauses:
        if p.what == "host":
            cmd = f"sleep {p.at_s}; kill -STOP {os.getpid()}; sleep {p.for_s}; kill -CONT {os.getpid()}"
            out.append(_Process(subprocess.Popen(["sh", "-c", cmd], start_new_session=True)))
        elif p.what == "lidar":
            out += [timer(p.at_s, urg.unplug), timer(p.at_s + p.for_s, urg.replug)]
        else:
            out.append(timer(p.at_s, rt.make_late, p.what, p.for_s))
    return out


def twin_scenario(scenario, max_time: float | None = None):
    """The scenario as the twin's sensors meet it: the paper's mathematical point obstacles
    become posts of `POST_RADIUS_M` (the LIDAR cannot see a point; collisions count against
    the posts too)."""
    world = scenario.world
    if len(world.points) and world.point_radius == 0:
        scenario = replace(scenario, world=replace(world, point_radius=POST_RADIUS_M))
    if max_time is not None:
        scenario = replace(scenario, max_time=max_time)
    return scenario


def simulated_camera(scenario, truth):
    """`Runtime(camera=...)`: the soft obstacles a forward camera sees from the true pose, put
    into the world frame with the runtime's estimate (as the camera pipeline would), or None
    when the world has none."""
    from curlnav.sim.sensors import Camera

    world = scenario.world
    if not (len(world.soft_points) or len(world.soft_circles) or world.soft_polygons):
        return None
    camera = scenario.camera or Camera()

    def soft_hits(t, est):
        x, y, th = truth()
        seen = camera.observe(world, (x, y, th))
        if not len(seen):
            return seen
        dx, dy = seen[:, 0] - x, seen[:, 1] - y
        c, s = math.cos(th), math.sin(th)
        fwd, left = c * dx + s * dy, -s * dx + c * dy  # in the robot's frame
        ce, se = math.cos(est.theta), math.sin(est.theta)
        return np.column_stack([est.x + ce * fwd - se * left, est.y + se * fwd + ce * left])

    return soft_hits


@dataclass(frozen=True)
class Pause:
    """A fault: `what` ("imu" or "uwb": that reader thread; "host": the whole host process;
    "lidar": the LIDAR's cable) stops for `for_s` seconds, `at_s` seconds into the run. A paused
    reader has taken its reading and gives it to the estimator only when it goes on (a thread
    descheduled mid-way); a paused host runs nothing (no cycle, no reading) while the world,
    the sensors and the firmware go on; a pulled LIDAR cable is put back after `for_s`."""

    what: str
    at_s: float
    for_s: float

    WHATS = ("imu", "uwb", "host", "lidar")

    def __post_init__(self) -> None:
        if self.what not in self.WHATS:
            raise ValueError(f"pause: {self.what!r} is not one of {', '.join(self.WHATS)}")
        for name in ("at_s", "for_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"pause: {name} must be a number of seconds >= 0, got {v!r}")

    @classmethod
    def parse(cls, text: str) -> "Pause":
        """WHAT@AT:FOR, e.g. imu@3:0.3 (the IMU thread, 3 s in, for 300 ms), host@5:1 or
        lidar@4:1 (the LIDAR unplugged 4 s in, plugged back 1 s later)."""
        try:
            what, rest = text.split("@")
            at, dur = rest.split(":")
            return cls(what.strip(), float(at), float(dur))
        except ValueError as exc:
            raise ValueError(
                f"--pause must be WHAT@AT:FOR (WHAT one of imu, uwb, host, lidar; AT and "
                f"FOR in seconds), got {text!r}: {exc}"
            ) from None

    def report(self, events, t0: float, physics=None) -> dict:
        """What the run did about it, from the runtime's events (times since the run's start)
        and, given the `physics` on the same clock, the wheels: when they stood still after
        the fault began (a STOP, or the firmware's time-to-live), and turned again after it."""
        start, end = t0 + self.at_s, t0 + self.at_s + self.for_s
        wheels = {}
        if physics is not None and physics.wheel_speeds:
            t = np.asarray(physics.times[1 : len(physics.wheel_speeds) + 1])
            v = np.abs(np.asarray(physics.wheel_speeds)).max(axis=1)
            still = np.flatnonzero((t >= start) & (v < 0.02))
            wheels["wheels_still_after_s"] = None if not len(still) else round(float(t[still[0]] - start), 3)
            if len(still):
                moving = np.flatnonzero((t > max(end, t[still[0]])) & (v > 0.05))
                wheels["wheels_turning_again_after_s"] = (
                    None if not len(moving) else round(float(t[moving[0]] - end), 3)
                )
        # the runtime's STOP for it: during the fault or within a second after
        stops = [e for e in events if e.kind == "stop" and start <= e.t < end + 1.0]
        first_stop = stops[0] if stops else None
        resumed = [e for e in events if e.kind == "resume" and first_stop is not None and e.t > first_stop.t]
        return {
            "pause": self.what,
            "at_s": self.at_s,
            "for_s": self.for_s,
            "stopped_after_s": None if first_stop is None else round(first_stop.t - start, 3),
            "stop_reason": None if first_stop is None else first_stop.detail,
            "drove_again_after_s": None if not resumed else round(resumed[0].t - end, 3),
            "dropped": [e.detail for e in events if e.kind == "reading_dropped" and e.t >= start],
            **wheels,
        }


def _lockstep(rt, clock: LockstepClock, physics: Physics, urg, pauses=()) -> None:
    """Drive the runtime step by step on simulated time until the physics has an outcome, with
    the `Pause` faults injected. Ctrl-C ends the run as on the robot (`rt.finish()`: STOP)."""
    pending = sorted(pauses, key=lambda p: p.at_s)
    held: dict[str, tuple[float, tuple]] = {}  # reader -> (when it goes on, its reading)
    replug_at = None  # when a pulled LIDAR cable goes back in
    next_try = -math.inf  # with no scan coming: when the loop tries the LIDAR again
    try:
        rt.start(sensor_threads=False)
        rt.poll_imu()
        rt.poll_uwb()
        next_uwb = clock.t + UWB_PERIOD_S
        while True:
            due = urg.next_scan_at()  # read before the step: the fake sends once world_t passes it
            outcome = clock.advance()
            if outcome:
                rt.outcome = f"simulation: {outcome}"
                return
            while pending and clock.t - clock.start >= pending[0].at_s - 1e-9:
                p = pending.pop(0)
                if p.what == "host":  # nothing of the host runs; the world goes on
                    end = clock.t + p.for_s
                    while clock.t < end - 1e-9:
                        if clock.advance():
                            rt.outcome = f"simulation: {physics.outcome}"
                            return
                    due = urg.next_scan_at()
                elif p.what == "lidar":
                    urg.unplug()
                    replug_at = clock.t + p.for_s
                else:
                    try:
                        held[p.what] = (clock.t + p.for_s, rt.take_reading(p.what))
                    except Exception:  # noqa: BLE001 - a failed read is the poll's to report
                        pass
            if replug_at is not None and clock.t >= replug_at - 1e-9:
                urg.replug()
                replug_at = None
            for name, (until, reading) in list(held.items()):
                if clock.t >= until - 1e-9:
                    del held[name]
                    rt.give_late(name, reading)
            if "imu" not in held:
                rt.poll_imu()
            if clock.t >= next_uwb - 1e-9:
                if "uwb" not in held:
                    rt.poll_uwb()
                next_uwb += UWB_PERIOD_S
            # a cycle when a scan is due; with none coming (the LIDAR away, its stream not
            # started again), every scan period, as the robot's loop keeps trying to read one
            stalled = due is None or clock.world_t > due + SCAN_PERIOD_S + DUE_TOLERANCE_S
            if stalled and clock.t < next_try - 1e-9:
                continue
            if stalled or clock.world_t + DUE_TOLERANCE_S >= due:
                next_try = clock.t + SCAN_PERIOD_S
                command = rt.cycle_once()
                if command is not None and command.stop and command.reason in FINAL_REASONS:
                    rt.outcome = command.reason
                    end = clock.t + SETTLE_S
                    while clock.t < end and not clock.advance():
                        pass
                    return
    except KeyboardInterrupt:
        rt.outcome = "interrupted"
    finally:
        rt.finish()


def run_twin(
    scenario,
    out: Path,
    *,
    max_time: float | None = None,
    firmware=None,
    realtime: bool = False,
    foxglove=None,
    seed: int = 1,
    planner: str = "curlnav",
    before_close=None,
    announce=lambda line: None,
    mount_x: float | None = None,
    robot_clocks: bool = True,
    pauses=(),
):
    """Run the twin of `scenario`; returns (RunResult, runtime). The run is logged to
    out/run.mcap, and served live to Foxglove at `foxglove` ("[HOST:]PORT") when given.
    `before_close(devices)` is called once the run is over and before anything is closed, with
    {"uno", "urg", "bno", "dwm", "physics", "clock", "runtime"} (for measurements that need
    the harness or the fakes still running). `mount_x`: the LIDAR's offset ahead of the robot's
    centre (default: the scenario's [twin] lidar_mount_x_m, else 0.4 of the footprint's length).

    `robot_clocks` (the default): the clocks start where a robot's do, drawn from `seed`: the
    host's monotonic clock at an uptime of hours to weeks (`robot_clocks_at(seed)`), the URG's
    24-bit time stamp and the firmware's 32-bit time_ms seconds before their wraps. `pauses`: `Pause` faults (a reader thread or the
    whole host stops for a while); the result's `faults` say what the run did about each.
    Ctrl-C ends the run as on the robot: STOP, log closed, outcome "interrupted"."""
    from curlnav.calibration.files import write_messages
    from curlnav.drivers.fakes.bno import GRAVITY, FakeBno055
    from curlnav.drivers.fakes.dwm import FakeDwm1001
    from curlnav.drivers.fakes.simlidar import sensor_pose, swept_urg_raycaster
    from curlnav.drivers.fakes.urg import FakeUrg04lx, RaycastSource
    from curlnav.guidance import GuidanceConfig
    from curlnav.runtime.config import config_from_dict
    from curlnav.runtime.live import make_sinks
    from curlnav.runtime.loop import Runtime
    from curlnav.sim.runner import RunResult, check_expectation
    from curlnav.sim.scenario import make_guidance_config
    from curlnav.sim.vuno import FirmwareLink, VirtualUno, firmware_path, plant_calibration

    scenario = twin_scenario(scenario, max_time)
    guidance = make_guidance_config(scenario, GuidanceConfig)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    clocks: dict = robot_clocks_at(seed) if robot_clocks else {"uptime_s": 0.0, "urg_ms": 0, "fw_boot_ms": 0}
    # the firmware's millisecond clock starts where the robot's clocks say (the harness sets it
    # at boot)
    uno = VirtualUno(firmware or firmware_path(), seed=seed, extra_args=["--time-ms", str(clocks["fw_boot_ms"])])
    devices = []
    recorder = rt = None
    interrupted = False
    try:
        # the lab calibration of the real robot, as the file `curlnav calibrate` writes; the
        # runtime gives it to the board at start
        link = FirmwareLink(uno)
        link.step(20)
        link.hello()
        w_common, calibration = plant_calibration(uno.params())
        calibration_file = write_messages(
            out / "motor-calibration.toml", calibration, "the virtual UNO's motor model (exact)"
        )
        radius = scenario.cruise_speed / (2.0 * math.pi * w_common)  # ratio 1 = cruise speed
        uno.set("wheel_radius", f"{radius:.9g}")
        radius = float(uno.params()["wheel_radius"])
        ticks_per_rev = _measure_ticks_per_rev(link, uno)
        clock: OffsetClock | LockstepClock
        lockstep: LockstepClock | None = None
        if realtime:
            physics = Physics(scenario, uno, radius)
            clock = OffsetClock(clocks["uptime_s"] - time.monotonic())
            sensor_clock = time.monotonic
        else:
            physics = Physics(scenario, uno, radius, epoch=clocks["uptime_s"])
            clock = lockstep = LockstepClock(uno, physics, start=clocks["uptime_s"])
            sensor_clock = lambda: lockstep.world_t  # noqa: E731
        tw = scenario.twin
        if mount_x is None:  # the LIDAR near the front, on the centre line, unless told
            mount_x = tw.get("lidar_mount_x_m", 0.4 * scenario.footprint.length)
        mount_y = tw.get("lidar_mount_y_m", 0.0)
        mount_yaw_deg = tw.get("lidar_mount_yaw_deg", 0.0)

        def truth(t=0.0):
            return physics.pose()

        lidar = scenario.lidar
        raycast = swept_urg_raycaster(
            scenario.world,
            range_noise_m=lidar.range_noise_m if lidar else 0.0,
            dropout=lidar.dropout if lidar else 0.0,
            seed=lidar.seed if lidar else seed,
        )

        def sweep_poses(t):  # the sensor's pose `before` seconds before the scan goes out
            sent = sensor_clock()
            return lambda before: sensor_pose(
                physics.pose_at(sent - before), mount_x, mount_y, math.radians(mount_yaw_deg)
            )

        urg = FakeUrg04lx(
            RaycastSource(raycast, sweep_poses), clock=sensor_clock, timestamp_start_ms=clocks["urg_ms"]
        ).start()

        # the BNO055's heading is a clockwise compass angle
        def imu_motion(t):  # the chip level, its x forward: turn rate on z; along, across, gravity
            v, omega, along = physics.motion
            return (0.0, 0.0, omega), (along, v * omega, GRAVITY)

        bno = FakeBno055(lambda t: (-math.degrees(truth()[2])) % 360.0, motion_fn=imu_motion).start()
        uwb_rng = np.random.default_rng(seed)

        def uwb_fix(t):  # the tag's fix: the true position with the DWM1001's scatter
            x, y, _ = truth()
            dx, dy = uwb_rng.normal(0.0, UWB_SIGMA_M, 2)
            return x + dx, y + dy, 0.1

        dwm = FakeDwm1001(uwb_fix).start()
        devices = [urg, bno, dwm]
        cfg = config_from_dict(
            {
                "robot": {
                    "wheel_radius_m": radius,
                    "track_m": scenario.track,
                    "ticks_per_rev": ticks_per_rev,
                    "length_m": scenario.footprint.length,
                    "width_m": scenario.footprint.width,
                    "max_speed_mps": scenario.cruise_speed,
                },
                "lidar": {"port": urg.path, "mount_x_m": mount_x, "mount_y_m": mount_y, "mount_yaw_deg": mount_yaw_deg},
                "imu": {"port": bno.path},
                "uwb": {"port": dwm.path},
                "firmware": {"port": uno.pty, "ttl_ms": 300, "calibration": str(calibration_file)},
                "guidance": {
                    "planner": planner,
                    "cruise": 1.0,
                    # the robot aims inside the judged circle: its estimate is off by
                    # centimetres, and the judge goes by the true pose
                    "goal_tolerance_m": 0.5 * scenario.goal_tolerance,
                    "alignment_distance_m": 0.5,
                    "alignment_speed": 0.3,
                },
            }
        )
        # lockstep: a cycle reads its scan only once the fake has been due to send it, so the
        # read waits for the fake's thread, however loaded the machine (a wall-clock 0.2 s
        # there made a busy machine's runs lose the LIDAR, and differ from run to run)
        rt = Runtime(
            cfg,
            scenario.target,
            guidance=guidance,
            clock=clock,
            camera=simulated_camera(scenario, truth),
            lidar_timeout_s=0.2 if realtime else LOCKSTEP_LIDAR_TIMEOUT_S,
        )
        recorder = make_sinks(
            out / "run.mcap",
            scenario.target,
            rt.cycle.guidance_config,
            foxglove,
            mount=rt.mount,
            config=cfg,
            announce=announce,
        )
        rt.recorder = recorder
        if recorder is not None:  # the true pose, each step, on the runtime's clock

            def record_truth(x, y, theta, v, omega):
                recorder.truth(rt.clock.now(), x, y, theta, v, omega)

            physics.on_pose = record_truth

        def mode():
            return (rt.last_command.mode or "stop") if rt.last_command else "stop"

        if realtime:
            uno.command("run-realtime 1")
            ph = threading.Thread(target=physics.run, args=(mode,), daemon=True)
            ph.start()
            faults = _realtime_pauses(rt, urg, pauses)
            try:
                rt.run(duration_s=scenario.max_time + 5.0, until=lambda: not ph.is_alive())
            finally:
                for f in faults:
                    f.cancel()
            physics.stop()
            ph.join(5)
            if physics.error is not None:
                raise physics.error
            period = physics.period
            t0 = rt.started_at
        else:
            assert lockstep is not None  # made with the lockstep clock above
            lockstep.port, lockstep.mode = rt.firmware, mode
            _lockstep(rt, lockstep, physics, urg, pauses)
            period = lockstep.step_s
            t0 = lockstep.start
        if rt.outcome == "interrupted":
            physics.outcome = "interrupted"
        elif not physics.outcome:
            # the runtime stopped where it believed the target was, outside the judged circle
            physics.outcome = {"target reached": "stopped-short", "no way through": "no-way-through"}.get(
                rt.outcome, "timeout"
            )
        rt.clocks = dict(clocks, lidar_timestamp_wraps=rt.lidar.stats.timestamp_wraps)
        rt.faults = [p.report(rt.events, t0, None if realtime else physics) for p in pauses]
    except KeyboardInterrupt:  # outside the runtime's loop (which ends itself): end it too
        interrupted = True
        if rt is not None:
            rt.outcome = "interrupted"
            rt.finish()
            physics.outcome = "interrupted"
            period = physics.period if realtime else STEP_S
            rt.clocks, rt.faults = clocks, []
        if before_close is not None:
            before_close(
                {"uno": uno, "urg": urg, "bno": bno, "dwm": dwm, "physics": physics, "clock": clock, "runtime": rt}
            )
    finally:
        if recorder is not None:
            recorder.close()
        for dev in devices:
            dev.close()
        uno.close()

    if interrupted and rt is None:
        raise KeyboardInterrupt
    assert rt is not None  # any other failure before the runtime existed has been raised
    guide_ns = np.asarray(rt.stats.timing_s["guide"]) * 1e9
    result = RunResult(
        scenario=replace(scenario, dt=period),
        plant=f"firmware (virtual UNO, {'real time' if realtime else 'lockstep'})",
        outcome=physics.outcome,
        poses=np.array(physics.poses),
        modes=physics.modes,
        mode_switches=sum(a != b for a, b in zip(physics.modes, physics.modes[1:]) if {a, b} == {"sparse", "dense"}),
        compute_ns=guide_ns,
        wheel_speeds=np.array(physics.wheel_speeds).reshape(-1, 2),
        first=None,
        first_hard=np.empty((0, 2)),
        first_soft=np.empty((0, 2)),
        config=rt.cycle.guidance_config,
        collision_pose=physics.collision_pose,
    )
    result.expectation_problems = check_expectation(result)
    return result, rt


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "twin",
        help="the whole robot's digital twin: runtime, drivers, firmware, simulated world",
        description="Run the robot runtime with its real drivers against the fake URG-04LX, "
        "BNO055 and DWM1001 and the firmware in the virtual UNO, the scenario's world and "
        "kinematics closing the loop, in lockstep on simulated time (or paced to real time "
        "with --realtime). Writes trajectory.png and "
        "result.json like `curlnav sim`.",
    )
    p.add_argument("scenario", help="a packaged scenario name or a path to a .toml")
    p.add_argument(
        "--out", type=Path, metavar="DIR", help="output folder (default out/twin/SCENARIO, replaced by each run)"
    )
    from curlnav.clikit import add_force_option, add_planner_option

    add_force_option(p)
    p.add_argument(
        "--max-time", type=float, metavar="S", help="stop after S seconds (simulated; wall seconds with --realtime)"
    )
    add_foxglove_option(p)
    add_planner_option(p, "the runtime's planner (paper: the paper's guidance and steering as printed)")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="run paced to the wall clock with the runtime's own threads, as on the "
        "robot (default: lockstep on simulated time, deterministic)",
    )
    p.add_argument(
        "--pause",
        type=_pause,
        action="append",
        default=[],
        metavar="WHAT@AT:FOR",
        help="a fault: the IMU or UWB reader thread (imu, uwb) or the whole host "
        "(host) stops, or the LIDAR's cable is pulled (lidar), for FOR seconds, AT seconds "
        "into the run (repeatable); result.json's faults say what the run did",
    )
    p.add_argument(
        "--zero-clocks",
        action="store_true",
        help="start every clock at 0 (default: where a robot's are, an uptime of "
        "hours to weeks, the LIDAR's time stamp and the firmware's time_ms near their wraps)",
    )
    p.add_argument("--seed", type=int, default=1, help="seed of the clocks' start and the sensors' noise (default 1)")
    add_log_level_option(p)
    p.set_defaults(func=main)


def _pause(text: str) -> Pause:
    try:
        return Pause.parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def main(args: argparse.Namespace) -> int:
    from curlnav.drivers import DriverError
    from curlnav.runtime.firmware_port import FirmwareLinkLost
    from curlnav.runtime.firmware_setup import FirmwareSetupError
    from curlnav.runtime.live import LiveViewError, describe
    from curlnav.sim.cli import open_scenario, report_expectation
    from curlnav.sim.plot import plot_trajectory
    from curlnav.sim.vuno import VunoError

    scenario, out = open_scenario(
        "twin",
        args.scenario,
        args.max_time,
        args.out,
        results=("result.json", "trajectory.png", "run.mcap"),
        force=args.force,
    )
    out.mkdir(parents=True, exist_ok=True)
    log_file = configure_logging(args.log_level, out / "run.log")
    try:
        result, rt = run_twin(
            scenario,
            out,
            max_time=args.max_time,
            realtime=args.realtime,
            foxglove=args.foxglove,
            announce=print,
            planner=args.planner,
            seed=args.seed,
            robot_clocks=not args.zero_clocks,
            pauses=args.pause,
        )
    except (VunoError, LiveViewError, FirmwareSetupError, DriverError, FirmwareLinkLost) as exc:
        return runtime_failure(f"twin: {exc}")
    except KeyboardInterrupt:  # before the runtime existed: nothing moved, nothing to stop
        (out / "result.json").write_text(json.dumps({"outcome": "interrupted"}) + "\n")
        print(f"interrupted before the run began; numbers: {out / 'result.json'}")
        return EXIT_INTERRUPTED
    summary = result.summary()
    summary["runtime"] = twin_runtime_summary(rt, args.planner)
    (out / "result.json").write_text(json.dumps(summary, indent=2) + "\n")
    png = plot_trajectory(result, out / "trajectory.png")
    t = summary["runtime"]["timing_ms"].get("total", {})
    print(
        f"{scenario.name} (twin): {summary['outcome']} in {summary['simulated_time_s']:g} s, "
        f"path {summary['path_length_m']:.2f} m, straight line {summary['straight_line_m']:.2f} m,"
        f" {rt.stats.cycles} cycles, {rt.stats.drives} DRIVE, {rt.stats.stops} STOP, "
        f"scan->DRIVE written median {t.get('median_ms', float('nan')):.2f} ms "
        f"p99 {t.get('p99_ms', float('nan')):.2f} ms"
    )
    print(f"picture: {png}")
    print(f"numbers: {out / 'result.json'}")
    print(describe(rt.recorder))
    print(f"log: {log_file}")
    if summary["outcome"] == "interrupted":
        return EXIT_INTERRUPTED
    return report_expectation(result)


def twin_runtime_summary(rt, planner: str) -> dict:
    """result.json's "runtime": counts, timings, events, clocks and what each fault did."""
    ekf = rt.estimator.ekf
    return {
        "planner": planner,
        "outcome": rt.outcome,
        "cycles": rt.stats.cycles,
        "drives": rt.stats.drives,
        "stops": rt.stats.stops,
        "stale_scans_skipped": rt.lidar.stats.stale_skipped,
        "dropped_scans": rt.lidar.stats.dropped_scans,
        "firmware_bad_frames": rt.firmware.bad_frames,
        "telemetry_rejected": rt.firmware.telemetry_rejected,
        "uwb_rejected": ekf.rejected_uwb,
        "uwb_reseeded": ekf.reseeded_uwb,
        "readings_dropped": dict(rt.rejected_readings),
        "self_hits": rt.self_hits,
        "clocks": getattr(rt, "clocks", {}),
        "faults": getattr(rt, "faults", []),
        "timing_ms": rt.stats.summary(),
        "events": [[round(e.t, 3), e.kind, e.detail] for e in rt.events],
    }
