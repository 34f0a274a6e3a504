"""robot_state_node: its /tf (+ /tf_static) composed like a tf listener equals Pinocchio's forward
kinematics at the joint state it was fed; /tf_static is latched; the rate limit counts stamps."""
import math
import pathlib
import random
import re

import numpy as np
import pytest

pytest.importorskip("rclpy")
pin = pytest.importorskip("pinocchio")
pytestmark = pytest.mark.ros

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402

from sdfc import description, urdf  # noqa: E402

PKG = pathlib.Path(__file__).resolve().parents[1]
TOL_M = 1e-6  # issue 12's acceptance [m]; rotations to the same [rad]
STATIC_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def variant_urdf(tmp_path) -> pathlib.Path:
    """The arm mounted on a 'world' link and with a 'tool0' flange (fixed joints, rotated), so
    /tf_static has something to carry."""
    text = description.urdf_path().read_text()
    text = text.replace('<link name="base">', '<link name="world"/>\n  <joint name="base_mount" type="fixed">'
                        '<parent link="world"/><child link="base"/><origin xyz="0.4 -0.25 0.8" rpy="0.1 -0.4 2.5"/>'
                        '</joint>\n  <link name="base">', 1)
    text = text.replace("</robot>", '<joint name="flange" type="fixed"><parent link="link7"/><child link="tool0"/>'
                        '<origin xyz="0 0.02 0.07" rpy="3.141592653589793 0 0.5"/></joint>\n'
                        '  <link name="tool0"/>\n</robot>')
    path = tmp_path / "variant.urdf"
    path.write_text(text)
    return path


def stamp(ns: int) -> Time:
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def joint_state(positions: dict, ns: int, rng) -> JointState:
    names = list(positions)
    rng.shuffle(names)  # any order
    return JointState(header=Header(stamp=stamp(ns)), name=names, position=[positions[n] for n in names])


def random_pose(chain, rng) -> dict:
    return {j.name: rng.uniform(j.lower, j.upper) for j in chain.movable_joints}


class Probe:
    """The probe's /tf and /tf_static subscriptions, and a tf-buffer-like latest transform per child."""

    def __init__(self, rig):
        self.rig, self.tf, self.static, self.diag = rig, [], [], []
        p = rig.probe
        self.pub = p.create_publisher(JointState, "/joint_states", 100)
        self.sub_tf = p.create_subscription(TFMessage, "/tf", self.tf.append, 100)
        self.sub_static = p.create_subscription(TFMessage, "/tf_static", self.static.append, STATIC_QOS)
        self.sub_diag = p.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, 10)

    def feed(self, node, msg: JointState):
        """Publish one state and spin until the node has taken it (no message is lost to a burst)."""
        before = node.received
        self.pub.publish(msg)
        self.rig.spin_until(lambda: node.received > before, 5.0, "the node to take /joint_states")


def start(rig, **params):
    from sdfc_controller.robot_state_node import RobotStateNode

    overrides = [Parameter(k, value=v) for k, v in params.items()]
    node = rig.add(RobotStateNode(context=rig.context, parameter_overrides=overrides))
    probe = Probe(rig)
    rig.wait_matched(probe.pub, probe.sub_tf)
    return node, probe


def se3(t) -> "pin.SE3":
    tr, r = t.transform.translation, t.transform.rotation
    assert abs(r.x ** 2 + r.y ** 2 + r.z ** 2 + r.w ** 2 - 1.0) < 1e-12
    return pin.XYZQUATToSE3(np.array([tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w]))


def compose(root: str, buffer: dict) -> dict:
    """World placement of every frame reachable from ``root`` through ``buffer`` (child -> TransformStamped)."""
    out = {root: pin.SE3.Identity()}
    by_parent = {t.header.frame_id: t for t in buffer.values()}
    frame = root
    while frame in by_parent:
        t = by_parent[frame]
        out[t.child_frame_id] = out[frame] * se3(t)
        frame = t.child_frame_id
    return out


def pinocchio_fk(path, chain, positions: dict) -> dict:
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    q = pin.neutral(model)
    for name, v in positions.items():
        q[model.joints[model.getJointId(name)].idx_q] = v
    pin.framesForwardKinematics(model, data, q)
    return {ln.name: data.oMf[model.getFrameId(ln.name, pin.BODY)] for ln in chain.links}


