"""trajectory_node in lock-step: setpoints(k) = the core's profile at k ms, goals, rejections, services."""
import json
import math

import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros

from builtin_interfaces.msg import Duration, Time  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, Header, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from sdfc import bus, description  # noqa: E402
from sdfc.errors import ConfigError  # noqa: E402
from sdfc.trajectory import JOINTS, TICK_S, JointLimits, RampTimes, TrajectoryGenerator  # noqa: E402

DEG = math.pi / 180
RAMP = (0.1, 0.2)  # short ramps keep the lock-step runs short
ACC_MAX = 12.0  # [rad/s^2], above 60 deg/s in 0.1 s


class Driver:
    """Probe side: sends sensor_frames(k) and goals, records setpoints and status."""

    def __init__(self, rig, **params):
        from sdfc_controller.trajectory_node import TrajectoryNode

        overrides = [Parameter("accel_time_s", value=RAMP[0]), Parameter("decel_time_s", value=RAMP[1]),
                     Parameter("max_acceleration_rad_s2", value=[ACC_MAX] * 7)]
        params = {"lockstep": True, "publish_setpoints": True, **params}   # the DDS wiring's tick source
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.rig = rig
        self.node = rig.add(TrajectoryNode(context=rig.context, parameter_overrides=overrides))
        p = rig.probe
        self.setpoints = {}
        self.status = []
        self.pub_frames = p.create_publisher(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, 10)
        self.pub_traj = p.create_publisher(JointTrajectory, "/sdfc/trajectory/joint_trajectory", 10)
        target_type = JointState if params.get("target_msg_type", "JointState") == "JointState" else JointTrajectory
        self.pub_target = p.create_publisher(target_type, "/sdfc/trajectory/target", 10)
        self.sub_sp = p.create_subscription(Float64MultiArray, bus.TOPIC_SETPOINTS, self._on_sp, 100)
        self.sub_st = p.create_subscription(String, "/sdfc/trajectory/status",
                                            lambda m: self.status.append(json.loads(m.data)), 100)
        rig.wait_matched(self.pub_frames, self.pub_traj, self.pub_target, self.sub_sp, self.sub_st)

    def _on_sp(self, msg):
        k, q, qd, qdd = bus.unpack_setpoints(msg.data)
        self.setpoints[k] = (list(q), list(qd), list(qdd))

    def tick(self, k):
        self.pub_frames.publish(Float64MultiArray(data=bus.pack_sensor_frames(k, [1] * 7, [0.0] * 7)))
        self.rig.spin_until(lambda: k in self.setpoints, 5.0, f"setpoints({k})")
        return self.setpoints[k]

    def run(self, k0, k1):
        return [self.tick(k) for k in range(k0, k1)]

    def wait_status(self, pred, what):
        self.rig.spin_until(lambda: any(pred(s) for s in self.status), 5.0, what)
        return [s for s in self.status if pred(s)][-1]

    def send(self, q_by_name, times=None, stamp_ns=0, velocities=None):
        names = list(q_by_name)
        msg = JointTrajectory(header=Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)),
                              joint_names=names)
        for i, q in enumerate(q_by_name[names[0]] if isinstance(q_by_name[names[0]], list) else [None]):
            pos = [q_by_name[n][i] if isinstance(q_by_name[n], list) else q_by_name[n] for n in names]
            t = times[i] if times else 0.0
            msg.points.append(JointTrajectoryPoint(
                positions=[float(v) for v in pos], velocities=velocities or [],
                time_from_start=Duration(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))))
        self.pub_traj.publish(msg)

    def call(self, name):
        cli = self.rig.probe.create_client(Trigger, f"/trajectory_node/{name}")
        assert cli.wait_for_service(timeout_sec=5.0)
        fut = cli.call_async(Trigger.Request())
        self.rig.spin_until(fut.done, 5.0, f"~/{name}")
        return fut.result()


def core():
    return TrajectoryGenerator(JointLimits.from_description(ACC_MAX), RampTimes(*RAMP))


def named(q):
    return dict(zip(JOINTS, q))


