"""Any single node of the running graph (sdfc.bringup, shared-memory wiring, bus driver) restarted
mid-run rejoins without freezing the others, in lock-step and in real time (issue 12), and the
graph is driven through FollowJointTrajectory as MoveIt drives it, before and after.

One graph per mode; in turn joint_state_node, kinematics_node, trajectory_node, the driver and
the sim are stopped (SIGINT) and started again with the same command line (Supervisor.restart).
What "rejoins" means, per node, is asserted on what a ROS user sees: /joint_states and the
dynamics come again with later stamps, the action server takes goals again and the arm ends
where they say (true position at the link, /sdfc/sim/ground_truth, evaluation only), and a
restarted driver takes over from the last joint state the controller published instead of
re-homing to the start posture (the arm does not jump).

And the action on that graph as MoveIt uses it: full, partial, path-tolerance-violating,
cancelled and preempted goals, each result code and where the arm truly ends.
"""
import json
import math
import os
import pathlib
import time

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("control_msgs")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

import rclpy  # noqa: E402
from action_msgs.msg import GoalStatus  # noqa: E402
from builtin_interfaces.msg import Duration  # noqa: E402
from control_msgs.action import FollowJointTrajectory  # noqa: E402
from control_msgs.msg import JointTolerance  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from sdfc_msgs.msg import Dynamics, GroundTruth  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from sdfc import wiring, bringup, bus, description  # noqa: E402

DEG = math.pi / 180
ACTION = "/sdfc_arm_controller/follow_joint_trajectory"
TOL_DEG = 0.5   # the goal tolerance the goals ask for (checked by the node on the Hall angles) [deg]
SETTLE_TICKS = 500   # lock-step: the true angles are read this long after a goal's result [ticks of 1 ms]
JOINTS = list(description.JOINTS)


def _tick(msg) -> int:
    return (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec) // 1_000_000