def assert_matches(got: dict, ref: dict, prefix=""):
    for link, placement in ref.items():
        g = got[prefix + link]
        assert np.abs(g.translation - placement.translation).max() < TOL_M, link
        assert np.linalg.norm(pin.log3(placement.rotation.T @ g.rotation)) < TOL_M, link


@pytest.mark.parametrize("which", ["arm", "variant"])
def test_tf_composed_equals_pinocchio_fk_full_and_partial_states(rig, tmp_path, which):
    path = description.urdf_path() if which == "arm" else variant_urdf(tmp_path)
    chain = urdf.load_chain(path)
    node, probe = start(rig, urdf_path=str(path), publish_frequency_hz=0.0, frame_prefix="arm1/")
    rig.spin_until(lambda: probe.static, 5.0, "/tf_static")
    fixed = {j.child for j in chain.joints if not j.movable}
    assert {"arm1/" + c for c in fixed} == {t.child_frame_id for t in probe.static[-1].transforms}
    buffer = {t.child_frame_id: t for t in probe.static[-1].transforms}
    rng = random.Random(12)
    state: dict = {}
    for i in range(30):
        pose = random_pose(chain, rng)
        if i % 3 == 2:  # a partial message: only some joints, the others keep their last angle
            pose = dict(rng.sample(sorted(pose.items()), 3))
        ns = 10**9 + 20_000_000 * i + 1000 * i  # not on any grid
        n_tf = len(probe.tf)
        probe.feed(node, joint_state(pose, ns, rng))
        rig.spin_until(lambda: len(probe.tf) > n_tf, 5.0, "/tf")
        msg = probe.tf[-1]
        assert sorted(t.child_frame_id for t in msg.transforms) == sorted(
            "arm1/" + j.child for j in chain.movable_joints if j.name in pose)
        for t in msg.transforms:
            assert (t.header.stamp.sec, t.header.stamp.nanosec) == (ns // 10**9, ns % 10**9)
            buffer[t.child_frame_id] = t
        state.update(pose)
        if len(state) < chain.dof:
            continue
        got = compose("arm1/" + chain.links[0].name, buffer)
        assert_matches(got, pinocchio_fk(path, chain, state), prefix="arm1/")
    assert node.published == 30 and node.rate_limited == 0


def test_tf_static_reaches_a_late_subscriber_and_follows_the_prefix(rig, tmp_path):
    from sdfc_controller.robot_state_node import RobotStateNode

    path = variant_urdf(tmp_path)
    node = rig.add(RobotStateNode(context=rig.context, parameter_overrides=[Parameter("urdf_path", value=str(path))]))
    rig.spin_for(0.5)  # published long before anyone listens
    late = []
    rig.probe.create_subscription(TFMessage, "/tf_static", late.append, STATIC_QOS)
    rig.spin_until(lambda: late, 5.0, "latched /tf_static")
    assert [(t.header.frame_id, t.child_frame_id) for t in late[0].transforms] == [("world", "base"),
                                                                                   ("link7", "tool0")]
    mount = late[0].transforms[0].transform
    assert (mount.translation.x, mount.translation.y, mount.translation.z) == (0.4, -0.25, 0.8)
    result = node.set_parameters([Parameter("frame_prefix", value="/bad")])[0]
    assert not result.successful and "starts with '/'" in result.reason
    assert node.set_parameters([Parameter("frame_prefix", value="r2/")])[0].successful
    rig.spin_until(lambda: len(late) >= 2, 5.0, "/tf_static again")
    assert [t.child_frame_id for t in late[-1].transforms] == ["r2/base", "r2/tool0"]
    later = []
    rig.probe.create_subscription(TFMessage, "/tf_static", later.append, STATIC_QOS)
    rig.spin_until(lambda: later, 5.0, "latched /tf_static")
    assert len(later[0].transforms) == 2 and later[0].transforms[0].header.frame_id == "r2/world"


def test_rate_limit_counts_in_stamp_time(rig):
    """1 ms stamps at 50 Hz: one message in 20 is published, whatever the wall-clock pacing."""
    node, probe = start(rig)  # publish_frequency_hz: 50 (the default)
    chain = urdf.load_chain(description.urdf_path())
    rng = random.Random(4)
    pose = random_pose(chain, rng)
    for tick in range(1, 201):
        probe.feed(node, joint_state(pose, tick * 1_000_000, rng))
    rig.spin_until(lambda: len(probe.tf) >= 10, 5.0, "/tf")
    rig.spin_for(0.2)
    ms = [(m.transforms[0].header.stamp.nanosec // 1_000_000) for m in probe.tf]
    assert ms == list(range(1, 201, 20)) and node.rate_limited == 190
    # partial messages (robot_state_publisher's rule): due when the oldest last-published stamp
    # of the joints named is one interval old
    for tick, joints in ((195, ["J2"]), (201, ["J2"]), (202, ["J2", "J5"]), (203, ["J2"])):
        probe.feed(node, joint_state({j: pose[j] for j in joints}, tick * 1_000_000, rng))
    rig.spin_until(lambda: len(probe.tf) >= 12, 5.0, "/tf")
    rig.spin_for(0.2)
    assert [[t.child_frame_id for t in m.transforms] for m in probe.tf[10:]] == [["link2"], ["link2", "link5"]]
    assert node.rate_limited == 192
    # time goes back (a simulator reset to tick 0): published at once
    probe.feed(node, joint_state(pose, 0, rng))
    rig.spin_until(lambda: len(probe.tf) >= 13, 5.0, "/tf after the reset")
    assert node.time_jumps_back == 1 and probe.tf[-1].transforms[0].header.stamp.nanosec == 0
    # every message: ignore_timestamp, or publish_frequency_hz 0
    for params in ({"ignore_timestamp": True}, {"ignore_timestamp": False, "publish_frequency_hz": 0.0}):
        assert all(r.successful for r in node.set_parameters([Parameter(k, value=v) for k, v in params.items()]))
        n = len(probe.tf)
        for tick in range(1, 11):
            probe.feed(node, joint_state(pose, tick * 1_000_000, rng))
        rig.spin_until(lambda: len(probe.tf) >= n + 10, 5.0, "/tf for every message")


def test_unknown_and_bad_joint_states_are_counted_not_fatal(rig):
    node, probe = start(rig, publish_frequency_hz=0.0)
    chain = urdf.load_chain(description.urdf_path())
    rng = random.Random(6)
    pose = random_pose(chain, rng)
    for i in range(5):
        probe.feed(node, joint_state({**pose, "gripper": 0.1, "wheel": 2.0}, (i + 1) * 10**7, rng))
    bad = joint_state(pose, 10**8, rng)
    bad.position = bad.position[:3]
    probe.feed(node, bad)
    nan = joint_state({**pose, "J4": float("nan")}, 2 * 10**8, rng)
    probe.feed(node, nan)
    rig.spin_until(lambda: len(probe.tf) >= 6, 5.0, "/tf")
    assert [len(m.transforms) for m in probe.tf] == [7] * 5 + [6]
    assert node.unknown == {"gripper": 5, "wheel": 5} and node.bad_messages == 1 and node.nonfinite == 1

    def ours():
        return [s for m in probe.diag for s in m.status if s.name == "sdfc_controller: robot state"]
    rig.spin_until(lambda: ours(), 3.0, "/diagnostics (1 Hz)")
    st = ours()[0]
    values = {kv.key: kv.value for kv in st.values}
    assert st.level == st.WARN and values["unknown_joint_names"] == "gripper,wheel"
    assert values["unknown_joints"] == "10" and values["bad_messages"] == "1" and values["tf_published"] == "6"


def test_declared_parameters_are_the_schema_and_the_readme_table(rig):
    from sdfc_controller import robot_state_node

    node = rig.add(robot_state_node.RobotStateNode(context=rig.context))
    declared = set(node.list_parameters([], 0).names) - {"use_sim_time", "start_type_description_service"}
    schema = {name: default for name, default, _ in robot_state_node.PARAMETERS}
    assert declared == set(schema)
    rows = dict(re.findall(r"^\| robot_state \| `(\w+)` \| ([^|]*) \|", (PKG / "README.md").read_text(), re.M))
    assert set(rows) == set(schema)
    for name, default in schema.items():
        shown = rows[name].strip()
        if isinstance(default, bool):
            assert shown == str(default).lower(), name
        elif isinstance(default, float):
            assert math.isclose(float(shown), default), name
        else:
            assert shown.startswith('""'), name
