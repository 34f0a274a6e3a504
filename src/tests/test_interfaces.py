"""The interface packages generated at set-up from interfaces/ (tools/build_interfaces.py):
control_msgs (FollowJointTrajectory and what it needs, JointTrajectoryControllerState) and
tf2_msgs (TFMessage) and the project's sdfc_msgs (the bus messages). Their types, an action round trip and a /tf-like round trip over DDS
(marked ``ros``), and the builder's cache, tried on a throw-away package in a temporary prefix."""
from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BUILDER = ROOT / "tools" / "build_interfaces.py"

# RIHS01 type hashes of a Jazzy control_msgs build (ros-controls/control_msgs, jazzy branch, built
# with CMake): the generated types must be the same on the wire as a stock ROS 2 Jazzy's.
JAZZY_HASHES = {
    "control_msgs/action/FollowJointTrajectory":
        "RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6",
    "control_msgs/action/FollowJointTrajectory_Goal":
        "RIHS01_8a9060704b269608f5a340934cc26e66869dd14bdac29e2e7fd9ec8b9882d205",
    "control_msgs/action/FollowJointTrajectory_Result":
        "RIHS01_8002e99ed2c14c6faa522f2a93c26d744c5982f254f9e98ff9c6f19789bdb220",
    "control_msgs/action/FollowJointTrajectory_Feedback":
        "RIHS01_3fd0aaecf71725121ae1ff7f01098a5e0da581e672be18a6b2c286cb43d96b49",
    "control_msgs/msg/JointTolerance":
        "RIHS01_c254f9cece0f3b733017b6990fd46d1326e25242d6b8844398c97d9a88e7d648",
    "control_msgs/msg/JointComponentTolerance":
        "RIHS01_739ea7566931944d33830fa10f1bf5e7a7fbdc3172bce7a7eaac642bd6e3ffa4",
}


def _share(pkg: str) -> Path:
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(pkg))


def _hashes(pkg: str) -> dict:
    out = {}
    for f in _share(pkg).rglob("*.json"):
        for th in json.loads(f.read_text())["type_hashes"]:
            out[th["type_name"]] = th["hash_string"]
    return out


def test_follow_joint_trajectory_types():
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointComponentTolerance, JointTolerance
    from trajectory_msgs.msg import JointTrajectory

    goal = FollowJointTrajectory.Goal()
    assert isinstance(goal.trajectory, JointTrajectory)
    assert set(goal.get_fields_and_field_types()) == {
        "trajectory", "multi_dof_trajectory", "path_tolerance", "component_path_tolerance",
        "goal_tolerance", "component_goal_tolerance", "goal_time_tolerance"}
    # JointTolerance as in its definition: a name and three tolerances, 0 = default, -1 = erased
    assert JointTolerance.get_fields_and_field_types() == {
        "name": "string", "position": "double", "velocity": "double", "acceleration": "double"}
    tol = JointTolerance(name="J1", position=0.01, velocity=-1.0)
    assert (tol.name, tol.position, tol.velocity, tol.acceleration) == ("J1", 0.01, -1.0, 0.0)
    assert (JointComponentTolerance.X_AXIS, JointComponentTolerance.ROTATION) == (1, 5)
    R = FollowJointTrajectory.Result
    assert (R.SUCCESSFUL, R.INVALID_GOAL, R.INVALID_JOINTS, R.OLD_HEADER_TIMESTAMP,
            R.PATH_TOLERANCE_VIOLATED, R.GOAL_TOLERANCE_VIOLATED) == (0, -1, -2, -3, -4, -5)
    assert set(R.get_fields_and_field_types()) == {"error_code", "error_string"}
    assert {"header", "joint_names", "desired", "actual", "error"} <= set(
        FollowJointTrajectory.Feedback.get_fields_and_field_types())


def test_controller_state_type():
    from control_msgs.msg import JointTrajectoryControllerState
    fields = JointTrajectoryControllerState.get_fields_and_field_types()
    assert {"header", "joint_names", "reference", "feedback", "error", "output",
            "speed_scaling_factor"} <= set(fields)
    assert fields["speed_scaling_factor"] == "double"


