"""driver_node on a real (loopback) ROS graph: parameters, lock-step ticks, services, diagnostics."""
import math
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rcl_interfaces.msg import Log  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sdfc_msgs.msg import Dynamics, DriverState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from sdfc import bus, bus_messages, description  # noqa: E402
from sdfc.firmware.hall import code_of_count  # noqa: E402
from sdfc.firmware.status import Status  # noqa: E402
from sdfc_driver.driver_node import DriverNode  # noqa: E402

pytestmark = pytest.mark.ros
N = len(description.JOINTS)
ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture()
def ctx():
    c = rclpy.Context()
    rclpy.init(context=c)
    yield c
    rclpy.shutdown(context=c)


class Graph:
    """A driver node plus a helper node that plays simulator, trajectory and kinematics."""

    def __init__(self, ctx, name, **overrides):
        overrides.setdefault("wiring", "dds")              # these tests play the sim on the DDS wires
        overrides.setdefault("sdfc_gains_file", "table6")   # and compare with Table 6's firmware
        params = [Parameter(k, value=v) for k, v in overrides.items()]
        self.driver = DriverNode(node_name=name, context=ctx, parameter_overrides=params)
        self.helper = rclpy.create_node("test_helper_" + name, context=ctx)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        h = self.helper
        self.pub_sensor = h.create_publisher(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, qos)
        self.pub_sp = h.create_publisher(Float64MultiArray, bus.TOPIC_SETPOINTS, qos)
        self.pub_dyn = h.create_publisher(Dynamics, bus.TOPIC_DYNAMICS, qos)
        self.duty, self.state, self.diag = [], [], []
        h.create_subscription(Float64MultiArray, bus.TOPIC_DUTY, lambda m: self.duty.append(bus.unpack_duty(m.data)), qos)
        h.create_subscription(DriverState, bus.TOPIC_DRIVER_STATE, lambda m: self.state.append(
            bus.unpack_driver_state(bus_messages.array_of_msg("driver_state", m))), qos)
        h.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, 10)
        self.logs = []  # this driver's lines on /rosout
        h.create_subscription(Log, "/rosout", lambda m: self.logs.append(m.msg) if m.name == name else None, 100)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.driver)
        self.ex.add_node(h)
        self.wait(lambda: self.pub_sensor.get_subscription_count() > 0 and self.pub_sp.get_subscription_count() > 0
                  and self.pub_dyn.get_subscription_count() > 0)

    def wait(self, cond, timeout=5.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return True
            self.ex.spin_once(timeout_sec=0.01)
        return cond()

    def spin_for(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)

    def sensor(self, k, counts=None, codes=None):
        codes = codes or [code_of_count(c) for c in (counts or [0] * N)]
        self.pub_sensor.publish(Float64MultiArray(data=bus.pack_sensor_frames(k, codes, [0.0] * N)))

    def setpoints(self, k, q=0.01, qd=0.0):
        qs = q if isinstance(q, list) else [q] * N
        self.pub_sp.publish(Float64MultiArray(data=bus.pack_setpoints(k, qs, [qd] * N, [0.0] * N)))

    def diag_values(self):
        return dict((kv.key, kv.value) for kv in self.diag[-1].status[0].values) if self.diag else {}

    def dynamics(self, k, G=40):
        self.pub_dyn.publish(bus_messages.msg_of_array("dynamics", bus.pack_dynamics(k, [10] * N, [G] * N, [0.0] * N),
                                                      Dynamics))

    def call(self, srv_type, name, request, timeout=5.0):
        cli = self.helper.create_client(srv_type, name)
        assert cli.wait_for_service(timeout_sec=timeout), f"service {name} not available"
        fut = cli.call_async(request)
        assert self.wait(fut.done, timeout), f"{name}: no answer"
        return fut.result()

    def set_params(self, node_name, **values):
        req = SetParameters.Request()
        for k, v in values.items():
            if isinstance(v, bool):
                pv = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
            elif isinstance(v, int):
                pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
            elif isinstance(v, float):
                pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)
            elif isinstance(v, list):
                pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=v)
            else:
                pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)
            req.parameters.append(ParameterMsg(name=k, value=pv))
        return self.call(SetParameters, f"/{node_name}/set_parameters", req).results

    def close(self):
        self.ex.shutdown()
        self.driver.destroy_node()
        self.helper.destroy_node()


