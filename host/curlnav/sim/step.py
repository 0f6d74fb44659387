"""The world step: one control period of a simulated robot, the same for every simulation.

    plant (multipliers -> wheel speeds) -> kinematics (one Euler step per sub-step)
      -> the footprint swept along the move against the hard geometry -> contact -> goal

`WorldStep` is what the simulator (`curlnav sim`), the navigation benchmark and the digital
twin move their robot with. A period is cut into `substeps` sub-steps; each is swept (no corner
of the footprint jumps more than half its smaller side between two checked poses), so a thin
obstacle cannot be passed through. The period ends early at the first contact (the robot stops
at the first pose of the sweep that touches) or when the robot is within the goal radius.

Movers are checked where they are at each swept pose's own moment (a step starts at the time
`t` its caller gives). Every contact is attributed: it counts against the robot when the robot
was moving towards the obstacle, that is when the velocity of the robot's touching point along
the contact normal (from the robot into the obstacle) exceeds `FAULT_SPEED_MPS` and the two are
closing along it. Fixed geometry always counts against the robot (only the robot moved). A
mover that runs into a robot standing still, backing away or crossing its path is a contact
"with the robot stopped", reported apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from curlnav.geometry import wrap_angle
from curlnav.sim.kinematics import DiffDriveState, euler_step
from curlnav.sim.plant import Plant
from curlnav.sim.world import Footprint, World

#: A robot whose touching point moves towards the obstacle faster than this (m/s, along the
#: contact normal) at contact was driving into it: 5 cm/s is above the plant's creep and the
#: estimate's noise, far below any speed the planners drive at.
FAULT_SPEED_MPS = 0.05


@dataclass
class Move:
    """What one period did to the robot."""

    state: DiffDriveState  # where the robot is now (at the contact, when it touched)
    wheels: tuple[float, float]  # wheel speeds of the last sub-step, m/s
    elapsed: float  # s of the period used: all of it unless it ended at a contact or the goal
    travelled: float  # path length of the reference point, m (up to the contact)
    contact: np.ndarray | None = None  # (3,) the first pose at which the footprint touches
    contact_speed: float | None = None  # signed forward speed at the contact, m/s (< 0: backing)
    reached: bool = False  # within the goal radius at the end of a sub-step
    contact_time: float | None = None  # s, the world's time of the contact
    contact_with: str | None = None  # "fixed" (static geometry) or "mover N" (index in world.movers)
    # The robot's touching point's speed along the contact normal, towards the obstacle (m/s),
    # and the closing speed (the robot's minus the mover's, along the same normal).
    approach_speed: float | None = None
    closing_speed: float | None = None
    against_robot: bool | None = None  # the robot drove into it (see the module's rule)

    @property
    def collided(self) -> bool:
        return self.contact is not None


def swept_poses(p0: np.ndarray, p1: np.ndarray, footprint: Footprint) -> np.ndarray:
    """Poses along one move, close enough that the footprint cannot jump over a thin obstacle:
    no corner travels more than half the footprint's smaller side between two of them."""
    half_diag = 0.5 * math.hypot(footprint.length, footprint.width)
    dtheta = wrap_angle(float(p1[2] - p0[2]))
    travel = math.hypot(p1[0] - p0[0], p1[1] - p0[1]) + half_diag * abs(dtheta)
    n = max(1, math.ceil(travel / (0.5 * min(footprint.length, footprint.width))))
    f = np.linspace(0.0, 1.0, n + 1)[1:, None]
    xy = p0[:2] + f * (p1[:2] - p0[:2])
    return np.column_stack([xy, p0[2] + f[:, 0] * dtheta])


