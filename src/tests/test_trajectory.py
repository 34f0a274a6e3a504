"""sdfc.trajectory: synchronised trapezoids, exact timing, continuity, stop/hold, validation."""
import math
import random

import pytest

from sdfc.errors import TrajectoryError
from sdfc.trajectory import (JOINTS, NOMINAL_SPEED_RAD_S, JointLimits, RampAccels, RampTimes, Trajectory,
                             TrajectoryGenerator)

DEG = math.pi / 180.0
EXACT = 1e-9


@pytest.fixture(scope="module")
def limits():
    return JointLimits.from_description(4.0)


@pytest.fixture
def gen(limits):
    return TrajectoryGenerator(limits, RampTimes(0.5, 1.0))


def zeros():
    return [0.0] * 7


def goal_to(gen, q, **kw):
    return gen.make_goal(JOINTS, [q], **kw)


def fine_samples(traj, t0, t1, dt=1e-4):
    n = int(round((t1 - t0) / dt))
    return [(t0 + i * dt, *traj.sample(t0 + i * dt)) for i in range(n + 1)]


def assert_continuous(traj, t0, t1, dt=1e-4):
    """q_d and qd_d change by no more than their derivative bounds over each fine step."""
    samples = fine_samples(traj, t0, t1, dt)
    qd_max = max(max(abs(v) for v in s[2]) for s in samples)
    qdd_max = max(max(abs(v) for v in s[3]) for s in samples)
    for (ta, qa, va, _), (tb, qb, vb, _) in zip(samples, samples[1:]):
        for j in range(7):
            assert abs(qb[j] - qa[j]) <= qd_max * dt + 1e-12, (ta, j, "q_d jumps")
            assert abs(vb[j] - va[j]) <= qdd_max * dt + 1e-12, (ta, j, "qd_d jumps")


# --- durations, peaks, synchronised arrival --------------------------------------------------
def test_single_joint_experiment1_duration_and_peak(gen):
    # 90 deg at 60 deg/s with 0.5 s accel and 1 s decel: 1.5 s of distance-time + (0.5 + 1) / 2
    traj = gen.plan(goal_to(gen, [90 * DEG, 0, 0, 0, 0, 0, 0]), 0.0, zeros())
    assert abs(traj.duration - 2.25) < EXACT
    q, qd, qdd = traj.sample(1.0)  # cruise
    assert abs(qd[0] - NOMINAL_SPEED_RAD_S) < EXACT and qdd[0] == 0.0
    q, qd, qdd = traj.sample(0.25)  # accel: 60 deg/s in 0.5 s
    assert abs(qdd[0] - NOMINAL_SPEED_RAD_S / 0.5) < EXACT
    q, qd, qdd = traj.sample(2.0)  # decel: 60 deg/s in 1 s
    assert abs(qdd[0] + NOMINAL_SPEED_RAD_S / 1.0) < EXACT
    q, qd, _ = traj.sample(2.25)
    assert abs(q[0] - 90 * DEG) < EXACT and abs(qd[0]) < EXACT
    seg = traj.segments[-1]  # the periods I / II / III of section 6.2
    assert abs(seg.t_accel_end - 0.5) < EXACT and abs(seg.t_decel_start - 1.25) < EXACT


@pytest.mark.parametrize("fraction", [0.2, 0.5, 1.0])
def test_multi_joint_synchronised_arrival(gen, fraction):
    target = [40 * DEG, -30 * DEG, 10 * DEG, -60 * DEG, 5 * DEG, 0.0, 80 * DEG]
    traj = gen.plan(goal_to(gen, target, speed_fraction=fraction), 0.0, zeros())
    v = fraction * NOMINAL_SPEED_RAD_S
    d_max = 80 * DEG  # J7 moves furthest and sets the duration
    T = d_max / v + 0.5 * (0.5 + 1.0)
    assert abs(traj.duration - T) < EXACT
    _, qd, _ = traj.sample(0.5 + 1e-3)  # cruise: J7 at the speed, the others scaled by distance
    for j in range(7):
        assert abs(qd[j] - v * target[j] / d_max) < EXACT
    q_end, qd_end, qdd_end = traj.sample(T)
    assert all(abs(a - b) < EXACT for a, b in zip(q_end, target))
    assert all(abs(x) < EXACT for x in qd_end + qdd_end)
    _, qd_before, _ = traj.sample(T - 1e-3)  # every moving joint is still moving just before T
    assert all(abs(qd_before[j]) > 0 for j in range(7) if target[j] != 0.0)