def test_goal_in_lockstep_equals_the_core_profile_tick_by_tick(rig):
    d = Driver(rig, initial_posture="P1")
    p1 = description.load_postures()["P1"]
    for q, qd, qdd in d.run(0, 5):  # holds the initial posture until the first goal
        assert q == p1 and qd == [0.0] * 7 and qdd == [0.0] * 7
    target = [p + dq for p, dq in zip(p1, [4 * DEG, -3 * DEG, 0, 2 * DEG, 0, 1 * DEG, 5 * DEG])]
    d.send(named(target))
    d.wait_status(lambda s: s["pending_goal_id"] == 1, "goal 1 accepted")
    expected = core().plan(core().make_goal(JOINTS, [target]), 5 * TICK_S, p1)
    got = d.run(5, 400)
    for k, sp in zip(range(5, 400), got):
        assert sp == tuple(expected.sample_tick(k)), k
    assert got[100][0] != p1  # it moved
    assert got[-1][0] == pytest.approx(target, abs=1e-12) and got[-1][1] == [0.0] * 7
    s = d.wait_status(lambda s: s["state"] == "succeeded" and s["goal_id"] == 1, "goal 1 done")
    assert s["progress"] == 1.0 and s["time_remaining_s"] == 0.0
    assert s["last_result"] == {"goal_id": 1, "outcome": "succeeded", "progress": 1.0, "reason": "reached the goal"}


def test_timed_and_stamped_goals_start_exactly(rig):
    d = Driver(rig)
    home = [0.0] * 7
    d.run(0, 3)
    q1 = [5 * DEG, 0, 0, 0, 0, 0, 0]
    d.send(named(q1), times=[0.5], stamp_ns=20_500_000)  # 20.5 ms: first sampled at tick 21
    d.wait_status(lambda s: s["pending_goal_id"] == 1, "goal 1 accepted")
    gen = core()
    expected = gen.plan(gen.make_goal(JOINTS, [q1], times_s=[0.5]), 0.0205, home)
    got = d.run(3, 600)
    for k, sp in zip(range(3, 600), got):
        assert sp == (tuple(expected.sample_tick(k)) if k >= 21 else (home, [0.0] * 7, [0.0] * 7)), k
    assert got[21 + 500 - 3][0] == pytest.approx(q1, abs=1e-12)  # arrives at 20.5 ms + 0.5 s
    # on the grid: starts exactly at tick 650
    q2 = [5 * DEG, -5 * DEG, 0, 0, 0, 0, 0]
    d.send(named(q2), stamp_ns=650_000_000)
    d.wait_status(lambda s: s["pending_goal_id"] == 2, "goal 2 accepted")
    second = gen.plan(gen.make_goal(JOINTS, [q2]), 0.65, expected)
    for k, sp in zip(range(600, 800), d.run(600, 800)):
        assert sp == (tuple(second.sample_tick(k)) if k >= 650 else tuple(expected.sample_tick(k))), k
    # a stamp already past starts at the next tick processed
    d.send(named([0.0] * 7), stamp_ns=100_000_000)
    d.wait_status(lambda s: s["pending_goal_id"] == 3, "goal 3 accepted")
    third = gen.plan(gen.make_goal(JOINTS, [[0.0] * 7]), 0.8, second)
    for k, sp in zip(range(800, 850), d.run(800, 850)):
        assert sp == tuple(third.sample_tick(k)), k


def test_rejections_are_published_with_reason_and_nothing_moves(rig):
    d = Driver(rig)
    d.run(0, 3)
    ok = named([1 * DEG] * 7)
    bad = [
        (dict(J1=0.0, J2=0.0, J3=0.0, J4=0.0, J5=0.0, J6=0.0, J8=0.0), {}, "unknown joint name 'J8'"),
        ({k: v for k, v in ok.items() if k != "J3"}, {}, "missing joint names J3"),
        ({**ok, "J4": float("nan")}, {}, "J4 position nan is not a finite number"),
        ({**ok, "J2": 40 * DEG}, {}, "J2 position 40 deg is outside its work range"),
        ({k: [v, v] for k, v in ok.items()}, dict(times=[1.0, 1.0]), "is not after point 0"),
        (ok, dict(velocities=[2.0] * 7), "velocity 2 rad/s is beyond its limit"),
        (ok, dict(times=[0.2]), "duration 0.2 s is shorter than accel time + decel time"),
    ]
    for i, (q, kw, reason) in enumerate(bad, start=1):
        d.send(q, **kw)
        s = d.wait_status(lambda s: (s["last_rejection"] or {}).get("goal_id") == i, f"rejection {i}")
        assert reason in s["last_rejection"]["reason"], s
        assert s["pending_goal_id"] is None and s["state"] == "idle"
    for q, qd, _ in d.run(3, 20):
        assert q == [0.0] * 7 and qd == [0.0] * 7
    # a rejection while moving leaves the running goal untouched
    d.send(ok)
    d.wait_status(lambda s: s["pending_goal_id"] == len(bad) + 1, "good goal accepted")
    expected = core().plan(core().make_goal(JOINTS, [[1 * DEG] * 7]), 20 * TICK_S, [0.0] * 7)
    d.run(20, 60)
    d.send({**ok, "J1": float("inf")})
    d.wait_status(lambda s: (s["last_rejection"] or {}).get("goal_id") == len(bad) + 2, "rejection while moving")
    for k, sp in zip(range(60, 120), d.run(60, 120)):
        assert sp == tuple(expected.sample_tick(k))