def test_parameter_validation_rejects_bad_values_with_a_reason(ctx):
    g = Graph(ctx, "drv_params", joint="J2")
    try:
        before = g.driver.backend.firmware[1].cfg.position_gain_per_s
        r = g.set_params("drv_params", **{"J2.position_gain_per_s": -1.0})[0]
        assert not r.successful and "position_gain_per_s" in r.reason
        r = g.set_params("drv_params", **{"J2.velocity_lpf_k_t_hz_per_rad_s": 5000.0})[0]
        assert not r.successful and "velocity_lpf_k_t_hz_per_rad_s" in r.reason
        r = g.set_params("drv_params", **{"J2.velocity_lpf_min_hz": 30.0})[0]  # above the ceiling of 25 Hz
        assert not r.successful and "must be <= velocity_lpf_max_hz" in r.reason
        r = g.set_params("drv_params", **{"J2.current_sign_method": "guess"})[0]
        assert not r.successful and "voltage|model" in r.reason
        r = g.set_params("drv_params", **{"J2.gear_ratio": 100.0})[0]
        assert not r.successful and "read-only" in r.reason.lower()
        fw = g.driver.backend.firmware[1]
        assert fw.cfg.position_gain_per_s == before  # rejected values never reach the firmware
        # a good value is accepted and reaches the firmware
        r = g.set_params("drv_params", **{"J2.position_gain_per_s": 3.5, "J2.current_sign_method": "voltage"})
        assert all(x.successful for x in r)
        assert fw.cfg.position_gain_per_s == 3.5 and fw.cfg.current_sign_method == "voltage"
    finally:
        g.close()


def test_a_gains_files_posture_map_reaches_the_firmware_and_a_bad_table_is_refused(ctx, tmp_path):
    from sdfc import tuning

    gains = description.load_sdfc_gains(ROOT / "sdfc_description" / "config" / "sdfc_gains_tuned.yaml")
    table = [0.02 * n - 0.12 for n in range(13)]
    gains["J1"] = tuning.replace(gains["J1"], posture_q_min_rad=-1.4, posture_q_max_rad=1.4, posture_i_a=tuple(table))
    path = tmp_path / "gains.yaml"
    tuning.write_gains(path, gains, "test")
    g = Graph(ctx, "drv_posture", joint="J1", sdfc_gains_file=str(path))
    try:
        fw = g.driver.backend.firmware[0]
        assert fw.cfg.posture_map_enabled and fw.cfg.posture_i_a == pytest.approx(table)
        assert list(g.driver.get_parameter("J1.posture_i_a").value) == pytest.approx(table)
        r = g.set_params("drv_posture", **{"J1.posture_i_a": [0.1] * 12})[0]
        assert not r.successful and "must be a list of 13 numbers" in r.reason
        r = g.set_params("drv_posture", **{"J1.posture_i_a": [0.0] * 12 + [11.0]})[0]
        assert not r.successful and "posture_i_a[12] = 11.0 is out of range" in r.reason
        assert fw.cfg.posture_i_a == pytest.approx(table)          # rejected tables never reach the firmware
        r = g.set_params("drv_posture", **{"J1.posture_i_a": [0.0] * 13})[0]
        assert r.successful and not g.driver.backend.firmware[0].cfg.posture_map_enabled
    finally:
        g.close()


