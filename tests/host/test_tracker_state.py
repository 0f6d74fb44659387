"""The mover tracker's state in two flat arrays (kernels.tracker_state / tracker_views) and the
one short kernel call of its cycle (kernels.track_scan): the layout, the growth, the LIDAR's
mount worked out in the kernel, the inputs it does not take as they are, the answer of a cycle
where nothing moves; and the free-space test's shortcuts (the next beams either side, a hit
between two beams, the quick count of side beams) against the plain test they stand for."""

import math

import numpy as np
import pytest
from bitwise import same_bits
from hypothesis import given, settings
from hypothesis import strategies as st

from curlnav.bench.worlds import generate
from curlnav.planners import kernels as K
from curlnav.planners.base import Observation
from curlnav.planners.tracking import SCANS, MoverTracker
from curlnav.sim.sensors import Lidar

M = K.MAX_SIDE
TWO_PI = 2 * math.pi
FIELDS = ("fixed", "moving", "predicted", "velocities", "moving_velocity", "coasted", "coasted_velocity")
FAST = settings(max_examples=80, deadline=None)


# --- the layout -------------------------------------------------------------------------------


@pytest.mark.parametrize("slots, width, room", [(3, 2 + 2 * M, 0), (SCANS + 1, 720 + 2 * M, 720), (5, 40, 17)])
def test_the_views_cover_the_state_once_each(slots, width, room):
    """Every element of both arrays past their numbers is in exactly one view, each view of
    the shape it is named for."""
    fstate, istate = K.tracker_state(slots, width, room, (0.8, 0.3, 0.12, 0.12, 0.25, 0.8))
    meta, beams, cand_centre, centres, imeta, cells, cand, on_free = K.tracker_views(fstate, istate)
    assert meta.shape == (slots, 6) and beams.shape == (slots, 4, width)
    assert cand_centre.shape == centres.shape == (room, 2)
    assert imeta.shape == (slots, 3) and cells.shape == (slots, room) and cand.shape == (room, 5)
    assert on_free.shape == (room,)
    fstate[K.F_HEAD :] = 0.0
    istate[K.I_HEAD :] = 0
    for view in (meta, beams, cand_centre, centres):
        assert view.base is fstate or view.base.base is fstate
        view += 1.0
    for view in (imeta, cells, cand, on_free):
        view += 1
    assert (fstate[K.F_HEAD :] == 1.0).all() and (istate[K.I_HEAD :] == 1).all()
    assert fstate[K.F_LOOKBACK : K.F_MAX_SIZE + 1].tolist() == [0.8, 0.3, 0.12, 0.12, 0.25, 0.8]
    assert fstate[K.F_RANGE_MAX] == math.inf and istate[K.I_SLOTS : K.I_ROOM + 1].tolist() == [slots, width, room]
    assert istate[K.I_HEAD_SLOT] == istate[K.I_COUNT] == istate[K.I_HAS_T] == istate[K.I_CENTRES] == 0


def test_the_tracker_keeps_its_time_and_reach_in_the_state():
    tracker = MoverTracker()
    assert tracker.prev_t is None and tracker.range_max == math.inf
    angles, ranges = np.linspace(-2.0, 2.0, 30), np.full(30, 2.0)
    tracker.update(3.25, np.array([0.0, 0.0, 0.0]), angles, ranges, np.zeros((0, 2)), 5.6)
    assert tracker.prev_t == 3.25 and tracker.range_max == 5.6
    tracker.update(3.5, np.array([0.0, 0.0, 0.0]), angles, ranges, np.zeros((0, 2)), 5.6)
    assert tracker._f[K.F_DT] == 3.5 - 3.25
    tracker.reset()
    assert tracker.prev_t is None and tracker.range_max == math.inf and tracker.newest_slot() == -1


def _drive(per_beam: bool, seed: int, steps: int = 60, grow_at: int = -1):
    """A robot weaving up a moving-obstacle world (movers in view), one cycle every 0.1 s:
    each cycle's (t, pose, angles, ranges, hits, reach); at cycle `grow_at` and after, scans
    with twice the beams and hits."""
    nav = generate("dynamic", 6, seed=1)[3]
    lidar = Lidar(fov_deg=240.0, steps=341, max_range_m=5.6, range_noise_m=0.01, dropout=0.02, seed=seed)
    fine = Lidar(fov_deg=240.0, steps=681, max_range_m=5.6, range_noise_m=0.01, dropout=0.02, seed=seed)
    rng = np.random.default_rng(seed)
    pose = np.array(nav.start, dtype=float)
    for k in range(steps):
        t = 7.0 + 0.1 * k
        th = pose[2] + 0.3 * rng.normal()
        pose = pose + np.array([0.05 * math.cos(th), 0.05 * math.sin(th), 0.1 * rng.normal()])
        sensor = fine if 0 <= grow_at <= k else lidar
        if per_beam:
            at = np.array([pose + np.array([0.0, 0.5 * o, 0.8 * o]) for o in sensor.beam_offsets_s])
            ranges = sensor.sweep(nav.world, at, t - sensor.period_s)
        else:
            at = pose.copy()
            ranges = sensor.scan(nav.world, pose, t)
        yield t, at, sensor.angles, ranges, sensor.hits(ranges, at), sensor.max_range_m