def test_stop_and_hold_services(rig):
    d = Driver(rig)
    d.run(0, 2)
    target = [20 * DEG, -20 * DEG, 0, 0, 0, 0, 0]
    d.send(named(target))
    d.wait_status(lambda s: s["pending_goal_id"] == 1, "goal accepted")
    gen = core()
    running = gen.plan(gen.make_goal(JOINTS, [target]), 2 * TICK_S, [0.0] * 7)
    d.run(2, 150)
    assert d.call("stop").success
    stopping = running.stopped(150 * TICK_S)  # applied at the next tick processed
    got = d.run(150, 400)
    for k, sp in zip(range(150, 400), got):
        assert sp == tuple(stopping.sample_tick(k)), k
    assert got[-1][1] == [0.0] * 7 and 0 < got[-1][0][0] < target[0]
    d.wait_status(lambda s: s["state"] == "stopped" and s["tick"] is not None and s["tick"] >= 399, "stopped")
    # hold freezes the desired position where it is
    d.send(named(target))
    d.wait_status(lambda s: s["pending_goal_id"] == 2, "goal 2 accepted")
    second = gen.plan(gen.make_goal(JOINTS, [target]), 400 * TICK_S, stopping)
    d.run(400, 450)
    assert d.call("hold").success
    q_hold, qd_at_hold, _ = second.sample_tick(450)
    assert any(v != 0.0 for v in qd_at_hold)  # it was moving
    for q, qd, qdd in d.run(450, 480):
        assert q == q_hold and qd == [0.0] * 7 and qdd == [0.0] * 7
    assert d.wait_status(lambda s: s["state"] == "holding", "holding")["goal_id"] == 2


def test_target_topic_speed_fraction_and_parameter_validation(rig):
    d = Driver(rig)
    node = d.node
    bad = [("speed_fraction", 2.0, "speed_fraction"), ("ramp", "fast", "must be one of times, limits"),
           ("max_acceleration_rad_s2", [1.0, 2.0], "must be 7 values"), ("lockstep", False, "read-only")]
    for name, value, reason in bad:
        res = node.set_parameters([Parameter(name, value=value)])[0]
        assert not res.successful and reason in res.reason, (name, res.reason)
    assert node.set_parameters([Parameter("speed_fraction", value=0.5)])[0].successful
    d.run(0, 2)
    target = [0.0] * 6 + [10 * DEG]
    msg = JointState(name=list(reversed(JOINTS)), position=list(reversed(target)))
    d.pub_target.publish(msg)
    d.wait_status(lambda s: s["pending_goal_id"] == 1, "target accepted")
    gen = core()
    expected = gen.plan(gen.make_goal(JOINTS, [target], speed_fraction=0.5), 2 * TICK_S, [0.0] * 7)
    for k, sp in zip(range(2, 200), d.run(2, 200)):
        assert sp == tuple(expected.sample_tick(k))
    assert expected.duration == pytest.approx(10 / 30 + 0.15)  # 10 deg at 30 deg/s + (0.1 + 0.2) / 2


def test_bad_initial_posture_refuses_to_start(rig):
    from sdfc_controller.trajectory_node import TrajectoryNode

    with pytest.raises(ConfigError, match="unknown posture 'nowhere'"):
        TrajectoryNode(context=rig.context, parameter_overrides=[Parameter("initial_posture", value="nowhere")])


