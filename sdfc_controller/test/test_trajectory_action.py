"""trajectory_node's FollowJointTrajectory server, driven as MoveIt drives a controller.

The probe is the robot: it sends sensor_frames(k) (the lock-step tick) and echoes setpoints(k) as
/joint_states(k) every 10 ticks with an offset the test chooses (the "actual" of the tolerances).
An rclpy ActionClient sends goals as MoveIt's controller handle does. Nothing here is timed: the
node's tolerance times and rates count in /joint_states stamp time (ticks).
"""
import json
import math
import time

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("control_msgs")
pytestmark = pytest.mark.ros

from action_msgs.msg import GoalStatus  # noqa: E402
from builtin_interfaces.msg import Duration, Time  # noqa: E402
from control_msgs.action import FollowJointTrajectory  # noqa: E402
from control_msgs.msg import JointTolerance, JointTrajectoryControllerState  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, Header, String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from sdfc import bus, description  # noqa: E402
from sdfc.trajectory import JOINTS, TICK_S, JointLimits, RampTimes, TrajectoryGenerator  # noqa: E402

DEG = math.pi / 180
RAMP = (0.1, 0.2)
ACC_MAX = 12.0
ACTION = "/sdfc_arm_controller/follow_joint_trajectory"
R = FollowJointTrajectory.Result
FIGURES = {}  # measured figures, printed at the end of the module (pytest -s)


def core():
    return TrajectoryGenerator(JointLimits.from_description(ACC_MAX), RampTimes(*RAMP))


def duration(t):
    return Duration(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))


def stamp_s(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


class Arm:
    """Probe side: ticks, the robot's /joint_states (setpoints + offset), a MoveIt-like action client."""

    def __init__(self, rig, echo=True, **params):
        from sdfc_controller.trajectory_node import TrajectoryNode

        overrides = [Parameter("accel_time_s", value=RAMP[0]), Parameter("decel_time_s", value=RAMP[1]),
                     Parameter("max_acceleration_rad_s2", value=[ACC_MAX] * 7)]
        params = {"lockstep": True, "publish_setpoints": True, **params}   # ticks from sensor_frames
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.rig = rig
        self.node = rig.add(TrajectoryNode(context=rig.context, parameter_overrides=overrides))
        p = rig.probe
        self.echo = echo
        self.offset = lambda k: ([0.0] * 7, [0.0] * 7)  # (dq, dqd) of the robot against the setpoints
        self.setpoints, self.status, self.states = {}, [], []
        self.pub_frames = p.create_publisher(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, 10)
        self.pub_js = p.create_publisher(JointState, "/joint_states", 10)
        self.sub_sp = p.create_subscription(Float64MultiArray, bus.TOPIC_SETPOINTS, self._on_sp, 100)
        self.sub_st = p.create_subscription(String, "/sdfc/trajectory/status",
                                            lambda m: self.status.append(json.loads(m.data)), 100)
        self.sub_cs = p.create_subscription(JointTrajectoryControllerState, "/trajectory_node/controller_state",
                                            self.states.append, 100)
        self.client = ActionClient(p, FollowJointTrajectory, ACTION)
        rig.wait_matched(self.pub_frames, self.pub_js, self.sub_sp, self.sub_st, self.sub_cs)

    def _on_sp(self, msg):
        k, q, qd, qdd = bus.unpack_setpoints(msg.data)
        self.setpoints[k] = (list(q), list(qd), list(qdd))
        if self.echo and k % 10 == 0:
            dq, dqd = self.offset(k)
            ns = k * 1_000_000
            self.pub_js.publish(JointState(
                header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9)), name=list(JOINTS),
                position=[a + b for a, b in zip(q, dq)], velocity=[a + b for a, b in zip(qd, dqd)]))

    def tick(self, k):
        self.pub_frames.publish(Float64MultiArray(data=bus.pack_sensor_frames(k, [1] * 7, [0.0] * 7)))
        self.rig.spin_until(lambda: k in self.setpoints, 5.0, f"setpoints({k})")
        return self.setpoints[k]

    def run(self, k0, k1):
        return [self.tick(k) for k in range(k0, k1)]

    def start(self, k0=0, k1=21):
        """Ticks k0 .. k1-1 and the first /joint_states at the node (the server wants the robot's state)."""
        self.run(k0, k1)
        self.rig.spin_until(lambda: self.states, 5.0, "controller_state")
        self.rig.spin_until(self.client.server_is_ready, 10.0, "action server")

    def wait_status(self, pred, what):
        self.rig.spin_until(lambda: any(pred(s) for s in self.status), 5.0, what)
        return [s for s in self.status if pred(s)][-1]

    def send(self, names, points, times, path=(), goal=(), goal_time=0.0, velocities=None, stamp_ns=0):
        """Send a goal; returns (goal handle, feedback list). ``path``/``goal``: (name, position tol)."""
        traj = JointTrajectory(header=Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)),
                               joint_names=list(names))
        for i, (q, t) in enumerate(zip(points, times)):
            traj.points.append(JointTrajectoryPoint(positions=[float(v) for v in q],
                                                    velocities=velocities[i] if velocities else [],
                                                    time_from_start=duration(t)))
        msg = FollowJointTrajectory.Goal(
            trajectory=traj, path_tolerance=[JointTolerance(name=n, position=v) for n, v in path],
            goal_tolerance=[JointTolerance(name=n, position=v) for n, v in goal],
            goal_time_tolerance=duration(goal_time))
        feedback = []
        sent = time.monotonic()
        fut = self.client.send_goal_async(msg, feedback_callback=lambda m: feedback.append((time.monotonic(), m)))
        answered = []
        fut.add_done_callback(lambda f: answered.append(time.monotonic()))
        self.rig.spin_until(lambda: answered, 5.0, "goal response")
        FIGURES.setdefault("accept_ms", []).append(1e3 * (answered[0] - sent))
        return fut.result(), feedback

    def result(self, handle, k, limit=3000):
        """Tick from ``k`` until the goal's result comes; (status, result, next tick)."""
        fut = handle.get_result_async()
        end = k + limit
        while not fut.done():
            assert k < end, "no result"
            self.tick(k)
            k += 1
        return fut.result().status, fut.result().result, k