@pytest.mark.parametrize("per_beam", [False, True])
def test_a_state_grown_mid_run_answers_as_one_big_from_the_start(per_beam):
    """Finer scans from cycle 25 on: the state grows (the kept scans, the numbers, the
    centres of last cycle's movers copied over) and the tracker goes on answering as one
    that had the room from the start."""
    grown, big = MoverTracker(), MoverTracker()
    big._room(681, 4 * 681)
    movers = 0
    for args in _drive(per_beam, seed=4, grow_at=25):
        got, want = grown.update(*args), big.update(*args)
        for name in FIELDS:
            assert same_bits(getattr(got, name), getattr(want, name)), (name, args[0])
        assert [tr[:5] for tr in grown.prev] == [tr[:5] for tr in big.prev]
        movers += len(got.moving)
    assert grown._beams_room == 681 and movers > 0


# --- the pose and the mount -------------------------------------------------------------------


@FAST
@given(
    st.floats(-50.0, 50.0),
    st.floats(-50.0, 50.0),
    st.floats(-10.0, 10.0),
    st.sampled_from([(0.0, 0.0), (0.2, 0.0), (0.12, -0.05), (-0.3, 0.07)]),
)
def test_the_mount_in_the_kernel_is_observation_sensor_pose(x, y, heading, mount):
    """update(pose, sensor=mount) keeps the scan as cast from Observation.sensor_pose: the
    same bits (math.cos and sin, the same sums in the same order)."""
    angles = np.linspace(-2.0, 2.0, 12)
    pose = np.array([x, y, heading])
    obs = Observation(0.0, pose, np.zeros(2), np.zeros(2), angles, np.ones(12), np.zeros((0, 2)), sensor=mount)
    a, b = MoverTracker(), MoverTracker()
    a.update(1.0, obs.pose, angles, obs.ranges, np.zeros((0, 2)), 5.0, obs.sensor)
    b.update(1.0, obs.sensor_pose(), angles, obs.ranges, np.zeros((0, 2)), 5.0)
    slot = a.newest_slot()
    assert same_bits(a._meta[slot], b._meta[slot])
    assert same_bits(a._meta[slot, [K.SLOT_X, K.SLOT_Y, K.SLOT_TH]], obs.sensor_pose())


def test_a_mount_with_beam_poses_is_not_applied_again():
    """With a pose per beam, those are the LIDAR's already: `sensor` changes nothing."""
    angles = np.linspace(-2.0, 2.0, 20)
    poses = np.column_stack([np.linspace(0.0, 0.1, 20), np.zeros(20), np.linspace(0.0, 0.2, 20)])
    a, b = MoverTracker(), MoverTracker()
    a.update(1.0, poses, angles, np.ones(20), np.zeros((0, 2)), 5.0, (0.2, 0.05))
    b.update(1.0, poses, angles, np.ones(20), np.zeros((0, 2)), 5.0)
    slot = a.newest_slot()
    assert same_bits(a._meta[slot], b._meta[slot])
    kept = (K.FAR, K.POX, K.POY)
    assert same_bits(a._beams[slot, kept, : 20 + 2 * M], b._beams[slot, kept, : 20 + 2 * M])
    assert same_bits(a._beams[slot, K.PHI, :20], b._beams[slot, K.PHI, :20])
    assert a._imeta[slot, K.SLOT_PER_BEAM] == 1


# --- inputs ---------------------------------------------------------------------------------------