def test_short_move_is_a_triangle_with_the_same_ramp_times(gen):
    target = [10 * DEG] + [0.0] * 6  # at 60 deg/s the ramps alone would cover 45 deg
    traj = gen.plan(goal_to(gen, target), 0.0, zeros())
    assert abs(traj.duration - 1.5) < EXACT
    peak = 2 * 10 * DEG / 1.5
    assert abs(traj.sample(0.5)[1][0] - peak) < EXACT
    assert abs(traj.sample(1.5)[0][0] - 10 * DEG) < EXACT
    assert abs(traj.segments[0].t_accel_end - 0.5) < EXACT and abs(traj.segments[0].t_decel_start - 0.5) < EXACT


def test_velocity_limit_caps_speed(limits):
    gen = TrajectoryGenerator(limits)
    # fraction 1.5 asks 90 deg/s; J1 is limited to 75 deg/s (Table 2), J7 is not
    t1 = gen.plan(gen.make_goal(JOINTS, [[80 * DEG, 0, 0, 0, 0, 0, 0]], speed_fraction=1.5), 0.0, zeros())
    assert abs(t1.sample(0.6)[1][0] - limits.qd_max[0]) < EXACT
    assert abs(t1.duration - (80.0 / 75.0 + 0.75)) < EXACT
    t7 = gen.plan(gen.make_goal(JOINTS, [[0, 0, 0, 0, 0, 0, 300 * DEG]], speed_fraction=1.5), 0.0, zeros())
    assert abs(t7.sample(1.0)[1][6] - 1.5 * NOMINAL_SPEED_RAD_S) < EXACT


def test_accel_limit_ramp_durations(limits):
    gen = TrajectoryGenerator(limits, RampAccels((2.0,) * 7, (1.0,) * 7), nominal_speed_rad_s=1.0)
    traj = gen.plan(gen.make_goal(JOINTS, [[1.0, 0.5, 0, 0, 0, 0, 0]]), 0.0, zeros())
    # J1 sets it: 1 rad at 1 rad/s, 0.5 s accel (0.25 rad), 1 s decel (0.5 rad), 0.25 s cruise
    assert abs(traj.duration - 1.75) < EXACT
    assert abs(traj.sample(0.1)[2][0] - 2.0) < EXACT and abs(traj.sample(0.1)[2][1] - 1.0) < EXACT
    assert abs(traj.sample(0.6)[1][0] - 1.0) < EXACT
    assert abs(traj.sample(1.5)[2][0] + 1.0) < EXACT


def test_timed_segment_with_accel_limits_ends_on_time(limits):
    gen = TrajectoryGenerator(limits, RampAccels((2.0,) * 7, (2.0,) * 7))
    traj = gen.plan(gen.make_goal(JOINTS, [[1.0, 0, 0, 0, 0, 0, 0]], times_s=[2.0]), 0.0, zeros())
    # slowest trapezoid of 1 rad in 2 s at 2 rad/s^2: V = 2 / (T + sqrt(T^2 - 2 (1/a + 1/d)))
    V = 2.0 / (2.0 + math.sqrt(4.0 - 2.0))
    assert abs(traj.t_end - 2.0) < EXACT
    assert abs(traj.sample(0.1)[2][0] - 2.0) < EXACT and abs(traj.sample(1.0)[1][0] - V) < EXACT
    assert abs(traj.sample(2.0)[0][0] - 1.0) < EXACT
    assert_continuous(traj, 0.0, 2.1)


def test_exact_in_closed_form_at_any_time(gen):
    """Same profile far out in time: no accumulation, only the rounding of t itself."""
    g = goal_to(gen, [30 * DEG, -20 * DEG, 0, 0, 0, 0, 0])
    a = gen.plan(g, 0.0, zeros())
    b = gen.plan(g, 1000.0, zeros())
    for t in (0.0, 0.123, 0.5, 0.9, 1.4, a.duration):
        sa, sb = a.sample(t), b.sample(1000.0 + t)
        for x, y in zip(sa, sb):
            assert all(abs(u - v) < 1e-9 for u, v in zip(x, y))