def full(q):
    return [list(JOINTS), q]


def test_full_goal_succeeds_with_feedback_and_controller_state(rig):
    d = Arm(rig)
    d.offset = lambda k: ([0.001] * 7, [0.0] * 7)  # the robot 1 mrad off the desired positions
    d.start()
    target = [3 * DEG, -2 * DEG, 0.0, 1 * DEG, 0.0, 0.0, 2 * DEG]
    # as MoveIt sends it: the start state at time 0, then the target
    h, fb = d.send(JOINTS, [[0.0] * 7, target], [0.0, 0.5], path=[(j, 0.01) for j in JOINTS],
                   goal=[(j, 0.002) for j in JOINTS], goal_time=0.2)
    assert h.accepted
    wall0 = time.monotonic()
    status, res, k_end = d.result(h, 21)
    wall = time.monotonic() - wall0
    assert (status, res.error_code, res.error_string) == (GoalStatus.STATUS_SUCCEEDED, R.SUCCESSFUL,
                                                          "Goal successfully reached!")
    expected = core().plan(core().make_goal(JOINTS, [target], times_s=[0.5]), 21 * TICK_S, [0.0] * 7)
    for k in range(21, k_end):
        assert d.setpoints[k] == tuple(expected.sample_tick(k)), k
    assert d.setpoints[k_end - 1][0] == pytest.approx(target, abs=1e-12)
    # feedback: every 50 ms of stamp time (action_monitor_rate_hz 20), desired exactly the plan's
    stamps = [stamp_s(m.feedback.header.stamp) for _, m in fb]
    assert len(fb) >= 10 and all(b - a == pytest.approx(0.05) for a, b in zip(stamps, stamps[1:]))
    for _, m in fb:
        f, s = m.feedback, stamp_s(m.feedback.header.stamp)
        assert list(f.joint_names) == list(JOINTS)
        q_d, qd_d, _ = expected.sample(round(s * 1000) * TICK_S)
        assert list(f.desired.positions) == q_d and list(f.desired.velocities) == qd_d
        assert list(f.actual.positions) == pytest.approx([v + 0.001 for v in q_d], abs=1e-12)
        assert list(f.error.positions) == pytest.approx([-0.001] * 7, abs=1e-12)
    # ~/controller_state at 50 Hz of stamp time, reference / feedback / error, output empty
    cs = [m for m in d.states if stamp_s(m.header.stamp) >= 0.03]
    assert all(stamp_s(b.header.stamp) - stamp_s(a.header.stamp) == pytest.approx(0.02) for a, b in zip(cs, cs[1:]))
    m = cs[-1]
    assert list(m.joint_names) == list(JOINTS) and list(m.error.positions) == pytest.approx([-0.001] * 7)
    assert list(m.reference.positions) == expected.sample(round(stamp_s(m.header.stamp) * 1000) * TICK_S)[0]
    assert not list(m.output.positions) and list(m.feedback.positions) == pytest.approx(
        [v + 0.001 for v in m.reference.positions], abs=1e-12)
    s = d.wait_status(lambda s: s["state"] == "succeeded", "succeeded")
    assert s["last_result"]["action"] == {"status": "succeeded", "error_code": 0,
                                          "error_string": "Goal successfully reached!"}
    FIGURES["feedback_sim_hz"] = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    FIGURES["feedback_wall_hz"] = len(fb) / wall
    FIGURES["ticks_per_wall_s"] = (k_end - 21) / wall