def test_other_inputs_are_converted_with_the_same_answers_and_no_compile():
    """A tuple or list pose, list hits, float32 and read-only arrays, an int clock and reach:
    the same answers as float64 arrays, the kernels compiled by warm_up only (track_scan
    refuses other types at once; the tracker then converts that caller's inputs)."""
    K.ensure_ready()
    before = K.signature_count()
    usual, other = MoverTracker(), MoverTracker()
    for k, (t, pose, angles, ranges, hits, reach) in enumerate(_drive(False, seed=2, steps=30)):
        if k % 3 == 0:
            odd_pose: object = tuple(pose.tolist())
        elif k % 3 == 1:
            odd_pose = pose.tolist()
        else:
            odd_pose = pose.copy()
            odd_pose.flags.writeable = False
        ro = ranges.copy()
        ro.flags.writeable = False
        got = other.update(t, odd_pose, angles.astype(np.float32).astype(np.float64), ro, hits.tolist(), int(reach))
        want = usual.update(t, pose, angles, ranges, hits, float(int(reach)))
        for name in FIELDS:
            assert same_bits(getattr(got, name), getattr(want, name)), (name, k)
    assert not other._usual_types and usual._usual_types
    assert K.signature_count() == before


@pytest.mark.parametrize(
    "pose, message",
    [
        (np.zeros(2), r"a pose must be \(x, y, heading\), got shape \(2,\)"),
        ((0.0, 0.0, 0.0, 1.0), r"a pose must be \(x, y, heading\), got shape \(4,\)"),
        (np.zeros((20, 2)), r"one \(x, y, heading\) per beam \(20, 3\), got \(20, 2\)"),
        (np.zeros((2, 2, 3)), r"a pose must be \(x, y, heading\), got shape \(2, 2, 3\)"),
    ],
)
def test_bad_poses_are_refused_with_what_is_wrong(pose, message):
    tracker = MoverTracker()
    with pytest.raises(ValueError, match=message):
        tracker.update(0.0, pose, np.linspace(-1.0, 1.0, 20), np.ones(20), np.zeros((0, 2)))
    assert tracker.prev_t is None and tracker.newest_slot() == -1  # nothing kept


# --- a cycle where nothing moves ------------------------------------------------------------------


def test_a_cycle_where_nothing_moves_refills_the_trackers_own_answer():
    """No older scan yet, then a fixed world: every answer is the same object, `fixed` the
    cycle's hits themselves and nothing else; a cycle with movers answers with a new one."""
    nav = generate("forest", 2, seed=2)[1]
    lidar = Lidar(fov_deg=270.0, steps=720, max_range_m=10.0)
    tracker = MoverTracker()
    pose = np.array(nav.start, dtype=float)
    answers = []
    for k in range(20):
        ranges = lidar.scan(nav.world, pose, 5.0 + 0.05 * k)
        hits = lidar.hits(ranges, pose)
        out = tracker.update(5.0 + 0.05 * k, pose, lidar.angles, ranges, hits, 10.0)
        assert out.fixed is hits and len(out.moving) == len(out.coasted) == len(out.predicted) == 0
        assert len(out.velocities) == len(out.moving_velocity) == len(out.coasted_velocity) == 0
        answers.append(out)
        pose = pose + np.array([0.02, 0.01, 0.01])
    assert all(out is answers[0] for out in answers) and tracker.moving_hits == 0
    moving = MoverTracker()
    outs = [moving.update(*args) for args in _drive(False, seed=3, steps=40)]
    assert any(len(out.moving) for out in outs)
    assert all(out is not moving._still for out in outs if len(out.moving))


# --- the free-space test's shortcuts ----------------------------------------------------------------


def free_reference(hits, x, y, th, angles, ranges, free_margin, range_max):
    """MoverTracker._on_free_space with one pose for the scan, plainly: the beam nearest the
    hit's bearing (math.atan2 from the LIDAR), the hit in the scan and within reach, and
    every beam within free_margin of it, sideways (ceil(atan2(free_margin, r) / res), one to
    MAX_SIDE each side; outside the scan: not free), returning from beyond it."""
    n = len(angles)
    a0, res = float(angles[0]), (float(angles[-1]) - float(angles[0])) / (n - 1)
    far = [v if math.isfinite(v) else math.inf for v in ranges.tolist()]
    out = []
    for hx, hy in hits.tolist():
        dx, dy = hx - x, hy - y
        idx = int(np.rint(((math.atan2(dy, dx) - th - a0) % TWO_PI) / res))
        r = math.sqrt(dx * dx + dy * dy)
        if not (0 <= idx < n and r + free_margin < range_max and far[idx] > r + free_margin):
            out.append(False)
            continue
        side = int(min(max(math.ceil(math.atan2(free_margin, r) / res), 1), M))
        out.append(all(0 <= j < n and far[j] > r + free_margin for j in range(idx - side, idx + side + 1)))
    return np.array(out, dtype=bool)


