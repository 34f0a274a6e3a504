"""trajectory_node's /sdfc/trajectory/plan: sampled as a driver samples it, it gives the very
setpoints the node publishes on /sdfc/bus/setpoints, bit for bit (goal, replacement, stop, hold)."""
import math

import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros

from builtin_interfaces.msg import Duration  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from sdfc import bus, description, plan  # noqa: E402
from sdfc.trajectory import JOINTS  # noqa: E402

DEG = math.pi / 180
PLAN_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      history=HistoryPolicy.KEEP_LAST, depth=8)


def bits(sp):
    return [[v.hex() for v in row] for row in sp]


def test_the_plan_samples_the_published_setpoints_to_the_bit(rig):
    from sdfc_controller.trajectory_node import TrajectoryNode

    node = rig.add(TrajectoryNode(context=rig.context, parameter_overrides=[
        Parameter("lockstep", value=True), Parameter("publish_setpoints", value=True),
        Parameter("initial_posture", value="P1"), Parameter("accel_time_s", value=0.1),
        Parameter("decel_time_s", value=0.2), Parameter("max_acceleration_rad_s2", value=[12.0] * 7)]))
    p = rig.probe
    setpoints, plans = {}, []
    p.create_subscription(Float64MultiArray, bus.TOPIC_SETPOINTS,
                          lambda m: setpoints.__setitem__(int(m.data[0]), bus.unpack_setpoints(m.data)[1:]), 100)
    sub_plan = p.create_subscription(Float64MultiArray, plan.TOPIC, lambda m: plans.append(plan.unpack(m.data)),
                                     PLAN_QOS)
    pub_frames = p.create_publisher(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, 10)
    pub_traj = p.create_publisher(JointTrajectory, "/sdfc/trajectory/joint_trajectory", 10)
    pub_js = p.create_publisher(JointState, "/joint_states", 10)
    rig.wait_matched(pub_frames, pub_traj, sub_plan, pub_js)
    rig.spin_for(0.3)
    assert not plans                        # no hold plan before the node knows the arm's state
    p1 = description.load_postures()["P1"]
    pub_js.publish(JointState(name=list(description.JOINTS), position=list(p1)))   # stamp 0: the fresh arm at P1
    rig.spin_until(lambda: plans, 5.0, "the initial plan (transient local)")

    def run(k0, k1):
        for k in range(k0, k1):
            pub_frames.publish(Float64MultiArray(data=bus.pack_sensor_frames(k, [1] * 7, [0.0] * 7)))
            rig.spin_until(lambda: k in setpoints, 5.0, f"setpoints({k})")

    def send(q, t=0.0):
        n = len(plans)
        pub_traj.publish(JointTrajectory(joint_names=list(JOINTS), points=[JointTrajectoryPoint(
            positions=q, time_from_start=Duration(sec=int(t), nanosec=int(round((t % 1) * 1e9))))]))
        rig.spin_until(lambda: node.status()["pending_goal_id"] is not None, 5.0, "goal accepted")
        return n

    clients = {name: p.create_client(Trigger, f"/trajectory_node/{name}") for name in ("stop", "hold")}

    def call(name):
        assert rig.call(clients[name], Trigger.Request()).success

    p1 = description.load_postures()["P1"]
    run(0, 5)
    send([a + b for a, b in zip(p1, [10 * DEG, -6 * DEG, 0, 3 * DEG, 0, 2 * DEG, 5 * DEG])])
    run(5, 120)
    send([a + b for a, b in zip(p1, [-4 * DEG, 2 * DEG, 1 * DEG, 0, 0, 0, 0])], t=0.9)  # replaces it moving
    run(120, 300)
    call("stop")
    run(300, 420)
    send([a + b for a, b in zip(p1, [5 * DEG] * 7)])
    run(420, 470)
    call("hold")
    run(470, 520)
    rig.spin_until(lambda: len(plans) == 6, 5.0, "six plans")
    assert [(i - plans[0][0], e) for i, e, _ in plans] == [(i, 0) for i in range(6)]  # start-up, goal, replacement, stop, goal, hold
    assert [t.t_begin for _, _, t in plans] == [k * 0.001 for k in (0, 5, 120, 300, 420, 470)]
    buf = plan.PlanBuffer(p1)  # as a driver: plans in id order, tick k from the newest with t_begin <= k ms
    for plan_id, _, traj in plans:
        buf.add(plan_id, traj)
    for k in range(0, 520):
        assert bits(buf.sample_tick(k)) == bits(setpoints[k]), k
    assert any(v != 0.0 for v in setpoints[200][1]) and setpoints[519][1] == [0.0] * 7  # it moved, it holds
    # a subscriber that joins late gets the plans still in force (transient local, depth 8)
    late = []
    sub = p.create_subscription(Float64MultiArray, plan.TOPIC, lambda m: late.append(plan.unpack(m.data)[0]), PLAN_QOS)
    rig.spin_until(lambda: len(late) == 6, 5.0, "latched plans")
    assert late == [i for i, _, _ in plans]
    p.destroy_subscription(sub)