class Graph:
    """The supervised graph and a probe node: /joint_states, dynamics, ground truth, an action client."""

    def __init__(self, tmp_path, realtime, extra=None, layout="bus"):
        domain = int(os.environ["ROS_DOMAIN_ID"])
        opts = bringup.GraphOptions(realtime=realtime, driver_layout=layout, seed=0, robot_state=False,
                                    extra=extra or {})
        specs = bringup.graph_specs(opts)
        sim = next(sp for sp in specs if sp.name == "sim_node")
        self.harness = next((a.split(":=", 1)[1] for a in sim.argv if a.startswith("wiring_name:=")), None)
        self.sup = bringup.Supervisor(specs, tmp_path / "logs",
                                      env=bringup.child_environment(domain), echo=lambda n, line: None)
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("restart_probe", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.states, self.dynamics, self.truth, self.status = [], [], [], []
        self.accept_ms = []   # goal sent -> goal response [ms, wall clock]
        # (velocity tolerance [rad/s] at the end, goal_time_tolerance [s]): in real time the servo
        # runs on held duties for a quarter of the ticks on 2 cores (issue 11) and settles slower;
        # 0 velocity tolerance: the node's stopped_velocity_tolerance (0.01 rad/s). Lock-step 3 s: an
        # unstamped goal's plan can reach the drivers after its start on a loaded machine (the graph
        # runs ahead of the wall clock; the driver logs "plan ... arrived N ms late"), and the low-gain
        # servo then settles later (CI once aborted the first goal with 1 s)
        self.goal_slack = (0.2, 5) if realtime else (0.0, 3)
        self.node.create_subscription(String, "/sdfc/trajectory/status",
                                      lambda m: self.status.append(json.loads(m.data)), 100)
        self.node.create_subscription(JointState, "/joint_states",
                                      lambda m: self.states.append((_tick(m), list(m.position))), 100)
        self.node.create_subscription(Dynamics, bus.TOPIC_DYNAMICS, lambda m: self.dynamics.append(int(m.tick)), 100)
        self.node.create_subscription(GroundTruth, bus.TOPIC_GROUND_TRUTH, self._on_truth, 100)
        self.client = ActionClient(self.node, FollowJointTrajectory, ACTION)

    def start(self):
        """Start the graph, then wait until the probe has discovered what it listens to (a lock-step
        graph can finish its first 2 s goal in 1.6 s of wall time, before DDS discovery matched the
        probe's dynamics subscription or the action's feedback: CI saw 0 dynamics and 1 feedback)."""
        self.sup.start()
        topics = ("/sdfc/trajectory/status", "/joint_states", bus.TOPIC_DYNAMICS, bus.TOPIC_GROUND_TRUTH,
                  ACTION + "/_action/feedback")
        self.spin_until(lambda: all(self.node.count_publishers(t) >= 1 for t in topics)
                        and self.client.server_is_ready(), 120.0, "the probe to discover the graph")

    def _on_truth(self, msg):
        self.truth.append((int(msg.tick), list(msg.q)))

    def spin_until(self, cond, timeout, what):
        end = time.monotonic() + timeout
        while not cond():
            self.ex.spin_once(timeout_sec=0.05)
            ended = self.sup.poll()
            if ended is not None:
                raise AssertionError(f"a process died: {ended.describe()}")
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def states_after(self, n, tick, count=1):
        """Wait for ``count`` /joint_states past index n with a stamp after ``tick``."""
        self.spin_until(lambda: sum(1 for t, _ in self.states[n:] if t > tick) >= count, 120.0,
                        f"/joint_states after tick {tick}")

    def send(self, q_goal, names=JOINTS, seconds=2.0, tol=TOL_DEG * DEG, path=()):
        tol_v, goal_time = self.goal_slack
        """A goal as MoveIt's controller handle sends it (``path``: (joint, position tolerance
        [rad])); the accepted goal handle and its feedback list."""
        self.spin_until(lambda: self.client.server_is_ready(), 60.0, "the action server")
        traj = JointTrajectory(joint_names=list(names))
        traj.points.append(JointTrajectoryPoint(positions=[float(v) for v in q_goal],
                                                time_from_start=Duration(sec=int(seconds),
                                                                         nanosec=int((seconds % 1) * 1e9))))
        goal = FollowJointTrajectory.Goal(trajectory=traj,
                                          path_tolerance=[JointTolerance(name=n, position=v) for n, v in path],
                                          goal_tolerance=[JointTolerance(name=n, position=tol, velocity=tol_v)
                                                          for n in names],
                                          goal_time_tolerance=Duration(sec=goal_time))
        feedback = []
        sent = time.monotonic()
        fut = self.client.send_goal_async(goal, feedback_callback=feedback.append)
        self.spin_until(fut.done, 30.0, "the goal response")
        self.accept_ms.append(1e3 * (time.monotonic() - sent))
        handle = fut.result()
        assert handle.accepted
        return handle, feedback

    def prime_feedback(self, q_now, tries=3):
        """Hold goals at ``q_now`` until one's feedback reaches the probe: the probe seeing the
        feedback publisher does not mean that publisher has matched the probe's reader yet, and a
        lock-step graph can finish a 2 s goal in about 0.5 s of wall time (CI saw 1 feedback of 40)."""
        accepted = len(self.accept_ms)
        for _ in range(tries):
            handle, feedback = self.send(q_now, seconds=0.5)
            res = handle.get_result_async()
            self.spin_until(lambda: feedback or res.done(), 60.0, "the hold goal's feedback or result")
            self.spin_until(res.done, 60.0, "the hold goal's result")
            if feedback:
                del self.accept_ms[accepted:]     # (the figures are the real goals')
                return
        raise AssertionError(f"no action feedback reached the probe in {tries} hold goals")

    def result(self, handle):
        """(status, error code, error string) of the goal, waited for."""
        res = handle.get_result_async()
        self.spin_until(res.done, 120.0, "the goal result")
        r = res.result()
        return r.status, r.result.error_code, r.result.error_string

    def logs(self, names=("trajectory_node", "driver_bus"), chars=2500):
        """The tails of the named nodes' logs: the failure message of a goal that ended otherwise."""
        out = []
        for n in names:
            f = self.sup.run_dir / f"{n}.log"
            if f.exists():
                out.append(f"--- {n}.log ---\n{f.read_text()[-chars:]}")
        return "\n".join(out)

    def succeeded(self, handle):
        """Assert that the goal succeeded; else its result and the nodes' logs say why not."""
        status, code, text = self.result(handle)
        assert (status, code) == (GoalStatus.STATUS_SUCCEEDED, FollowJointTrajectory.Result.SUCCESSFUL), \
            f"{(status, code, text)}\n{self.logs()}"

    def move(self, q_goal, seconds=2.0, tol=TOL_DEG * DEG):
        """A full goal as MoveIt sends it; returns (status, error code); waits for the result."""
        status, code, _ = self.result(self.send(q_goal, seconds=seconds, tol=tol)[0])
        return status, code

    def after_ticks(self, ticks):
        """Wait until the arm (the wiring harness' tick) is ``ticks`` past where it is now."""
        if not self.harness:
            raise AssertionError("no wiring harness to read the arm's tick from")
        tick = lambda: int((wiring.inspect(self.harness) or {}).get("tick", -1))  # noqa: E731
        k0 = tick()
        self.spin_until(lambda: tick() >= k0 + ticks, 60.0, f"{ticks} ticks after tick {k0}")

    def true_q(self):
        """The arm's true joint angles [rad] at (or just after) the tick the arm is at when this is
        called: read from the wiring harness, so a backlog of ground-truth messages in this probe
        (the graph runs freely in lock-step, faster than this process reads) is never taken as now."""
        info = wiring.inspect(self.harness) if self.harness else None
        k = int(info["tick"]) if info else -1
        n = len(self.truth)
        self.spin_until(lambda: len(self.truth) > n + 1 and self.truth[-1][0] >= k, 30.0, f"ground truth of tick {k}")
        return self.truth[-1][1]

    def close(self):
        codes = self.sup.stop()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        return codes


@pytest.mark.parametrize("realtime", [False, True], ids=["lockstep", "realtime"])
def test_every_node_restarted_mid_run_rejoins(tmp_path, realtime):
    g = Graph(tmp_path, realtime)
    home = description.load_postures()["home"]
    target = list(home)
    target[0] += 10 * DEG
    target[3] -= 8 * DEG
    R = FollowJointTrajectory.Result

    def goal(q_goal, what):
        """Lock-step: the goal succeeds and the arm truly ends within its tolerance. Real time (the
        protocol only: on 2 cores a quarter of the ticks run on held duties and the accuracy is
        issue 11's, measured by `sdfc bench`): the goal is taken and runs to its end, and the arm
        truly moves most of the way there."""
        start = g.true_q()
        status, code = g.move(q_goal)
        if not realtime:      # where the arm ends: settled, 0.5 s after the result (the final approach)
            g.after_ticks(SETTLE_TICKS)
        q = g.true_q()
        if not realtime:
            assert (status, code) == (GoalStatus.STATUS_SUCCEEDED, R.SUCCESSFUL), what
            assert max(abs(a - b) for a, b in zip(q, q_goal)) < TOL_DEG * DEG, (what, q, q_goal)
            return
        assert (status, code) in ((GoalStatus.STATUS_SUCCEEDED, R.SUCCESSFUL),
                                  (GoalStatus.STATUS_ABORTED, R.GOAL_TOLERANCE_VIOLATED)), (what, status, code)
        for a, b, c in zip(start, q_goal, q):
            if abs(b - a) >= 3 * DEG:
                assert (c - a) / (b - a) > 0.5, (what, a, b, c)

    try:
        g.start()
        g.states_after(0, 300)
        goal(target, "the first goal")

        for name in ("joint_state_node", "kinematics_node"):
            n, last_state = len(g.states), g.states[-1][0]
            last_dyn = g.dynamics[-1]
            g.sup.restart(name)
            g.states_after(n, last_state, count=5)
            g.spin_until(lambda: g.dynamics[-1] > last_dyn + 40, 120.0, f"dynamics after restarting {name}")

        g.sup.restart("trajectory_node")
        target2 = list(target)
        target2[1] += 5 * DEG
        goal(target2, "a goal after restarting trajectory_node")

        n, last_state = len(g.states), g.states[-1][0]
        q_before = g.states[-1][1]
        g.sup.restart("driver_bus")
        g.states_after(n, last_state, count=20)
        q_after = g.states[-1][1]
        # re-homed on the last /joint_states; in real time the joints sagged at the safe state meanwhile
        jump = max(abs(a - b) for a, b in zip(q_after, q_before))
        assert jump < (3.0 if realtime else 1.0) * DEG, (q_before, q_after)
        goal(target, "a goal after restarting the driver")

        n, n_status, old_tick = len(g.states), len(g.status), g.states[-1][0]
        g.sup.restart("sim_node")            # a new simulated world: the arm starts again at the keyframe
        g.spin_until(lambda: any(t < 200 for t, _ in g.states[n:]) and g.states[-1][0] > 300, 120.0,
                     "/joint_states of the restarted sim past tick 300")
        g.spin_until(lambda: any((s["tick"] or 0) < old_tick for s in g.status[n_status:]), 60.0,
                     "trajectory_node to follow the restarted sim's clock")
        goal(target2, "a goal after restarting the sim")
    finally:
        codes = g.close()
    assert all(c == 0 for c in codes.values()), codes
    for log in pathlib.Path(tmp_path, "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(), log


def test_one_of_seven_per_joint_drivers_restarted_mid_move_rejoins(tmp_path):
    """Per-joint layout, lock-step: J2's driver is restarted while the arm stands after a move (the
    sim waits for its duty meanwhile); it re-homes on the last /joint_states, so its Hall angle
    is the joint's true angle (not the start posture's), the others never noticed, and the next
    goal ends where it says."""
    g = Graph(tmp_path, False, layout="per-joint")
    home = description.load_postures()["home"]
    a = list(home)
    a[1] += 6 * DEG
    a[0] += 5 * DEG
    try:
        g.start()
        g.states_after(0, 300)
        assert g.move(a) == (GoalStatus.STATUS_SUCCEEDED, FollowJointTrajectory.Result.SUCCESSFUL)
        n, last, q_before = len(g.states), g.states[-1][0], g.states[-1][1]
        g.sup.restart("driver_J2")
        # past the new driver's power-up (its 20-tick current-offset calibration runs at duty 0, so a
        # loaded J2 sags a count or two meanwhile): its Hall angle is where the joint truly is
        g.states_after(n, last + 100, count=5)
        k, q_after = g.states[-1]
        g.spin_until(lambda: any(t >= k for t, _ in g.truth), 30.0, f"ground truth of tick {k}")
        q_true = next(q for t, q in g.truth if t >= k)
        assert abs(q_after[1] - q_true[1]) < 0.4 * DEG, (k, q_after[1], q_true[1])   # ~2 Hall counts of J2
        assert abs(q_after[1] - q_before[1]) < 1.0 * DEG, (q_before[1], q_after[1])
        b = list(home)
        assert g.move(b) == (GoalStatus.STATUS_SUCCEEDED, FollowJointTrajectory.Result.SUCCESSFUL)
        q = g.true_q()
        assert max(abs(x - y) for x, y in zip(q, b)) < TOL_DEG * DEG, q
        log = (pathlib.Path(tmp_path) / "logs" / "driver_J2.log").read_text()
        assert "joined a running arm" in log and "re-homing on /joint_states" in log, log[-1500:]
    finally:
        codes = g.close()
    assert all(c == 0 for c in codes.values()), codes


def test_follow_joint_trajectory_goals_on_the_running_graph(tmp_path):
    """As MoveIt drives an arm: full, partial, path-tolerance-violating, cancelled and preempted
    goals to the lock-step graph; result codes and where the arm truly ends (at the link)."""
    R = FollowJointTrajectory.Result
    g = Graph(tmp_path, False, extra={"trajectory_node": {"allow_partial_joints_goal": True}})
    home = description.load_postures()["home"]

    def at(q, ref, tol_deg, joints=range(7)):
        return max(abs(q[i] - ref[i]) for i in joints) < tol_deg * DEG

    try:
        g.start()
        g.states_after(0, 300)
        g.prime_feedback(g.states[-1][1])
        a = list(home)
        a[0] += 12 * DEG
        a[3] -= 8 * DEG
        handle, feedback = g.send(a)
        g.succeeded(handle)
        assert len(feedback) >= 20                              # 20 Hz over a 2 s move
        q_true = g.true_q()
        assert at(q_true, a, TOL_DEG), (q_true, a)
        fb_t = [f.feedback.header.stamp.sec + f.feedback.header.stamp.nanosec * 1e-9 for f in feedback]
        q_hall = g.states[-1][1]
        print(f"\n[figures] goal accepted in {g.accept_ms[0]:.1f} ms (wall); feedback "
              f"{(len(fb_t) - 1) / (fb_t[-1] - fb_t[0]):.1f} Hz (sim time); 2 s move's final error max "
              f"{max(abs(x - y) for x, y in zip(q_true, a)) / DEG:.3f} deg true, "
              f"{max(abs(x - y) for x, y in zip(q_hall, a)) / DEG:.3f} deg Hall")

        # partial: J2 only; the others hold where they are
        before = g.true_q()
        handle, _ = g.send([home[1] + 6 * DEG], names=["J2"])
        g.succeeded(handle)
        q = g.true_q()
        assert abs(q[1] - (home[1] + 6 * DEG)) < TOL_DEG * DEG and at(q, before, 0.3, [0, 2, 3, 4, 5, 6]), q

        # a path tolerance the low-gain servo cannot keep in motion: aborted, the arm stops short
        start = g.true_q()
        b = list(start)
        b[0] -= 10 * DEG
        handle, _ = g.send(b, path=[("J1", 1e-4)])
        status, code, text = g.result(handle)
        assert (status, code) == (GoalStatus.STATUS_ABORTED, R.PATH_TOLERANCE_VIOLATED), text
        g.spin_until(lambda: len(g.truth) > 0, 1.0, "truth")
        g.states_after(len(g.states), g.states[-1][0] + 1500)   # 1.5 s: decelerated to rest
        q = g.true_q()
        assert b[0] < q[0] < start[0] + 0.3 * DEG, (q[0], b[0], start[0])

        # cancelled half way: canceled, at rest between start and goal
        start = g.true_q()
        c = list(start)
        c[0] += 10 * DEG
        # a 6 s goal: the cancel leaves this process after 0.75 s of feedback (sim time) and lands while
        # the freely running lock-step graph is still far from the end, however fast it runs meanwhile
        handle, feedback = g.send(c, seconds=6.0)
        g.spin_until(lambda: len(feedback) >= 15, 60.0, "feedback of the moving goal")
        cancel = handle.cancel_goal_async()
        g.spin_until(cancel.done, 30.0, "the cancel response")
        assert len(cancel.result().goals_canceling) == 1
        assert g.result(handle)[:2] == (GoalStatus.STATUS_CANCELED, R.SUCCESSFUL)
        g.states_after(len(g.states), g.states[-1][0] + 1500)
        q = g.true_q()
        assert start[0] + 0.5 * DEG < q[0] < c[0] - 0.5 * DEG, (start[0], q[0], c[0])

        # preempted by a new goal: the first aborts as JTC reports it, the second ends at its target
        first, second = list(home), list(home)
        first[0] += 5 * DEG
        second[3] -= 5 * DEG
        # (a 6 s first goal: the preempting one lands while it moves, however far the free-running graph
        # got meanwhile; the second's 3 s leave room for the first's stop (up to decel_time_s = 1 s)
        # and its own accel + decel time of 1.5 s: a 2 s goal was rejected when the stop took > 0.5 s)
        h1, f1 = g.send(first, seconds=6.0)
        g.spin_until(lambda: len(f1) >= 5, 60.0, "feedback of the first goal")
        h2, _ = g.send(second, seconds=3.0)
        assert g.result(h1) == (GoalStatus.STATUS_ABORTED, R.INVALID_GOAL,
                                "Current goal preempted by new incoming action.")
        g.succeeded(h2)
        assert at(g.true_q(), second, TOL_DEG), (g.true_q(), second)
        print(f"[figures] goal responses {', '.join(f'{t:.0f}' for t in g.accept_ms)} ms (wall)")
    finally:
        codes = g.close()
    assert all(c == 0 for c in codes.values()), codes