def test_target_as_one_point_joint_trajectory(rig):
    d = Driver(rig, target_msg_type="JointTrajectory")
    pub = d.pub_target
    d.run(0, 2)
    pt = JointTrajectoryPoint(positions=[0.0] * 6 + [5 * DEG])
    pub.publish(JointTrajectory(joint_names=list(JOINTS), points=[pt, pt]))
    s = d.wait_status(lambda s: s["last_rejection"], "two-point target rejected")
    assert "a target has exactly one point, got 2" in s["last_rejection"]["reason"]
    pub.publish(JointTrajectory(joint_names=list(JOINTS), points=[pt]))
    d.wait_status(lambda s: s["pending_goal_id"] == 2, "one-point target accepted")
    gen = core()
    expected = gen.plan(gen.make_goal(JOINTS, [[0.0] * 6 + [5 * DEG]]), 2 * TICK_S, [0.0] * 7)
    for k, sp in zip(range(2, 100), d.run(2, 100)):
        assert sp == tuple(expected.sample_tick(k))


def test_status_says_how_each_goal_ended_with_the_progress_reached(rig):
    """succeeded / stopped (~/stop, ~/hold) / cancelled (replaced) / aborted (the tick went back),
    each with the progress the goal had reached, in state and in last_result."""
    d = Driver(rig)
    d.run(0, 2)
    far = named([20 * DEG, -20 * DEG, 0, 0, 0, 0, 0])
    near = named([1 * DEG] * 7)

    def result(goal_id, what):
        return d.wait_status(lambda s: (s["last_result"] or {}).get("goal_id") == goal_id, what)

    # stopped: not "idle" with progress 1.0
    d.send(far)
    d.wait_status(lambda s: s["pending_goal_id"] == 1, "goal 1 accepted")
    running = core().plan(core().make_goal(JOINTS, [list(far.values())]), 2 * TICK_S, [0.0] * 7)
    d.run(2, 150)
    assert d.call("stop").success
    d.run(150, 152)
    reached = running.progress(150 * TICK_S)
    r = result(1, "goal 1 stopped")["last_result"]
    assert r["outcome"] == "stopped" and r["progress"] == pytest.approx(reached) and 0 < reached < 0.5
    assert d.wait_status(lambda s: s["state"] == "stopping", "stopping")["progress"] == pytest.approx(reached)
    d.run(152, 400)
    s = d.wait_status(lambda s: s["state"] == "stopped" and s["tick"] == 399, "at rest: stopped")
    assert s["goal_id"] == 1 and s["progress"] == pytest.approx(reached) and s["time_remaining_s"] == 0.0
    # cancelled: goal 2 replaced by goal 3 while it runs; goal 3 succeeds
    d.send(far)
    d.wait_status(lambda s: s["pending_goal_id"] == 2, "goal 2 accepted")
    d.run(400, 450)
    d.send(near)
    d.wait_status(lambda s: s["pending_goal_id"] == 3, "goal 3 accepted")
    d.run(450, 452)
    r = result(2, "goal 2 cancelled")["last_result"]
    assert r["outcome"] == "cancelled" and 0 < r["progress"] < 1 and "preempted by goal 3" in r["reason"]
    d.run(452, 1200)
    s = d.wait_status(lambda s: s["state"] == "succeeded" and s["goal_id"] == 3, "goal 3 succeeded")
    assert s["progress"] == 1.0 and s["last_result"]["outcome"] == "succeeded"
    # a pending goal dropped by ~/stop is cancelled; the state stays that of goal 3
    d.send(far, stamp_ns=5_000_000_000)
    d.wait_status(lambda s: s["pending_goal_id"] == 4, "goal 4 accepted")
    assert d.call("stop").success
    r = result(4, "goal 4 cancelled")["last_result"]
    assert r["outcome"] == "cancelled" and r["progress"] == 0.0
    d.run(1200, 1202)
    assert d.status[-1]["state"] == "succeeded" and d.status[-1]["goal_id"] == 3
    # aborted: the tick goes back (simulator reset) while goal 5 moves
    d.send(far)
    d.wait_status(lambda s: s["pending_goal_id"] == 5, "goal 5 accepted")
    d.run(1202, 1300)
    d.setpoints.clear()
    d.tick(0)
    s = d.wait_status(lambda s: s["state"] == "aborted" and s["goal_id"] == 5, "goal 5 aborted")
    assert s["last_result"]["outcome"] == "aborted" and 0 < s["progress"] < 1
    assert "simulator reset" in s["last_result"]["reason"]