def test_type_hashes_match_jazzy():
    got = _hashes("control_msgs")
    for name, want in JAZZY_HASHES.items():
        assert got.get(name) == want, name
    assert "tf2_msgs/msg/TFMessage" in _hashes("tf2_msgs")


def test_serialization_round_trip():
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointTolerance
    from rclpy.serialization import deserialize_message, serialize_message
    from trajectory_msgs.msg import JointTrajectoryPoint

    goal = FollowJointTrajectory.Goal()
    goal.trajectory.joint_names = ["J1", "J2"]
    goal.trajectory.points = [JointTrajectoryPoint(positions=[0.1, -0.2])]
    goal.goal_tolerance = [JointTolerance(name="J1", position=1e-3)]
    goal.goal_time_tolerance.nanosec = 500_000_000
    back = deserialize_message(serialize_message(goal), FollowJointTrajectory.Goal)
    assert back == goal


@pytest.mark.ros
def test_action_server_and_client_exchange_a_goal(rig):
    from control_msgs.action import FollowJointTrajectory
    from rclpy.action import ActionClient, ActionServer
    from trajectory_msgs.msg import JointTrajectoryPoint

    name = "/sdfc_test_arm_controller/follow_joint_trajectory"
    server_node = rig.add(rig.rclpy.create_node("fjt_server", context=rig.context))
    received = []

    def execute(goal_handle):
        traj = goal_handle.request.trajectory
        received.append(traj)
        for i, point in enumerate(traj.points):
            fb = FollowJointTrajectory.Feedback()
            fb.header.frame_id = "world"
            fb.joint_names = list(traj.joint_names)
            fb.desired = point
            fb.actual = JointTrajectoryPoint(positions=[p + 0.01 for p in point.positions])
            fb.error = JointTrajectoryPoint(positions=[-0.01] * len(point.positions))
            goal_handle.publish_feedback(fb)
        goal_handle.succeed()
        return FollowJointTrajectory.Result(error_code=FollowJointTrajectory.Result.SUCCESSFUL,
                                            error_string="")

    server = ActionServer(server_node, FollowJointTrajectory, name, execute_callback=execute)
    client = ActionClient(rig.probe, FollowJointTrajectory, name)
    try:
        rig.spin_until(lambda: client.server_is_ready()
                       and server_node.count_subscribers(f"{name}/_action/feedback") >= 1
                       and server_node.count_subscribers(f"{name}/_action/status") >= 1,
                       what="the action server")
        goal = FollowJointTrajectory.Goal()
        goal.trajectory.joint_names = ["J1", "J2", "J3"]
        for k in range(3):
            p = JointTrajectoryPoint(positions=[0.1 * k, -0.1 * k, 0.05 * k])
            p.time_from_start.sec = k + 1
            goal.trajectory.points.append(p)
        feedback = []
        sent = client.send_goal_async(goal, feedback_callback=lambda m: feedback.append(m.feedback))
        rig.spin_until(sent.done, what="goal acceptance")
        handle = sent.result()
        assert handle.accepted
        result = handle.get_result_async()
        rig.spin_until(lambda: result.done() and len(feedback) == 3, what="result and 3 feedbacks")
    finally:
        client.destroy()
        server.destroy()

    from action_msgs.msg import GoalStatus
    res = result.result()
    assert res.status == GoalStatus.STATUS_SUCCEEDED
    assert res.result.error_code == FollowJointTrajectory.Result.SUCCESSFUL
    assert received[0].joint_names == ["J1", "J2", "J3"]
    assert [list(p.positions) for p in received[0].points] == [list(p.positions) for p in goal.trajectory.points]
    last = feedback[-1]
    assert last.joint_names == ["J1", "J2", "J3"]
    assert list(last.desired.positions) == pytest.approx([0.2, -0.2, 0.1])
    assert list(last.actual.positions) == pytest.approx([0.21, -0.19, 0.11])
    assert list(last.error.positions) == pytest.approx([-0.01] * 3)