def test_lock_step_ticks_give_duty_for_the_same_ticks_and_wait_for_dynamics(ctx):
    g = Graph(ctx, "drv_ticks", joint="J2", diagnostics_period_s=0.2,
              **{"J2.current_offset_calibration_ticks": 0, "J2.friction_scale": 1.1})
    try:
        g.sensor(0)
        g.setpoints(0)
        assert g.wait(lambda: len(g.duty) == 1)
        # tick 1 needs dynamics(0): without it, nothing
        g.sensor(1)
        g.setpoints(1)
        g.spin_for(0.3)
        assert len(g.duty) == 1
        g.dynamics(0)
        assert g.wait(lambda: len(g.duty) == 2)
        for k in range(2, 8):
            g.sensor(k)
            g.setpoints(k)
        assert g.wait(lambda: len(g.duty) == 8)
        # a re-published tick is de-duplicated
        g.sensor(5)
        g.setpoints(5)
        g.spin_for(0.2)
        assert [d[0] for d in g.duty] == list(range(8))
        assert all(list(d[1]) == [1] for d in g.duty)  # J2 = joint index 1
        assert [s[0] for s in g.state] == list(range(8))
        last = g.state[-1][1][0]
        assert last.joint_index == 1 and last.i_sdfc_a == pytest.approx(g.driver.configs[1].k_g * 40)
        assert g.wait(lambda: len(g.diag) > 0, 2.0)
        st = g.diag[-1].status[0]
        values = dict((kv.key, kv.value) for kv in st.values)
        assert st.name == "sdfc_driver: J2" and values["last_tick"] == "7"
        # the scales the firmware uses (the parameter given; no adaptation: rates 0)
        assert values["friction_scale"] == "1.1000" and values["friction_adapt_ticks"] == "0"
        assert values["gravity_scale"] == "1.0000" and values["gravity_adapt_ticks"] == "0"
    finally:
        g.close()


def test_bus_mode_drives_all_seven_joints_in_one_message(ctx):
    g = Graph(ctx, "drv_bus", joints=list(description.JOINTS))
    try:
        g.sensor(0)
        g.setpoints(0, q=0.05)
        assert g.wait(lambda: len(g.duty) == 1)
        tick, duties = g.duty[0]
        assert tick == 0 and sorted(duties) == list(range(N))
        assert all(math.isfinite(d) for d in duties.values())
    finally:
        g.close()


def test_emulated_boards_answer_through_the_codec_and_reset_fault_works(ctx):
    g = Graph(ctx, "drv_emul", joints=["J1", "J2", "J7"], backend="emulated")
    try:
        for k in range(3):
            g.sensor(k)
            g.setpoints(k, q=0.02)
            if k == 0:
                assert g.wait(lambda: len(g.duty) == 1)
                g.dynamics(0)
        assert g.wait(lambda: len(g.duty) == 3)
        assert sorted(g.duty[-1][1]) == [0, 1, 6]
        assert [s.joint_index for s in g.state[-1][1]] == [0, 1, 6]
        res = g.call(Trigger, "/drv_emul/reset_fault", Trigger.Request())
        assert res.success and "J1, J2, J7" in res.message
    finally:
        g.close()


def _driver_exe():
    exe = ROOT / "install" / "sdfc_driver" / "lib" / "sdfc_driver" / "driver_node"
    if not exe.exists():
        pytest.skip("sdfc_driver is not built (colcon build --packages-select sdfc_driver)")
    return str(exe)