# --- timed multi-segment goals -----------------------------------------------------------------
def test_timed_waypoints_arrive_on_time_and_join_continuously(gen):
    pts = [[20 * DEG, 0, 0, 0, 0, 0, 0], [20 * DEG, -30 * DEG, 0, 0, 0, 0, 0], [0, -30 * DEG, 10 * DEG, 0, 0, 0, 0]]
    times = [2.0, 4.0, 7.5]
    traj = gen.plan(gen.make_goal(JOINTS, pts, times_s=times), 1.0, zeros())
    assert abs(traj.t_end - 8.5) < EXACT
    for p, t in zip(pts, times):
        q, qd, _ = traj.sample(1.0 + t)
        assert all(abs(a - b) < EXACT for a, b in zip(q, p)) and all(abs(v) < EXACT for v in qd)
    # a timed segment of length T with ramps Ta, Td cruises at 1 / (T - (Ta + Td) / 2) of its span
    assert abs(traj.sample(2.0)[1][0] - 20 * DEG / (2.0 - 0.75)) < EXACT
    assert_continuous(traj, 0.9, 8.6)


def test_timed_dwell_holds_the_waypoint(gen):
    p = [10 * DEG, 0, 0, 0, 0, 0, 0]
    traj = gen.plan(gen.make_goal(JOINTS, [p, p], times_s=[2.0, 3.0]), 0.0, zeros())
    assert abs(traj.t_end - 3.0) < EXACT
    assert traj.sample(2.5)[0] == pytest.approx(p, abs=EXACT) and traj.sample(2.5)[1] == [0.0] * 7


def test_untimed_multi_waypoint_speed_fraction(gen):
    pts = [[30 * DEG, 0, 0, 0, 0, 0, 0], [30 * DEG, 0, 0, 0, 0, 0, 60 * DEG]]
    traj = gen.plan(gen.make_goal(JOINTS, pts, speed_fraction=0.5), 0.0, zeros())
    v = 0.5 * NOMINAL_SPEED_RAD_S
    assert abs(traj.duration - (30 * DEG / v + 0.75) - (60 * DEG / v + 0.75)) < EXACT
    assert_continuous(traj, 0.0, traj.t_end + 0.1)


# --- replacement, stop, hold ------------------------------------------------------------------------
@pytest.mark.parametrize("t_replace", [0.2, 0.5, 1.0, 2.0])
def test_goal_replacement_while_moving_is_continuous(gen, t_replace):
    old = gen.plan(goal_to(gen, [60 * DEG, -40 * DEG, 0, 30 * DEG, 0, 0, 0]), 0.0, zeros())
    new = gen.plan(goal_to(gen, [-30 * DEG, 0, 20 * DEG, 0, 0, 10 * DEG, 0]), t_replace, old)
    assert new.sample(t_replace)[0] == old.sample(t_replace)[0]
    assert new.sample(t_replace)[1] == old.sample(t_replace)[1]
    assert_continuous(new, t_replace, new.t_end + 0.1)
    # the join: old just before, new from t_replace on
    dt = 1e-4
    qa, va, _ = old.sample(t_replace - dt)
    qb, vb, _ = new.sample(t_replace)
    assert max(abs(a - b) for a, b in zip(qa, qb)) <= 75 * DEG * dt + 1e-12
    assert max(abs(a - b) for a, b in zip(va, vb)) <= 4.0 * dt + 1e-12
    q_end, qd_end, _ = new.sample(new.t_end)
    assert q_end == pytest.approx([-30 * DEG, 0, 20 * DEG, 0, 0, 10 * DEG, 0], abs=EXACT)
    assert qd_end == [0.0] * 7


def test_replacement_of_a_replacement_and_random_goals_stay_continuous(gen, limits):
    rng = random.Random(5)
    traj = Trajectory([0.0] * 7)
    t = 0.0
    pieces = []
    for _ in range(6):
        q = [rng.uniform(lo, hi) for lo, hi in zip(limits.q_min, limits.q_max)]
        q[6] = rng.uniform(-1.0, 1.0)
        new = gen.plan(goal_to(gen, q, speed_fraction=rng.choice([0.3, 0.6, 1.0])), t, traj)
        assert new.sample(t)[:2] == traj.sample(t)[:2]
        pieces.append((new, t))
        traj = new
        t += rng.uniform(0.05, 1.5)
    for (tr, ta), (_, tb) in zip(pieces, pieces[1:] + [(None, pieces[-1][0].t_end)]):
        assert_continuous(tr, ta, tb, dt=5e-4)


def test_timed_replacement_counts_the_stop_in_the_first_segment(gen):
    old = gen.plan(goal_to(gen, [60 * DEG, 0, 0, 0, 0, 0, 0]), 0.0, zeros())
    new = gen.plan(gen.make_goal(JOINTS, [[0.0] * 7], times_s=[4.0]), 1.0, old)
    assert abs(new.t_end - 5.0) < EXACT
    assert new.segments[0].kind == "stop"
    assert_continuous(new, 1.0, 5.1)
    with pytest.raises(TrajectoryError, match="shorter than accel time"):
        gen.plan(gen.make_goal(JOINTS, [[0.0] * 7], times_s=[2.0]), 1.0, old)