@pytest.mark.ros
def test_tf_message_round_trip(rig):
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    got = []
    sub = rig.probe.create_subscription(TFMessage, "/sdfc_test_tf", got.append, 10)
    pub = rig.probe.create_publisher(TFMessage, "/sdfc_test_tf", 10)
    rig.wait_matched(pub, sub)
    msg = TFMessage()
    for i, child in enumerate(["link1", "link2"]):
        t = TransformStamped()
        t.header.frame_id = "world" if i == 0 else "link1"
        t.header.stamp.sec = 12
        t.child_frame_id = child
        t.transform.translation.z = 0.1 * (i + 1)
        t.transform.rotation.w = 1.0
        msg.transforms.append(t)
    pub.publish(msg)
    rig.spin_until(lambda: got, what="the TFMessage")
    assert got[0] == msg
    assert [t.child_frame_id for t in got[0].transforms] == ["link1", "link2"]


# ---- sdfc_msgs: the project's bus messages ------------------------------------------------------
def test_driver_state_status_constants_are_the_firmware_status_bits():
    from sdfc_msgs.msg import DriverState

    from sdfc.firmware.status import Status

    for bit in Status:
        assert getattr(DriverState, bit.name) == int(bit), bit.name
    assert set(DriverState.get_fields_and_field_types()).isdisjoint(Status.__members__)
    assert len([n for n in dir(DriverState) if n.isupper() and n != "SLOT_TYPES"]) == len(Status)


def test_bus_arrays_and_typed_messages_convert_both_ways():
    from sdfc_msgs.msg import DriverState, Dynamics, GroundTruth

    from sdfc import bus, bus_messages
    from sdfc.errors import FrameError

    states = [bus.DriverState(j, 0.1 * j, -0.2, 0.03, 0.4, 0.43, 0.41, -0.5, 1 << 9) for j in (2, 5)]
    data = bus.pack_driver_state(12345, states)
    msg = bus_messages.msg_of_array("driver_state", data, DriverState)
    assert (msg.tick, msg.header.stamp.sec, msg.header.stamp.nanosec) == (12345, 12, 345_000_000)
    assert list(msg.name) == ["J3", "J6"] and list(msg.joint_index) == [2, 5]
    assert list(msg.status) == [DriverState.HOLDING] * 2 and list(msg.q_hall) == [0.2, 0.5]
    assert bus_messages.array_of_msg("driver_state", msg) == data
    dyn = bus.pack_dynamics(40, [3, 1, 2, 1, 1, 1, 1], [0, -70, 5, -20, 0, 1, 0], [0.1] * 7)
    assert bus_messages.array_of_msg("dynamics", bus_messages.msg_of_array("dynamics", dyn, Dynamics)) == dyn
    truth = bus.pack_ground_truth(7, [0.5] * 7, [0.1] * 7, [1.5] * 7, [-2.0] * 7)
    assert bus_messages.array_of_msg("ground_truth", bus_messages.msg_of_array("ground_truth", truth,
                                                                              GroundTruth)) == truth
    with pytest.raises(FrameError, match="different lengths"):
        bus_messages.array_of_msg("driver_state", DriverState(tick=1, joint_index=[0], q_hall=[0.0]))
    with pytest.raises(FrameError, match="3 joints, expected 7"):
        bus_messages.array_of_msg("dynamics", Dynamics(tick=1, m_k=[1] * 3, g_k=[1] * 3, q=[0.0] * 3))
    with pytest.raises(FrameError, match="joint index 9 out of range"):
        bus_messages.fields_of_array("driver_state", [1.0, 9.0] + [0.0] * 8)


# ---- the builder's cache, on a throw-away package in a temporary prefix (the venv is not touched)

def _load_builder():
    spec = importlib.util.spec_from_file_location("build_interfaces", BUILDER)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _probe_package(root: Path) -> Path:
    pkg = root / "interfaces" / "sdfc_cache_probe_msgs"
    (pkg / "msg").mkdir(parents=True)
    (pkg / "package.xml").write_text(textwrap.dedent("""\
        <?xml version="1.0"?>
        <package format="3">
          <name>sdfc_cache_probe_msgs</name>
          <version>0.0.0</version>
          <description>test</description>
          <maintainer email="x@localhost">x</maintainer>
          <license>Apache-2.0</license>
          <depend>std_msgs</depend>
        </package>
        """))
    (pkg / "msg" / "Probe.msg").write_text("std_msgs/Header header\nfloat64 x\n")
    return pkg


