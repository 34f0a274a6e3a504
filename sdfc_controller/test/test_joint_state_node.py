"""joint_state_node: per-tick aggregation of driver_state, JointState content, robot_description."""
import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros

from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from sdfc_msgs.msg import DriverState  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from sdfc import bus, bus_messages, description  # noqa: E402
from sdfc.errors import ConfigError  # noqa: E402

URDF_TEXT = '<?xml version="1.0"?>\n<robot name="test_arm"><link name="base"/></robot>\n'


def state(j, tick):
    """A distinct, recognisable record of joint j at tick."""
    return bus.DriverState(j, 0.01 * j + 1e-4 * tick, -0.1 * j, 0.2, 0.3, 0.5 + 0.1 * j, 0.4, 0.05, 0)


@pytest.fixture
def setup(rig, tmp_path):
    from sdfc_controller.joint_state_node import JointStateNode, robot_description_qos

    urdf = tmp_path / "arm.urdf"
    urdf.write_text(URDF_TEXT)
    node = rig.add(JointStateNode(context=rig.context, parameter_overrides=[
        Parameter("urdf_path", value=str(urdf)), Parameter("publish_every_ticks", value=10)]))
    p = rig.probe
    got, desc = [], []
    pub_a = p.create_publisher(DriverState, bus.TOPIC_DRIVER_STATE, 50)
    sub = p.create_subscription(JointState, "/joint_states", got.append, 50)
    # a late joiner still gets the description (transient local)
    sub_d = p.create_subscription(String, "/robot_description", desc.append, robot_description_qos())
    rig.wait_matched(pub_a, sub, sub_d)
    return node, pub_a, got, desc


def send(pub, tick, joints):
    pub.publish(bus_messages.msg_of_array("driver_state", bus.pack_driver_state(tick, [state(j, tick) for j in joints]),
                                          DriverState))


def test_aggregates_two_drivers_per_tick_and_publishes_every_n(rig, setup):
    node, pub, got, desc = setup
    rig.spin_until(lambda: desc, 5.0, "/robot_description")
    assert desc[0].data == URDF_TEXT
    motors = description.load_motors()
    for k in range(0, 31):
        if k == 20:
            send(pub, k, [0, 1, 2, 3])          # joints 4-6 skip tick 20 (their driver restarted):
        elif k % 2:
            send(pub, k, [4, 5, 6]), send(pub, k, [0, 1, 2, 3])
        else:
            send(pub, k, [0, 1, 2, 3]), send(pub, k, [4, 5, 6])
        rig.spin_for(0.005)  # keep within the subscription's queue depth
    rig.spin_until(lambda: len(got) >= 3 and got[-1].header.stamp.nanosec == 30_000_000, 5.0, "/joint_states")
    ticks = [m.header.stamp.sec * 1000 + m.header.stamp.nanosec // 1_000_000 for m in got]
    # tick 20 is completed with their next records (tick 21) instead of stalling the graph
    assert ticks == [0, 10, 20, 30]
    assert list(got[2].position[4:]) == [state(j, 21).q_hall_rad for j in (4, 5, 6)]
    assert list(got[2].position[:4]) == [state(j, 20).q_hall_rad for j in (0, 1, 2, 3)]
    assert node.filled_from_later == 3
    m = got[1]
    assert list(m.name) == list(description.JOINTS)
    for j, name in enumerate(description.JOINTS):
        s = state(j, 10)
        assert m.position[j] == s.q_hall_rad and m.velocity[j] == s.qd_filtered_rad_s
        assert m.effort[j] == pytest.approx(motors[name].k_t * motors[name].gear_ratio * s.i_total_a, rel=1e-15)
    assert node.dropped_ticks == 0


def test_publish_every_must_divide_the_kinematics_period(rig, setup):
    node, pub, got, _ = setup
    res = node.set_parameters([Parameter("publish_every_ticks", value=3)])[0]
    assert not res.successful and "3 does not divide the kinematics period of 20 ticks" in res.reason
    assert node.set_parameters([Parameter("publish_every_ticks", value=5)])[0].successful
    for k in range(0, 11):
        send(pub, k, range(7))
        rig.spin_for(0.005)
    rig.spin_until(lambda: len(got) >= 3, 5.0, "/joint_states")
    assert [m.header.stamp.nanosec // 1_000_000 for m in got] == [0, 5, 10]


def test_bad_period_refuses_to_start(rig, tmp_path):
    from sdfc_controller.joint_state_node import JointStateNode

    with pytest.raises(ConfigError, match="7 does not divide"):
        JointStateNode(context=rig.context, parameter_overrides=[Parameter("publish_every_ticks", value=7),
                                                                 Parameter("publish_robot_description", value=False)])


def test_publishes_diagnostics_every_second(rig, setup):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    node, pub, got, _ = setup
    diags = []
    sub = rig.probe.create_subscription(DiagnosticArray, "/diagnostics", lambda m: diags.extend(
        s for s in m.status if s.name == "sdfc_controller: joint states"), 10)
    rig.wait_matched(sub)
    for k in range(0, 21):
        send(pub, k, range(7))
        rig.spin_for(0.005)
    pub.publish(DriverState(tick=21, joint_index=[1]))  # malformed (no q_hall etc.): counted
    rig.spin_until(lambda: diags and dict((kv.key, kv.value) for kv in diags[-1].values)["bad_frames"] == "1",
                   3.0, "/diagnostics of joint_state_node")
    values = dict((kv.key, kv.value) for kv in diags[-1].values)
    assert values["last_tick"] == "20" and values["published"] == "3" and values["dropped_ticks"] == "0"
    assert diags[-1].level == DiagnosticStatus.WARN and "1 bad driver_state frames" in diags[-1].message
    n = len(diags)
    rig.spin_until(lambda: len(diags) > n, 2.0, "the next /diagnostics a second later")
