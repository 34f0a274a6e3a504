"""kinematics_node: for recorded poses on the 20 ms grid its /sdfc/bus/dynamics equals the core's."""
import math
import random

import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros

from builtin_interfaces.msg import Time  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from sdfc_msgs.msg import Dynamics  # noqa: E402
from std_msgs.msg import Float64, Header  # noqa: E402

from sdfc import bus, bus_messages, description  # noqa: E402

model = pytest.importorskip("sdfc.model")
urdf = pytest.importorskip("sdfc.urdf")


def recorded_poses():
    """The named postures plus seeded random poses inside the work ranges [rad]."""
    poses = list(description.load_postures().values())
    ranges = description.load_work_ranges()
    rng = random.Random(20)
    for _ in range(12):
        poses.append([rng.uniform(*ranges[j]) for j in description.JOINTS])
    return poses


def core(chain, q):
    normalisers = description.load_normalisers()
    M, G = model.mk_gk(chain, q)
    return (model.normalise(M, [normalisers[j][0] for j in description.JOINTS]),
            model.normalise(G, [normalisers[j][1] for j in description.JOINTS]))


def joint_state(q, ns, rng):
    order = list(range(7))
    rng.shuffle(order)  # names in any order
    return JointState(header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9)),
                      name=[description.JOINTS[i] for i in order], position=[q[i] for i in order],
                      velocity=[0.0] * 7, effort=[0.0] * 7)


def test_dynamics_equal_the_core_on_the_grid_only(rig):
    from sdfc_controller.kinematics_node import KinematicsNode

    node = rig.add(KinematicsNode(context=rig.context))
    got, compute = [], []
    p = rig.probe
    pub = p.create_publisher(JointState, "/joint_states", 50)
    sub = p.create_subscription(Dynamics, bus.TOPIC_DYNAMICS,
                                lambda m: got.append(bus_messages.array_of_msg("dynamics", m)), 50)
    sub_c = p.create_subscription(Float64, "/kinematics_node/compute_time_us", lambda m: compute.append(m.data), 50)
    rig.wait_matched(pub, sub, sub_c)
    poses = recorded_poses()
    rng = random.Random(3)
    for i, q in enumerate(poses):
        k = 20 * (i + 1)
        # the grid tick's state taken before the next ones come, as on the graph (the node keeps only
        # the newest two: a burst of three before it runs would replace it, as it should in real time)
        pub.publish(joint_state(q, k * 1_000_000, rng))
        rig.spin_until(lambda: len(got) >= i + 1, 5.0, f"dynamics of tick {k}")
        pub.publish(joint_state([0.1] * 7, (k + 10) * 1_000_000, rng))  # off the 20 ms grid: ignored
        pub.publish(joint_state([0.2] * 7, k * 1_000_000 + 500_000, rng))  # not on the 1 ms grid: ignored
        rig.spin_for(0.003)
    rig.spin_until(lambda: len(got) >= len(poses), 5.0, "dynamics")
    rig.spin_for(0.1)
    assert len(got) == len(poses)
    chain = urdf.load_chain(description.urdf_path())
    for i, (data, q) in enumerate(zip(got, poses)):
        tick, M_k, G_k, q_used = bus.unpack_dynamics(data)
        assert tick == 20 * (i + 1)
        assert q_used == q
        assert (M_k, G_k) == core(chain, q)
    assert len(compute) == len(poses) and all(c > 0 and math.isfinite(c) for c in compute)
    print(f"kinematics compute time per update: mean {sum(compute) / len(compute):.1f} us, "
          f"max {max(compute):.1f} us over {len(compute)} updates")


def test_incomplete_joint_states_are_skipped(rig):
    from sdfc_controller.kinematics_node import KinematicsNode

    rig.add(KinematicsNode(context=rig.context))
    got = []
    pub = rig.probe.create_publisher(JointState, "/joint_states", 10)
    sub = rig.probe.create_subscription(Dynamics, bus.TOPIC_DYNAMICS, lambda m: got.append(m), 10)
    rig.wait_matched(pub, sub)
    rng = random.Random(1)
    msg = joint_state([0.0] * 7, 20_000_000, rng)
    msg.name, msg.position = msg.name[:6], msg.position[:6]  # a joint missing
    pub.publish(msg)
    bad = joint_state([float("nan")] + [0.0] * 6, 40_000_000, rng)
    pub.publish(bad)
    pub.publish(joint_state([0.0] * 7, 60_000_000, rng))
    rig.spin_until(lambda: got, 5.0, "dynamics")
    rig.spin_for(0.1)
    assert [m.tick for m in got] == [60]