@pytest.mark.parametrize("t_stop", [0.3, 1.0, 1.7])
def test_stop_decelerates_to_rest_within_the_decel_limit(gen, t_stop):
    target = [60 * DEG, -40 * DEG, 0, 30 * DEG, 0, 0, 0]
    traj = gen.plan(goal_to(gen, target), 0.0, zeros())
    decel_limit = [NOMINAL_SPEED_RAD_S / 1.0 * abs(x) / (60 * DEG) for x in target]  # J1 at 60 deg/s in 1 s
    stop = traj.stopped(t_stop)
    assert stop.sample(t_stop)[:2] == traj.sample(t_stop)[:2]
    v0 = traj.sample(t_stop)[1][0]
    assert abs(stop.t_end - t_stop - v0 / NOMINAL_SPEED_RAD_S * 1.0) < EXACT  # at the decel rate
    for t, q, qd, qdd in fine_samples(stop, t_stop, stop.t_end + 0.2, 1e-3):
        for j in range(7):
            assert abs(qdd[j]) <= decel_limit[j] * (1 + 1e-12)
            assert qd[j] * traj.sample(t_stop)[1][j] >= 0.0  # never reverses
    q_end, qd_end, _ = stop.sample(stop.t_end + 1.0)
    assert qd_end == [0.0] * 7
    for j in range(7):  # stops within the running segment's span
        assert min(0.0, target[j]) - EXACT <= q_end[j] <= max(0.0, target[j]) + EXACT
    assert_continuous(stop, t_stop, stop.t_end + 0.1)


def test_stop_with_accel_limits_respects_decel_limit(limits):
    gen = TrajectoryGenerator(limits, RampAccels((3.0,) * 7, (1.5,) * 7))
    traj = gen.plan(gen.make_goal(JOINTS, [[80 * DEG, 20 * DEG, 0, 0, 0, 0, 0]]), 0.0, zeros())
    stop = traj.stopped(0.4)
    for t, q, qd, qdd in fine_samples(stop, 0.4, stop.t_end, 1e-3):
        assert max(abs(a) for a in qdd) <= 1.5 * (1 + 1e-12)
    assert stop.sample(stop.t_end)[1] == [0.0] * 7


def test_stop_at_rest_and_hold(gen):
    traj = gen.plan(goal_to(gen, [30 * DEG, 0, 0, 0, 0, 0, 0]), 0.0, zeros())
    done = traj.stopped(5.0)
    assert done.segments == () and done.sample(6.0)[0] == pytest.approx([30 * DEG] + [0.0] * 6, abs=EXACT)
    held = traj.held(0.8)
    q_hold = traj.sample(0.8)[0]
    for t in (0.8, 1.0, 10.0):
        q, qd, qdd = held.sample(t)
        assert q == q_hold and qd == [0.0] * 7 and qdd == [0.0] * 7


# --- validation: every bad input rejected with its reason -----------------------------------------
def _ok_point():
    return [10 * DEG, 0, 0, 0, 0, 0, 0]


BAD_GOALS = [
    (dict(joint_names=list(JOINTS[:6]) + ["J9"]), "unknown joint name 'J9'"),
    (dict(joint_names=list(JOINTS[:6]), positions=[_ok_point()[:6]]), "missing joint names J7"),
    (dict(joint_names=list(JOINTS[:6]) + ["J1"]), "given twice"),
    (dict(positions=[]), "no points"),
    (dict(positions=[_ok_point()[:5]]), "5 positions for 7 joint names"),
    (dict(positions=[[float("nan")] + [0.0] * 6]), "J1 position nan is not a finite number"),
    (dict(positions=[[0.0] * 6 + [float("inf")]]), "J7 position inf is not a finite number"),
    (dict(positions=[[0, 35 * DEG, 0, 0, 0, 0, 0]]), "J2 position 35 deg is outside its work range -90 .. 30"),
    (dict(positions=[[-91 * DEG, 0, 0, 0, 0, 0, 0]]), "J1 position -91 deg is outside its work range"),
    (dict(times_s=[1.0, 1.0], positions=[_ok_point(), _ok_point()]), "point 1: time_from_start 1 s is not after point 0"),
    (dict(times_s=[2.0, 1.0], positions=[_ok_point(), _ok_point()]), "is not after point 0"),
    (dict(times_s=[0.0, 2.0], positions=[_ok_point(), _ok_point()]), "point 0: time_from_start 0 s is not after the start"),
    (dict(times_s=[-1.0]), "is not after the start"),
    (dict(times_s=[float("nan")]), "time_from_start nan is not finite"),
    (dict(velocities=[[float("nan")] + [0.0] * 6]), "J1 velocity nan is not a finite number"),
    (dict(velocities=[[0.0, 2.0, 0, 0, 0, 0, 0]]), "J2 velocity 2 rad/s is beyond its limit 1.309"),
    (dict(accelerations=[[0.0] * 6 + [9.0]]), "J7 acceleration 9 rad/s^2 is beyond its limit 4"),
    (dict(velocities=[[0.1] + [0.0] * 6]), "non-zero velocity values are not supported"),
    (dict(velocities=[[0.0] * 3]), "3 velocity values for 7 joint names"),
    (dict(speed_fraction=float("nan")), "speed fraction must be a finite number > 0"),
    (dict(speed_fraction=0.0), "speed fraction must be a finite number > 0"),
]


