"""sdfc.plan: the plan a driver samples is the trajectory node's trajectory to the bit; the buffer
takes newer plans at their start time; malformed arrays are refused with the reason."""
import math
import struct

import pytest

from sdfc import plan
from sdfc.errors import FrameError
from sdfc.trajectory import JOINTS, TICK_S, JointLimits, RampAccels, RampTimes, Trajectory, TrajectoryGenerator

DEG = math.pi / 180.0
HOME = [0.0] * 7


def bits(values) -> bytes:
    return struct.pack(f"<{len(values)}d", *values)


@pytest.fixture
def gen():
    return TrajectoryGenerator(JointLimits.from_description(4.0), RampTimes(0.5, 1.0))


def _trajectories(gen):
    """Moves, a timed multi-point goal, a replacement while moving (stop segment), a stop, a
    hold, a dwell, the limits ramp."""
    t1 = gen.plan(gen.make_goal(JOINTS, [[10 * DEG, -20 * DEG, 5 * DEG, 0, 30 * DEG, 0, 90 * DEG]],
                                speed_fraction=0.7), 0.013, HOME)
    timed = gen.plan(gen.make_goal(JOINTS, [[0.1] * 7, [0.1] * 7, [-0.2] * 7], times_s=[2.0, 2.5, 5.0]), 0.5, HOME)
    replaced = gen.plan(gen.make_goal(JOINTS, [[-0.3] * 7]), 0.9, t1)
    lim = TrajectoryGenerator(JointLimits.from_description(4.0), RampAccels((3.0,) * 7, (2.0,) * 7))
    ramped = lim.plan(lim.make_goal(JOINTS, [[0.2, 0.1, 0, 0, 0, 0, -0.4]]), 0.0, HOME)
    return [Trajectory(HOME, 0.0), t1, timed, replaced, t1.stopped(0.7), t1.held(0.61), ramped]


def test_round_trip_is_exact_and_samples_the_same_bits(gen):
    for traj in _trajectories(gen):
        pid, epoch, back = plan.unpack(plan.pack(17, 3, traj))
        assert (pid, epoch) == (17, 3)
        assert bits(plan.trajectory_to_floats(back)) == bits(plan.trajectory_to_floats(traj))
        for k in range(0, int(traj.t_end / TICK_S) + 50, 7):
            a, b = traj.sample_tick(k), back.sample_tick(k)
            assert all(bits(x) == bits(y) for x, y in zip(a, b)), k
        assert [s.kind for s in back.segments] == [s.kind for s in traj.segments]


@pytest.mark.parametrize("mutate, reason", [
    (lambda d: d[:-1], "truncated"),
    (lambda d: d + [0.0], "trailing"),
    (lambda d: [float("nan")] + d[1:], "not a non-negative integer"),
    (lambda d: d[:5] + [float("inf")] + d[6:], "not finite"),
    (lambda d: [-1.0] + d[1:], "plan_id"),
    (lambda d: d[:2 + 8] + [2.5] + d[11:], "n_segments"),
])
def test_malformed_plans_are_refused_with_the_reason(gen, mutate, reason):
    data = plan.pack(1, 0, _trajectories(gen)[1])
    with pytest.raises(FrameError, match=reason):
        plan.unpack(mutate(list(data)))


def test_the_buffer_samples_the_plan_in_force_at_each_tick(gen):
    t1 = gen.plan(gen.make_goal(JOINTS, [[0.2] * 7]), 0.1, HOME)
    buf = plan.PlanBuffer(HOME)
    assert buf.sample_tick(0) == (HOME, [0.0] * 7, [0.0] * 7)
    assert buf.add(1, t1)
    assert buf.sample_tick(50) == t1.sample_tick(50)          # before t_begin: t1 holds HOME there
    assert buf.sample_tick(300) == t1.sample_tick(300)
    stop = t1.stopped(0.5)
    assert buf.add(2, stop)
    assert buf.sample_tick(400) == t1.sample_tick(400)         # the stop starts at 500 ms
    assert buf.sample_tick(600) == stop.sample_tick(600)
    assert buf.plans_late == 0


def test_a_newer_plan_replaces_what_starts_at_or_after_it(gen):
    later = gen.plan(gen.make_goal(JOINTS, [[0.3] * 7]), 2.0, HOME)
    sooner = gen.plan(gen.make_goal(JOINTS, [[-0.1] * 7]), 1.0, HOME)
    buf = plan.PlanBuffer(HOME)
    buf.add(5, later)
    buf.add(6, sooner)                                         # replaces the pending later goal
    assert buf.sample_tick(2500) == sooner.sample_tick(2500)
    assert not buf.add(6, later) and not buf.add(4, later)     # not newer: ignored
    assert buf.sample_tick(2500) == sooner.sample_tick(2500)


def test_a_plan_that_arrives_after_its_start_is_counted_late_and_used(gen):
    t1 = gen.plan(gen.make_goal(JOINTS, [[0.2] * 7]), 0.1, HOME)
    buf = plan.PlanBuffer(HOME)
    buf.sample_tick(150)
    buf.add(1, t1)
    assert buf.plans_late == 1
    assert buf.sample_tick(151) == t1.sample_tick(151)
    buf.reset()
    assert buf.sample_tick(151) == (HOME, [0.0] * 7, [0.0] * 7) and buf.last_plan_id == -1