def test_executable_starts_and_exits_cleanly_on_sigint():
    proc = subprocess.Popen([_driver_exe(), "--ros-args", "-p", "joint:=J3"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=os.environ.copy())
    try:
        deadline = time.monotonic() + 15
        line = ""
        while time.monotonic() < deadline and "driving J3" not in line:
            line = proc.stdout.readline()
        assert "driving J3" in line
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_spi_backend_without_a_device_fails_with_a_clear_message():
    out = subprocess.run([_driver_exe(), "--ros-args", "-p", "joint:=J1", "-p", "backend:=spi",
                          "-p", "spi_device:=/dev/spidev7.7"], capture_output=True, text=True, timeout=30,
                         env=os.environ.copy())
    assert out.returncode == 1
    assert "/dev/spidev7.7: no such SPI device" in out.stderr


def test_bad_joint_is_refused_at_start():
    out = subprocess.run([sys.executable, "-m", "sdfc_driver.driver_node", "--ros-args", "-p", "joint:=J9"],
                         capture_output=True, text=True, timeout=30, env=os.environ.copy())
    assert out.returncode == 1 and "joint 'J9' is not one of J1" in out.stderr


def test_params_file_overrides_reach_the_firmware(tmp_path):
    share = ROOT / "sdfc_driver" / "config" / "driver.yaml"
    extra = tmp_path / "override.yaml"
    extra.write_text("/**:\n  ros__parameters:\n    J2:\n      position_gain_per_s: 3.0\n"
                     "      current_sign_method: voltage\n    wait_for_dynamics: false\n")
    c = rclpy.Context()
    rclpy.init(context=c, args=["--ros-args", "--params-file", str(share), "--params-file", str(extra),
                                "-p", "joint:=J2"])
    try:
        node = DriverNode(node_name="drv_file", context=c)
        fw = node.backend.firmware[1]
        assert fw.cfg.position_gain_per_s == 3.0 and fw.cfg.current_sign_method == "voltage"
        assert node.gate.wait_for_dynamics is False
        assert node.get_parameter("J2.velocity_kp_a_per_rad_s").value == fw.cfg.velocity_kp_a_per_rad_s
        node.destroy_node()
    finally:
        rclpy.shutdown(context=c)


def test_current_feedforward_of_tick_k_reaches_the_firmware_as_i_ff_a(ctx):
    g = Graph(ctx, "drv_ff", joints=["J1", "J2"], current_feedforward=True, diagnostics_period_s=0.2,
              **{"J1.current_offset_calibration_ticks": 0, "J2.current_offset_calibration_ticks": 0})
    try:
        assert g.driver.backend.firmware[1].cfg.sdfc_enabled   # the feedforward replaces even an enabled SDFC
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        pub_ff = g.helper.create_publisher(Float64MultiArray, bus.TOPIC_FEEDFORWARD, qos)
        assert g.wait(lambda: pub_ff.get_subscription_count() > 0)

        def ff(k, currents):
            pub_ff.publish(Float64MultiArray(data=bus.pack_feedforward(k, list(currents), list(currents.values()))))
        g.sensor(0)
        g.setpoints(0)
        g.spin_for(0.3)
        assert g.duty == []                       # lock-step: tick 0 waits for feedforward(0)
        ff(0, {0: 0.25, 1: -0.5, 4: 9.0})         # a bus message for the arm: each driver takes its joints
        assert g.wait(lambda: len(g.duty) == 1)
        g.dynamics(0)
        ff(1, {0: 0.25})                          # J2 missing: refused, counted, tick 1 still waits
        ff(1, {0: float("nan"), 1: 0.0})          # non-finite: refused
        g.sensor(1)
        g.setpoints(1)
        g.spin_for(0.3)
        assert len(g.duty) == 1 and g.driver.bad_messages == 2
        ff(1, {0: 0.125, 1: 0.0})
        assert g.wait(lambda: len(g.duty) == 2 and len(g.state) == 2)
        states = [{s.joint_index: s.i_sdfc_a for s in st} for _, st in g.state]
        assert states == [{0: 0.25, 1: -0.5}, {0: 0.125, 1: 0.0}]   # exactly, in place of eq. (12)
        assert g.wait(lambda: g.diag and "feedforward_missing_ticks" in
                      {kv.key for kv in g.diag[-1].status[0].values}, 2.0)
    finally:
        g.close()


def test_current_feedforward_is_refused_with_board_backends():
    out = subprocess.run([_driver_exe(), "--ros-args", "-p", "joint:=J1", "-p", "backend:=emulated",
                          "-p", "current_feedforward:=true"], capture_output=True, text=True, timeout=30,
                         env=os.environ.copy())
    assert out.returncode == 1 and "current_feedforward: true needs backend 'sim'" in out.stderr
    out = subprocess.run([_driver_exe(), "--ros-args", "-p", "joint:=J1", "-p", "feedforward_hold_ticks:=-1"],
                         capture_output=True, text=True, timeout=30, env=os.environ.copy())
    assert out.returncode == 1 and "feedforward_hold_ticks" in out.stderr and "Traceback" not in out.stderr


def test_fault_latch_is_logged_once_per_joint_and_kind(ctx):
    """A latched Hall fault gives one error line naming the joint and the fault (not only
    /diagnostics); a second latch within a second is counted but not logged again."""
    g = Graph(ctx, "drv_fault", joint="J2", diagnostics_period_s=0.2,
              **{"J2.current_offset_calibration_ticks": 0, "J2.hall_error_limit": 1})
    try:
        g.sensor(0)
        g.setpoints(0)
        assert g.wait(lambda: len(g.duty) == 1)
        g.dynamics(0)
        bad = [code_of_count(0)] * N
        bad[1] = 0  # J2's Hall code 000: invalid
        for k in (1, 2, 3):
            g.sensor(k, codes=bad)
            g.setpoints(k)
        assert g.wait(lambda: len(g.state) == 4)
        assert g.state[1][1][0].status & int(Status.FAULT)
        assert g.wait(lambda: any("fault" in m for m in g.logs), 3.0), g.logs
        assert g.call(Trigger, "/drv_fault/reset_fault", Trigger.Request()).success
        for k in (4, 5):
            g.sensor(k, codes=bad)  # latches again at once
            g.setpoints(k)
        assert g.wait(lambda: len(g.state) == 6)
        assert g.wait(lambda: g.diag_values().get("fault_latches") == "2", 2.0)
        g.spin_for(0.2)
        lines = [m for m in g.logs if "fault" in m and "latched" in m]
        assert len(lines) == 1, g.logs
        assert lines[0].startswith("J2: fault HALL latched at tick 1") and "~/reset_fault" in lines[0]
    finally:
        g.close()


def test_nan_and_future_setpoints_are_rejected_counted_and_logged(ctx):
    g = Graph(ctx, "drv_sp", joint="J2", diagnostics_period_s=0.2, **{"J2.current_offset_calibration_ticks": 0})
    try:
        g.sensor(0)
        q = [0.01] * N
        q[2] = float("nan")
        g.setpoints(0, q=q)  # NaN (for J3: the whole message is bad): rejected, tick 0 runs without
        assert g.wait(lambda: len(g.state) == 1)
        assert g.state[0][1][0].status & int(Status.SETPOINT_MISSING)
        g.setpoints(1, q=0.02, qd=float("inf"))
        g.dynamics(0)
        g.sensor(1)
        assert g.wait(lambda: len(g.state) == 2)
        g.setpoints(500)  # far ahead of the sensor frames (tick 1): rejected, not kept for later
        g.sensor(2)
        g.setpoints(2)
        assert g.wait(lambda: len(g.state) == 3)
        assert not g.state[2][1][0].status & int(Status.SETPOINT_MISSING)  # tick 2 had its own
        assert g.wait(lambda: g.diag_values().get("rejected_setpoints_future_tick") == "1", 2.0)
        assert g.diag_values()["rejected_setpoints_non_finite"] == "2"
        assert g.wait(lambda: sum("rejected setpoints" in m for m in g.logs) >= 2, 2.0)
        lines = [m for m in g.logs if "rejected setpoints" in m]
        assert len(lines) == 2, lines  # one per kind: the second NaN message is within the second
        assert "tick 0: q_d of J3 is nan" in lines[0] and "runs without them" in lines[0]
        assert "tick 500: the newest sensor frame is tick " in lines[1]
    finally:
        g.close()
