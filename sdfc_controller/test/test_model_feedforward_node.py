"""model_feedforward_node: feedforward(k) is the in-process `model` compensator's number for the
drivers' Hall pose of tick k-1 and the setpoints of tick k, published when both are in."""
import math

import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros

from rclpy.parameter import Parameter  # noqa: E402
from sdfc_msgs.msg import DriverState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from sdfc import bus, bus_messages, description  # noqa: E402
from sdfc.errors import ConfigError  # noqa: E402

N = len(description.JOINTS)


def reference():
    """The in-process `model` compensator with the node's default gains (the committed tuned ones)."""
    from sdfc import compensators
    from sdfc.rigid_body_feedforward import RigidBodyFeedforward

    return RigidBodyFeedforward(description.load_motors(),
                                gains=description.load_sdfc_gains(compensators.gains_path_of_parameter("")))


def states(tick, q, joints=range(N)):
    return bus.pack_driver_state(tick, [bus.DriverState(j, q[j], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0) for j in joints])


def setpoints(tick, q_d, qd_d, qdd_d):
    return bus.pack_setpoints(tick, q_d, qd_d, qdd_d)


@pytest.fixture()
def graph(rig):
    from sdfc_controller.model_feedforward_node import ModelFeedforwardNode

    rig.add(ModelFeedforwardNode(context=rig.context))
    p = rig.probe
    got = []
    pub_state = p.create_publisher(DriverState, bus.TOPIC_DRIVER_STATE, 100)
    pub_sp = p.create_publisher(Float64MultiArray, bus.TOPIC_SETPOINTS, 100)
    sub = p.create_subscription(Float64MultiArray, bus.TOPIC_FEEDFORWARD, lambda m: got.append(list(m.data)), 100)
    rig.wait_matched(pub_state, pub_sp, sub)

    def send(pub, msg):
        pub.publish(msg)
        rig.spin_for(0.02)
    return (rig, got, lambda d: send(pub_state, bus_messages.msg_of_array("driver_state", d, DriverState)),
            lambda d: send(pub_sp, Float64MultiArray(data=d)))


def test_feedforward_of_tick_k_uses_driver_state_k_minus_1_and_setpoints_k(graph):
    rig, got, send_state, send_sp = graph
    ref = reference()
    motors = description.load_motors()
    qd, qdd = [0.3, -0.2, 0.1, 0.5, -0.4, 0.2, 0.6], [1.0, -2.0, 0.5, 1.5, -1.0, 2.0, 0.25]
    # tick 0: no driver state before it; the pose is the homing posture on the Hall grid
    send_sp(setpoints(0, [0.0] * N, qd, qdd))
    rig.spin_until(lambda: len(got) == 1, 5.0, "feedforward(0)")
    q0 = [round(q / motors[j].resolution_rad) * motors[j].resolution_rad
          for j, q in zip(description.JOINTS, description.load_postures()["home"])]
    assert got[0] == bus.pack_feedforward(0, range(N), ref(0, q0, [0.0] * N, qd, qdd))
    # tick 1: setpoints(1) first, then driver_state(0) in two records (two driver nodes)
    q_hall = [0.1, -0.4, 0.2, -0.9, 0.3, 0.5, -0.2]
    send_sp(setpoints(1, [0.5] * N, qd, qdd))
    assert len(got) == 1                                   # waits for driver_state(0)
    send_state(states(0, q_hall, joints=range(0, 4)))
    assert len(got) == 1                                   # incomplete: J5..J7 missing
    send_state(states(0, q_hall, joints=range(4, N)))
    rig.spin_until(lambda: len(got) == 2, 5.0, "feedforward(1)")
    want = ref(1, q_hall, [0.5] * N, qd, qdd)
    assert got[1] == bus.pack_feedforward(1, range(N), want)         # bit for bit
    assert any(abs(i) > 0.01 for i in want) and all(math.isfinite(i) for i in want)
    # tick 2: driver_state(1) first, then setpoints(2); a repeated setpoints(2) repeats the answer
    p1 = description.load_postures()["P1"]
    send_state(states(1, p1))
    send_sp(setpoints(2, p1, [0.0] * N, [0.0] * N))
    send_sp(setpoints(2, p1, [0.0] * N, [0.0] * N))
    rig.spin_until(lambda: len(got) == 4, 5.0, "feedforward(2) twice")
    hold = ref(2, p1, p1, [0.0] * N, [0.0] * N)
    assert got[2] == got[3] == bus.pack_feedforward(2, range(N), hold)
    assert abs(hold[1]) > 0.1        # at rest in P1: J2 carries its gravity current

def test_a_bad_posture_is_refused(rig):
    from sdfc_controller.model_feedforward_node import ModelFeedforwardNode

    with pytest.raises(ConfigError, match="unknown posture 'P9'"):
        ModelFeedforwardNode(context=rig.context, parameter_overrides=[Parameter("initial_posture", value="P9")])