class WorldStep:
    """Moves a robot of `footprint` and `track` through `world` towards `goal`.

    plant: turns the multipliers of `__call__` into wheel speeds (None for a robot whose wheel
    speeds come from elsewhere, such as the virtual UNO's emulated motors: it calls `move`).
    """

    def __init__(
        self,
        world: World,
        footprint: Footprint,
        track: float,
        goal,
        goal_radius: float,
        plant: Plant | None = None,
        substeps: int = 1,
    ):
        if substeps < 1:
            raise ValueError(f"substeps must be at least 1, got {substeps}")
        self.world, self.footprint, self.track = world, footprint, float(track)
        self.goal = (float(goal[0]), float(goal[1]))
        self.goal_radius = float(goal_radius)
        self.plant, self.substeps = plant, int(substeps)

    def __call__(self, state: DiffDriveState, left: float, right: float, dt: float, t: float = 0.0) -> Move:
        """One control period of `dt` seconds from time `t` with the wheel multipliers (left, right)."""
        if self.plant is None:
            raise ValueError("this world step has no plant: give wheel speeds to move()")
        sub_dt = dt / self.substeps
        travelled = 0.0
        for j in range(self.substeps):
            v_left, v_right = self.plant.apply(left, right, sub_dt)
            move = self.move(state, v_left, v_right, sub_dt, t + j * sub_dt)
            travelled += move.travelled
            if move.collided or move.reached or j == self.substeps - 1:
                move.elapsed += j * sub_dt
                move.travelled = travelled
                return move
            state = move.state
        raise AssertionError("unreachable")

    def move(self, state: DiffDriveState, v_left: float, v_right: float, dt: float, t: float = 0.0) -> Move:
        """One sub-step of `dt` seconds from time `t` at the wheel speeds (m/s): kinematics,
        sweep (movers at each swept pose's time), goal."""
        new = euler_step(state, v_left, v_right, self.track, dt)
        p0, p1 = np.array(state.pose), np.array(new.pose)
        sweep = swept_poses(p0, p1, self.footprint)
        times = t + dt * np.arange(1, len(sweep) + 1) / len(sweep)
        touching = self.world.collides(self.footprint, sweep, times)
        if touching.any():
            k = int(np.argmax(touching))
            contact = sweep[k]
            at = DiffDriveState(float(contact[0]), float(contact[1]), float(contact[2]), new.v, new.omega)
            move = Move(
                at,
                (v_left, v_right),
                dt,
                math.hypot(*(contact[:2] - p0[:2])),
                contact=contact,
                contact_speed=0.5 * (v_left + v_right),
                contact_time=float(times[k]),
            )
            self._attribute(move)
            return move
        reached = math.dist(new.pose[:2], self.goal) <= self.goal_radius
        return Move(new, (v_left, v_right), dt, math.hypot(*(p1[:2] - p0[:2])), reached=reached)

    def _attribute(self, move: Move) -> None:
        """Who drove into whom at `move`'s contact (see the module's rule)."""
        pose, t = move.contact, move.contact_time
        assert pose is not None and t is not None  # called for a move that made contact
        if self.world.collides_static(self.footprint, pose)[0]:
            move.contact_with, move.against_robot = "fixed", True
            return
        touching = np.flatnonzero(self.world.mover_contacts(self.footprint, pose, t)[0])
        state = move.state
        best = None
        for m in touching:
            approach, closing = contact_speeds(
                pose,
                state.v,
                state.omega,
                self.footprint,
                self.world.movers_at(t)[m],
                self.world.mover_velocities(t)[m],
            )
            if best is None or approach > best[1]:
                best = (int(m), approach, closing)
        assert best is not None  # not the fixed geometry: a mover is touching
        who, approach, closing = best
        move.contact_with = f"mover {who}"
        move.approach_speed, move.closing_speed = approach, closing
        move.against_robot = approach > FAULT_SPEED_MPS and closing > 0


def contact_speeds(pose, v: float, omega: float, footprint: Footprint, circle, circle_velocity) -> tuple[float, float]:
    """(approach, closing) of a robot at `pose` moving at (v, omega) touching `circle` (x, y, r)
    that moves at `circle_velocity`: the robot's touching point's velocity along the contact
    normal (robot -> circle centre), and the robot's minus the circle's along it; m/s."""
    x, y, heading = (float(a) for a in pose)
    c, s = math.cos(heading), math.sin(heading)
    dx, dy = float(circle[0]) - x, float(circle[1]) - y
    u, w = c * dx + s * dy, -s * dx + c * dy  # the centre in the robot's frame
    a, b = footprint.length / 2, footprint.width / 2
    pu, pw = min(max(u, -a), a), min(max(w, -b), b)  # the nearest point of the body
    nu, nw = u - pu, w - pw
    if math.hypot(nu, nw) < 1e-9:  # the centre inside the body: normal from the robot's centre
        nu, nw = u, w
    norm = math.hypot(nu, nw) or 1.0
    nu, nw = nu / norm, nw / norm
    # Body-frame velocity of the touching point: forward v plus the turn omega x p.
    vu, vw = v - omega * pw, omega * pu
    approach = vu * nu + vw * nw
    # The circle's velocity in the robot's frame, along the same normal.
    cvx, cvy = float(circle_velocity[0]), float(circle_velocity[1])
    along = (c * cvx + s * cvy) * nu + (-s * cvx + c * cvy) * nw
    return approach, approach - along