def test_cache_key_follows_the_interface_files(tmp_path):
    b = _load_builder()
    pkg_dir = _probe_package(tmp_path)
    tools = {"cc": "gcc 1", "cflags": ["-O2"]}
    key = b.package_key(b.Package(pkg_dir), tools, {}, tmp_path)
    assert key == b.package_key(b.Package(pkg_dir), tools, {}, tmp_path)
    assert key != b.package_key(b.Package(pkg_dir), {**tools, "cc": "gcc 2"}, {}, tmp_path)
    (pkg_dir / "msg" / "Probe.msg").write_text("std_msgs/Header header\nfloat64 y\n")
    assert key != b.package_key(b.Package(pkg_dir), tools, {}, tmp_path)
    (pkg_dir / "README.md").write_text("docs are not part of the key\n")
    changed = b.package_key(b.Package(pkg_dir), tools, {}, tmp_path)
    assert changed == b.package_key(b.Package(pkg_dir), tools, {}, tmp_path)


def test_builder_skips_when_cached_and_rebuilds_on_change(tmp_path):
    _probe_package(tmp_path)
    prefix, build = tmp_path / "prefix", tmp_path / "build"

    def run():
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, str(BUILDER), "--interfaces", str(tmp_path / "interfaces"),
                            "--prefix", str(prefix), "--build-dir", str(build)],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stdout + r.stderr
        return r.stdout, time.monotonic() - t0

    out, _ = run()
    assert "sdfc_cache_probe_msgs: built" in out
    lib = prefix / "lib" / "libsdfc_cache_probe_msgs__rosidl_typesupport_fastrtps_c.so"
    mod = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / \
        "site-packages" / "sdfc_cache_probe_msgs" / "msg" / "_probe.py"
    assert lib.is_file() and mod.is_file()
    assert "float64 x" in (prefix / "share" / "sdfc_cache_probe_msgs" / "msg" / "Probe.msg").read_text()

    out, dt = run()                                   # second run: nothing to do
    assert "up to date" in out and "nothing to do" in out and "built" not in out
    assert dt < 5.0                                   # < 1 s on its own; slack for a loaded machine

    msg = tmp_path / "interfaces" / "sdfc_cache_probe_msgs" / "msg" / "Probe.msg"
    msg.write_text("std_msgs/Header header\nfloat64 x\nfloat64 y\n")
    out, _ = run()                                    # a changed interface file: rebuilt
    assert "sdfc_cache_probe_msgs: built" in out
    assert "float64 y" in (prefix / "share" / "sdfc_cache_probe_msgs" / "msg" / "Probe.msg").read_text()
    assert "'y'" in mod.read_text() or '"y"' in mod.read_text()

    shutil.rmtree(prefix / "share" / "sdfc_cache_probe_msgs" / "msg")   # an installed file gone
    out, _ = run()
    assert "sdfc_cache_probe_msgs: built" in out

    shutil.rmtree(tmp_path / "interfaces" / "sdfc_cache_probe_msgs")     # the package removed
    out, _ = run()
    assert "sdfc_cache_probe_msgs: no longer under" in out
    assert not lib.exists() and not mod.exists()


def test_builder_says_what_is_missing(tmp_path):
    pkg = _probe_package(tmp_path)
    (pkg / "package.xml").write_text((pkg / "package.xml").read_text().replace(
        "<depend>std_msgs</depend>", "<depend>no_such_msgs</depend>"))
    r = subprocess.run([sys.executable, str(BUILDER), "--interfaces", str(tmp_path / "interfaces"),
                        "--prefix", str(tmp_path / "p"), "--build-dir", str(tmp_path / "b")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 1
    assert r.stderr.strip().count("\n") == 0 and "no_such_msgs" in r.stderr
    r = subprocess.run([sys.executable, str(BUILDER), "--interfaces", str(tmp_path / "interfaces"),
                        "--prefix", str(tmp_path / "p"), "--build-dir", str(tmp_path / "b")],
                       capture_output=True, text=True, timeout=60,
                       env={**__import__("os").environ, "CC": "/nonexistent/cc"})
    assert r.returncode == 1 and "no C compiler found" in r.stderr