def test_partial_goal_refused_by_default_then_executed_while_the_others_hold(rig):
    d = Arm(rig, initial_posture="P1")
    p1 = description.load_postures()["P1"]
    d.start()
    names, q = ["J5", "J2"], [p1[4] + 4 * DEG, p1[1] - 3 * DEG]
    h, _ = d.send(names, [q], [0.4])
    assert not h.accepted
    s = d.wait_status(lambda s: s["last_rejection"], "rejection")
    assert "Joints on incoming trajectory don't match the controller joints" in s["last_rejection"]["reason"]
    assert d.node.set_parameters([Parameter("allow_partial_joints_goal", value=True)])[0].successful
    h, _ = d.send(names, [q], [0.4])
    assert h.accepted
    status, res, k_end = d.result(h, 21)
    assert (status, res.error_code) == (GoalStatus.STATUS_SUCCEEDED, R.SUCCESSFUL)
    for k in range(0, k_end):
        sp_q, sp_qd, _ = d.setpoints[k]
        for i in (0, 2, 3, 5, 6):  # the joints the goal does not name hold their position
            assert sp_q[i] == p1[i] and sp_qd[i] == 0.0, (k, i)
    assert d.setpoints[k_end - 1][0][4] == pytest.approx(q[0]) and d.setpoints[k_end - 1][0][1] == pytest.approx(q[1])
    assert any(d.setpoints[k][1][1] != 0.0 for k in range(21, k_end))  # J2 moved


def test_path_tolerance_violation_aborts_and_decelerates_to_rest(rig):
    d = Arm(rig)
    d.offset = lambda k: ([0.02 if k >= 200 else 0.0] + [0.0] * 6, [0.0] * 7)  # J1 falls behind at 0.2 s
    d.start()
    target = [20 * DEG] + [0.0] * 6
    h, _ = d.send(JOINTS, [target], [1.0], path=[("J1", 0.01)])
    assert h.accepted
    status, res, k = d.result(h, 21)
    assert (status, res.error_code, res.error_string) == (GoalStatus.STATUS_ABORTED, R.PATH_TOLERANCE_VIOLATED,
                                                          "Aborted due to path tolerance violation")
    d.run(k, k + 300)
    running = core().plan(core().make_goal(JOINTS, [target], times_s=[1.0]), 21 * TICK_S, [0.0] * 7)
    k_stop = next(k for k in range(21, k + 300) if d.setpoints[k] != tuple(running.sample_tick(k)))
    assert k_stop > 200
    stopping = running.stopped(k_stop * TICK_S)
    for kk in range(k_stop, k + 300):
        assert d.setpoints[kk] == tuple(stopping.sample_tick(kk)), kk
    assert d.setpoints[k + 299][1] == [0.0] * 7 and 0 < d.setpoints[k + 299][0][0] < target[0]
    s = d.wait_status(lambda s: s["state"] == "aborted", "at rest: aborted")
    assert "path tolerance violated" in s["last_result"]["reason"] and "J1 position error" in s["last_result"]["reason"]
    assert s["last_result"]["action"]["error_code"] == R.PATH_TOLERANCE_VIOLATED