@pytest.mark.parametrize("kw,reason", BAD_GOALS, ids=[r for _, r in BAD_GOALS])
def test_bad_goals_are_rejected_with_reason(gen, kw, reason):
    args = dict(joint_names=list(JOINTS), positions=[_ok_point()])
    args.update(kw)
    names = args.pop("joint_names")
    positions = args.pop("positions")
    with pytest.raises(TrajectoryError) as exc:
        gen.make_goal(names, positions, **args)
    assert reason in str(exc.value)


def test_joint_names_in_any_order_are_reordered(gen):
    names = list(reversed(JOINTS))
    g = gen.make_goal(names, [[7.0 * DEG, 0, 0, 0, 0, 0, 1.0 * DEG]])
    assert g.positions[0] == pytest.approx((1.0 * DEG, 0, 0, 0, 0, 0, 7.0 * DEG))


PLAN_REJECTIONS = [
    # timed segment too short for the ramp times
    (dict(times_s=[1.2]), RampTimes(0.5, 1.0), "duration 1.2 s is shorter than accel time + decel time = 1.5 s"),
    # 80 deg in 1.6 s needs 80 / (1.6 - 0.75) = 94 deg/s > J1's 75 deg/s
    (dict(times_s=[1.6], positions=[[80 * DEG, 0, 0, 0, 0, 0, 0]]), RampTimes(0.5, 1.0),
     "J1 would need 1.64266 rad/s, beyond its velocity limit 1.309 rad/s"),
    # 60 deg/s in 0.1 s is 10.5 rad/s^2 > 4
    (dict(positions=[[80 * DEG, 0, 0, 0, 0, 0, 0]]), RampTimes(0.1, 1.0),
     "J1 would need 10.472 rad/s^2, beyond its acceleration limit 4 rad/s^2"),
    (dict(times_s=[0.5], positions=[[80 * DEG, 0, 0, 0, 0, 0, 0]]), RampAccels((3.0,) * 7, (3.0,) * 7),
     "duration 0.5 s is shorter than the"),
    (dict(positions=[[80 * DEG, 0, 0, 0, 0, 0, 0]]), RampAccels((5.0,) * 7, (3.0,) * 7),
     "beyond its acceleration limit 4 rad/s^2"),
]


@pytest.mark.parametrize("kw,ramp,reason", PLAN_REJECTIONS, ids=[r for *_, r in PLAN_REJECTIONS])
def test_infeasible_goals_are_rejected_at_planning_with_reason(limits, kw, ramp, reason):
    gen = TrajectoryGenerator(limits, ramp)
    running = Trajectory([0.0] * 7)
    kw = dict(kw)
    g = gen.make_goal(JOINTS, kw.pop("positions", [_ok_point()]), **kw)
    with pytest.raises(TrajectoryError) as exc:
        gen.plan(g, 0.0, running)
    assert reason in str(exc.value)


def test_limits_and_ramps_reject_bad_values():
    with pytest.raises(TrajectoryError, match="accel_s must be a finite time > 0"):
        RampTimes(0.0, 1.0)
    with pytest.raises(TrajectoryError, match="decel_rad_s2 must be 7 finite rates"):
        RampAccels((1.0,) * 7, (1.0, -1.0, 1, 1, 1, 1, 1))
    with pytest.raises(TrajectoryError, match="J1 work range min"):
        JointLimits((1.0,) * 7, (0.0,) * 7, (1.0,) * 7, (1.0,) * 7)
