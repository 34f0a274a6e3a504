"""Multi-process ROS graph: trajectory_node + kinematics_node as processes, this test as the sim.

The test process stands in for the simulator and the joint-state node: each step publishes
/clock = k ms and sensor_frames(k), waits for setpoints(k), and every 10 ticks publishes
/joint_states(k) with the desired pose (perfect tracking). It does not wait for the kinematics
node, so missed or extra dynamics messages show in the rate. Sim time advances 1 ms per step. Asserts: M_k/G_k arrive at 50 Hz +- 1 % in sim
time over >= 2 s, each equal to the core's for the pose sent; a goal sent on the topic moves the
setpoints.
"""
import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("rclpy")
model = pytest.importorskip("sdfc.model")
urdf = pytest.importorskip("sdfc.urdf")
pytestmark = [pytest.mark.ros]

import rclpy  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from sdfc_msgs.msg import Dynamics  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray, Header, String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from sdfc import bus, bus_messages, description  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
SIM_TICKS = 2101          # ticks 0..2100: dynamics at 0, 20, .., 2100 span 2.1 s of sim time
GOAL_TICK = 50
WALL_TIMEOUT_S = 10.0     # per wait; generous for a loaded 2-core machine


def _stamp(k):
    ns = k * 1_000_000
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def _start(module, *ros_args):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "sdfc_controller"), str(ROOT / "src"),
                                         env.get("PYTHONPATH", "")])
    return subprocess.Popen([sys.executable, "-m", f"sdfc_controller.{module}", "--ros-args",
                             "-p", "use_sim_time:=true", *ros_args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.fixture
def graph():
    procs = [_start("trajectory_node", "-p", "accel_time_s:=0.3", "-p", "decel_time_s:=0.6", "-p", "lockstep:=true",
                    "-p", "publish_setpoints:=true"),
             _start("kinematics_node")]
    yield procs
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)  # Ctrl-C, as a user stops a node
    for p in procs:
        try:
            out, _ = p.communicate(timeout=30)  # generous: the 2-core machine may be busy
        except subprocess.TimeoutExpired:
            p.terminate()
            try:
                out, _ = p.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                out, _ = p.communicate()
        print(f"--- {p.args[2]} (exit {p.returncode})\n{out[-3000:]}")
        assert p.returncode == 0, f"{p.args[2]} exited with {p.returncode}"


def test_dynamics_at_50_hz_in_sim_time_and_goal_moves_setpoints(graph):
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("sim_stand_in", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    setpoints, dynamics, status, compute = {}, {}, [], []
    try:
        pub_clock = node.create_publisher(Clock, "/clock", 10)
        pub_frames = node.create_publisher(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, 10)
        pub_js = node.create_publisher(JointState, "/joint_states", 10)
        pub_goal = node.create_publisher(JointTrajectory, "/sdfc/trajectory/joint_trajectory", 10)

        def on_sp(m):
            k, q, qd, qdd = bus.unpack_setpoints(m.data)
            setpoints[k] = (q, qd)

        def on_dyn(m):
            k, M_k, G_k, q = bus.unpack_dynamics(bus_messages.array_of_msg("dynamics", m))
            dynamics[k] = (M_k, G_k, q)

        subs = [node.create_subscription(Float64MultiArray, bus.TOPIC_SETPOINTS, on_sp, 10),
                node.create_subscription(Dynamics, bus.TOPIC_DYNAMICS, on_dyn, 10),
                node.create_subscription(String, "/sdfc/trajectory/status",
                                         lambda m: status.append(json.loads(m.data)), 10),
                node.create_subscription(Float64, "/kinematics_node/compute_time_us",
                                         lambda m: compute.append(m.data), 100)]

        def spin_until(cond, what, timeout=WALL_TIMEOUT_S):
            deadline = time.monotonic() + timeout
            while not cond():
                for p in graph:
                    assert p.poll() is None, f"{p.args[2]} died"
                assert time.monotonic() < deadline, f"timed out waiting for {what}"
                ex.spin_once(timeout_sec=0.01)

        # /joint_states: kinematics and trajectory (the action's "actual") both listen; wait for both, or
        # the tick-0 joint state can reach only the trajectory node and dynamics(0) never comes
        spin_until(lambda: (pub_frames.get_subscription_count() and pub_js.get_subscription_count() >= 2
                            and pub_goal.get_subscription_count() and pub_clock.get_subscription_count() >= 2
                            and all(s.get_publisher_count() for s in subs)), "discovery", 60.0)
        pose_sent = {}
        for k in range(SIM_TICKS):
            pub_clock.publish(Clock(clock=_stamp(k)))
            pub_frames.publish(Float64MultiArray(data=bus.pack_sensor_frames(k, [1] * 7, [0.0] * 7)))
            spin_until(lambda: k in setpoints, f"setpoints({k})")
            if k % 10 == 0:  # the joint-state node's cadence; pose = desired (perfect tracking)
                q = list(setpoints[k][0])
                pose_sent[k] = q
                pub_js.publish(JointState(header=Header(stamp=_stamp(k)), name=list(description.JOINTS),
                                          position=q, velocity=[0.0] * 7, effort=[0.0] * 7))
                if k % 20 == 0:  # lock-step: the drivers would wait for dynamics(k) before tick k+1
                    spin_until(lambda: k in dynamics, f"dynamics({k})")
            if k == GOAL_TICK:
                pub_goal.publish(JointTrajectory(joint_names=list(description.JOINTS), points=[
                    JointTrajectoryPoint(positions=[math.radians(30.0), math.radians(-40.0), 0.0,
                                                    math.radians(-20.0), 0.0, math.radians(10.0), 0.0])]))
                spin_until(lambda: any(s["pending_goal_id"] == 1 or s["goal_id"] == 1 or s["last_rejection"]
                                       for s in status), "goal accepted")
                assert not status[-1]["last_rejection"], status[-1]
        last_grid = (SIM_TICKS - 1) // 20 * 20
        try:  # the kinematics node is not waited for on the way: count what arrived
            spin_until(lambda: last_grid in dynamics, "the last dynamics message")
        except AssertionError:
            pass
        ticks = sorted(dynamics)
        assert all(t % 20 == 0 for t in ticks)  # the 20 ms grid only (ticks 10, 30, .. are ignored)
        window = [t for t in ticks if t <= 2000]
        span_s = (window[-1] - window[0]) * 1e-3
        rate_hz = (len(window) - 1) / span_s
        print(f"M_k/G_k rate {rate_hz:.3f} Hz in sim time over {span_s:.3f} s ({len(window)} updates)")
        assert span_s >= 2.0 and abs(rate_hz - 50.0) <= 0.5
        chain = urdf.load_chain(description.urdf_path())
        P = description.load_normalisers()
        for t in ticks:
            M_k, G_k, q = dynamics[t]
            assert q == pose_sent[t]
            M, G = model.mk_gk(chain, q)
            assert M_k == model.normalise(M, [P[j][0] for j in description.JOINTS])
            assert G_k == model.normalise(G, [P[j][1] for j in description.JOINTS])
        q0 = setpoints[GOAL_TICK][0]
        moved = [max(abs(a - b) for a, b in zip(setpoints[k][0], q0)) for k in range(GOAL_TICK, SIM_TICKS)]
        assert max(moved) > math.radians(20.0)  # the goal moved the setpoints
        assert len(set(dynamics[t][0][1] for t in ticks)) > 1  # and M_2 followed the pose
        if compute:
            print(f"kinematics compute time per update: mean {sum(compute) / len(compute):.1f} us, "
                  f"max {max(compute):.1f} us ({len(compute)} updates)")
    finally:
        ex.remove_node(node)
        node.destroy_node()
        ex.shutdown()
        rclpy.shutdown(context=ctx)