def test_goal_tolerance_missed_after_goal_time_ends_goal_tolerance_violated(rig):
    # the node's defaults (constraints.*), as the controller's parameters
    d = Arm(rig, **{"constraints.J3.goal": 0.005, "constraints.goal_time": 0.05})
    d.offset = lambda k: ([0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.0], [0.0] * 7)  # J3 10 mrad off, always
    d.start()
    h, _ = d.send(JOINTS, [[0.0, 0.0, 3 * DEG, 0.0, 0.0, 0.0, 0.0]], [0.4])
    status, res, _ = d.result(h, 21)
    assert (status, res.error_code) == (GoalStatus.STATUS_ABORTED, R.GOAL_TOLERANCE_VIOLATED)
    # ends at 0.421 s; the first state more than 0.05 s later is stamped 0.48 s
    assert res.error_string == "Aborted due to goal_time_tolerance exceeding by 0.059000 seconds"
    assert any(s["state"] == "settling" for s in d.status)  # between the trajectory's end and the verdict
    s = d.wait_status(lambda s: s["state"] == "aborted", "aborted")
    assert "J3 position error" in s["last_result"]["reason"]


def test_cancel_ends_canceled_and_decelerates_to_rest(rig):
    d = Arm(rig)
    d.start()
    target = [20 * DEG, -10 * DEG] + [0.0] * 5
    h, _ = d.send(JOINTS, [target], [1.0])
    d.run(21, 250)
    fut = h.cancel_goal_async()
    rig.spin_until(fut.done, 5.0, "cancel response")
    assert len(fut.result().goals_canceling) == 1
    status, res, k = d.result(h, 250)
    assert (status, res.error_code, res.error_string) == (GoalStatus.STATUS_CANCELED, R.SUCCESSFUL, "")
    d.run(k, k + 300)
    running = core().plan(core().make_goal(JOINTS, [target], times_s=[1.0]), 21 * TICK_S, [0.0] * 7)
    stopping = running.stopped(250 * TICK_S)  # applied at the next tick processed
    for kk in range(250, k + 300):
        assert d.setpoints[kk] == tuple(stopping.sample_tick(kk)), kk
    assert d.setpoints[k + 299][1] == [0.0] * 7
    s = d.wait_status(lambda s: s["state"] == "cancelled", "at rest: cancelled")
    assert s["last_result"]["outcome"] == "cancelled" and 0 < s["last_result"]["progress"] < 1


