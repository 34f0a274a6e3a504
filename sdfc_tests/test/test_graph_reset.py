"""The whole graph (sdfc.bringup, shared-memory wiring) follows a simulator reset: /sim_node/reset
starts a new wiring epoch at tick 0, the drivers re-home, joint_state_node starts over, and
/joint_states and the dynamics come again, in lock-step and in real time (issue 12, defect 1:
the lock-step graph used to freeze for good at tick 1)."""
import os
import pathlib
import time

import pytest

pytest.importorskip("rclpy")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from sdfc_msgs.msg import Dynamics  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from sdfc import bringup, bus  # noqa: E402


def _tick(msg) -> int:
    return (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec) // 1_000_000


@pytest.mark.parametrize("realtime", [False, True], ids=["lockstep", "realtime"])
def test_the_graph_runs_on_after_a_simulator_reset(tmp_path, realtime):
    domain = int(os.environ["ROS_DOMAIN_ID"])
    opts = bringup.GraphOptions(realtime=realtime, driver_layout="bus", seed=0)
    sup = bringup.Supervisor(bringup.graph_specs(opts), tmp_path / "logs", env=bringup.child_environment(domain),
                             echo=lambda n, line: None)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("reset_probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    states, dynamics = [], []
    node.create_subscription(JointState, "/joint_states", lambda m: states.append(_tick(m)), 100)
    node.create_subscription(Dynamics, bus.TOPIC_DYNAMICS, lambda m: dynamics.append(int(m.tick)), 100)
    reset = node.create_client(Trigger, "/sim_node/reset")

    def spin_until(cond, timeout, what):
        end = time.monotonic() + timeout
        while not cond():
            ex.spin_once(timeout_sec=0.05)
            if sup.poll() is not None:
                raise AssertionError(f"a process died: {sup.poll().describe()}")
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    try:
        sup.start()
        # (and dynamics: this probe's discovery of the kinematics node can take longer than 600 ticks)
        spin_until(lambda: states and max(states) >= 600 and dynamics, 120.0, "/joint_states past tick 600 and dynamics")
        n_dyn = len(dynamics)
        assert reset.wait_for_service(timeout_sec=30.0)
        future = reset.call_async(Trigger.Request())
        spin_until(future.done, 30.0, "the reset to answer")
        assert future.result().success, future.result().message
        n_before = len(states)
        spin_until(lambda: any(t < 300 for t in states[n_before:]) and states[-1] >= 300, 120.0,
                   "/joint_states of the new epoch past tick 300")
        after = states[n_before:]
        restart = next(i for i, t in enumerate(after) if t < 300)
        assert after[restart:] == sorted(after[restart:])            # in order again from the reset on
        # kinematics follows too (its topic's messages may reach this probe after /joint_states' do)
        spin_until(lambda: any(t < 300 and t % 20 == 0 for t in dynamics[n_dyn:]), 30.0,
                   "dynamics of the new epoch (a tick < 300 after the reset)")
    finally:
        codes = sup.stop()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert all(c == 0 for c in codes.values()), codes
    sim_log = (pathlib.Path(tmp_path) / "logs" / "sim_node.log").read_text()
    assert "Traceback" not in sim_log, sim_log[-2000:]