@pytest.mark.parametrize("seed", range(5))
def test_free_in_scan_shortcuts_are_the_plain_test(seed):
    """A scan of long and short returns side by side (so that the next beam either side
    decides), hits along beams, between two beams within a hair of the middle (the bearing
    may round to either), at distances where the count of side beams changes, and at the
    returns themselves: the plain test's flags, each one."""
    rng = np.random.default_rng(seed)
    n = 200
    angles = np.linspace(-2.2, 2.2, n)
    res = (angles[-1] - angles[0]) / (n - 1)
    ranges = np.where(rng.random(n) < 0.5, rng.uniform(0.5, 2.0, n), rng.uniform(4.0, 6.0, n))
    ranges[rng.random(n) < 0.1] = np.nan
    x, y, th = 0.4, -0.3, 0.7
    fm = 0.12
    k = rng.integers(0, n, 600).astype(float)
    k[200:400] += 0.5 + rng.choice([-3e-5, -1e-9, 0.0, 1e-9, 3e-5], 200)  # between two beams
    r = rng.uniform(0.1, 6.0, 600)
    side_turns = np.arange(1, M + 1) * res  # where ceil(atan2(fm, r) / res) steps: r = fm / tan(j res)
    r[400:500] = fm / np.tan(rng.choice(side_turns, 100)) * (1.0 + rng.choice([-1e-9, 0.0, 1e-9, 1e-3], 100))
    on_return = rng.integers(0, n, 100)
    r[500:] = np.where(np.isfinite(ranges[on_return]), ranges[on_return], 3.0) - rng.uniform(-0.2, 0.2, 100)
    k[500:] = on_return
    a = th + angles[0] + res * k
    hits = np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])
    tracker = MoverTracker()
    tracker.update(0.0, (x, y, th), angles, ranges, np.empty((0, 2)), 5.5)
    got = tracker._on_free_space(hits, tracker.newest_slot())
    want = free_reference(hits, x, y, th, angles, ranges, fm, 5.5)
    assert 20 < got.sum() < len(got) - 20
    np.testing.assert_array_equal(got, want)


@FAST
@given(
    st.one_of(st.floats(0.0, 30.0), st.sampled_from([0.0, 1e-300, 5e-324, 1e-6])),
    st.sampled_from([0.0, 0.05, 0.12, 0.3, 1.0]),
    st.sampled_from([math.radians(0.25), math.radians(0.375), math.radians(0.5), math.radians(1.0), 0.0044]),
)
def test_side_beams_are_the_exact_count(r, free_margin, res):
    want = min(max(math.ceil(math.atan2(free_margin, r) / res), 1), M)
    assert K._side_beams(r, free_margin, res) == float(want)


def test_side_beams_at_the_steps():
    """Distances a hair either side of where the count steps up (fm / tan(j res)): the quick
    atan2 cannot tell these apart, math.atan2 decides."""
    fm, res = 0.12, math.radians(0.375)
    for j in range(1, M + 1):
        r0 = fm / math.tan(j * res)
        for r in (np.nextafter(r0, 0.0), r0, np.nextafter(r0, math.inf), r0 * (1 - 1e-7), r0 * (1 + 1e-7)):
            want = min(max(math.ceil(math.atan2(fm, r) / res), 1), M)
            assert K._side_beams(float(r), fm, res) == float(want), (j, r)


@pytest.mark.parametrize("frame", ["world", "odometry"])
def test_the_planner_hands_the_tracker_its_lidars_pose(frame):
    """CurlnavPlanner.step gives the tracker the robot's pose and the LIDAR's mount (no beam
    poses): the scan kept is cast from Observation.sensor_pose, or in the odometry frame from
    odom_sensor_poses."""
    from curlnav.planners import make_planner
    from curlnav.planners.base import OdomScan

    planner = make_planner("curlnav")
    pose, goal = np.array([1.0, 2.0, 0.4]), np.array([6.0, 2.0])
    planner.reset(pose, goal)
    angles = np.linspace(-2.0, 2.0, 40)
    ranges = np.full(40, 3.0)
    odom = OdomScan(np.array([-4.0, 7.5, 1.9]), np.zeros((0, 2))) if frame == "odometry" else None
    obs = Observation(
        10.0, pose, np.zeros(2), goal, angles, ranges, np.zeros((0, 2)), sensor=(0.2, -0.05), range_max=5.0, odom=odom
    )
    planner.step(obs)
    tracker = planner.tracker
    assert tracker is not None
    want = obs.sensor_pose() if odom is None else np.array(obs.odom_sensor_poses())
    assert same_bits(tracker._meta[tracker.newest_slot(), [K.SLOT_X, K.SLOT_Y, K.SLOT_TH]], want)