def test_a_new_goal_preempts_the_running_one_as_the_controller_does(rig):
    d = Arm(rig)
    d.start()
    first = [20 * DEG] + [0.0] * 6
    h1, _ = d.send(JOINTS, [first], [1.0])
    d.run(21, 200)
    second = [5 * DEG, -3 * DEG] + [0.0] * 5
    h2, _ = d.send(JOINTS, [second], [0.8])
    assert h2.accepted
    r1 = h1.get_result_async()
    rig.spin_until(r1.done, 5.0, "result of the preempted goal")  # at acceptance, before any tick
    assert (r1.result().status, r1.result().result.error_code, r1.result().result.error_string) == (
        GoalStatus.STATUS_ABORTED, R.INVALID_GOAL, "Current goal preempted by new incoming action.")
    status, res, k = d.result(h2, 200)
    assert (status, res.error_code) == (GoalStatus.STATUS_SUCCEEDED, R.SUCCESSFUL)
    running = core().plan(core().make_goal(JOINTS, [first], times_s=[1.0]), 21 * TICK_S, [0.0] * 7)
    replaced = core().plan(core().make_goal(JOINTS, [second], times_s=[0.8]), 200 * TICK_S, running)
    for kk in range(200, k):
        assert d.setpoints[kk] == tuple(replaced.sample_tick(kk)), kk
    r = [s for s in d.status if (s["last_result"] or {}).get("goal_id") == 1][-1]["last_result"]
    assert r["outcome"] == "cancelled" and "preempted by action goal 2" in r["reason"]


def test_invalid_goals_are_rejected_with_a_reason_and_nothing_moves(rig):
    d = Arm(rig, echo=False)
    d.run(0, 21)
    ok = [1 * DEG] * 7
    d.rig.spin_for(0.5)
    assert not d.client.server_is_ready()   # no /joint_states yet: no server (the controller is not active)
    d.echo = True
    d.start(21, 41)
    nan, far = [float("nan")] + ok[1:], [ok[0], 40 * DEG] + ok[2:]
    bad = [
        (dict(names=[], points=[[]], times=[0.5]), "Empty joint names on incoming trajectory."),
        (dict(names=JOINTS, points=[], times=[]), "Empty trajectory received."),
        (dict(names=list(JOINTS[:6]) + ["J8"], points=[ok], times=[0.5]), "Incoming joint J8 doesn't match"),
        (dict(names=JOINTS, points=[nan], times=[0.5]), "J1 position nan is not a finite number"),
        (dict(names=JOINTS, points=[far], times=[0.5]), "J2 position 40 deg is outside its work range"),
        (dict(names=JOINTS, points=[ok[:6]], times=[0.5]), "Mismatch between joint_names size (7) and positions (6)"),
        (dict(names=JOINTS, points=[ok, ok], times=[0.5, 0.5]), "is not after point 0"),
        (dict(names=JOINTS, points=[ok], times=[0.5], velocities=[[0.1] * 7]), "non-zero velocity values"),
        (dict(names=JOINTS, points=[ok], times=[0.2]), "shorter than accel time + decel time"),
        (dict(names=JOINTS, points=[ok], times=[0.01], stamp_ns=10_000_000), "ends in the past"),
    ]
    for kw, reason in bad:
        n = len([s for s in d.status if s["last_rejection"]])
        h, _ = d.send(**kw)
        assert not h.accepted, reason
        s = d.wait_status(lambda s: s["last_rejection"] and len([x for x in d.status if x["last_rejection"]]) > n,
                          reason)
        assert reason in s["last_rejection"]["reason"], s["last_rejection"]
    for q, qd, _ in d.run(41, 60):
        assert q == [0.0] * 7 and qd == [0.0] * 7
    node = d.node
    for name, value, why in (("constraints.J1.goal", -0.1, "constraints.J1.goal"),
                             ("action_monitor_rate_hz", 0.0, "action_monitor_rate_hz"),
                             ("action_name", "/x", "read-only")):
        r = node.set_parameters([Parameter(name, value=value)])[0]
        assert not r.successful and why in r.reason, (name, r.reason)


def test_zz_print_figures():
    """The measured figures (pytest -s shows them)."""
    if FIGURES:
        acc = FIGURES.get("accept_ms", [])
        print(f"\nFollowJointTrajectory: goal sent -> accepted median {sorted(acc)[len(acc) // 2]:.2f} ms, "
              f"max {max(acc):.2f} ms over {len(acc)} goals; feedback {FIGURES.get('feedback_sim_hz', 0):.2f} Hz "
              f"of sim time, {FIGURES.get('feedback_wall_hz', 0):.1f} Hz of wall time at "
              f"{FIGURES.get('ticks_per_wall_s', 0):.0f} ticks per wall second in this test")
