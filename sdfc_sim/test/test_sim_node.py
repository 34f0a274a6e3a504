"""sim_node on the ROS graph: lock-step and real time over the shared-memory wiring (a stand-in
driver attached to the harness in this process) and over the DDS wiring (a stand-in duty
publisher), services, parameters and fault injection."""
import math
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros

from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sdfc_msgs.msg import GroundTruth  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402

from sdfc import bus, bus_messages, wiring  # noqa: E402
from sdfc.description import JOINTS  # noqa: E402
from sdfc.plant import ArmPlant, PlantParams  # noqa: E402
from sdfc_sim.dds_publisher import TELEMETRY_QOS  # noqa: E402

PKG_DIR = pathlib.Path(__file__).resolve().parents[1]
SRC_DIR = PKG_DIR.parent / "src"


def start_sim(*ros_args):
    """``sim_node`` as its own process (the module main() that the ``sim_node`` entry point runs)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(PKG_DIR), str(SRC_DIR), env.get("PYTHONPATH", "")])
    args = [sys.executable, "-m", "sdfc_sim.sim_node", "--ros-args"]
    for a in ros_args:
        args += ["-p", a]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop_sim(proc):
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return proc.returncode, out


def duty_of(k, j):
    return 0.3 * math.sin(0.01 * k + j)


class DutyStandIn:
    """Stands in for the driver nodes: answers each new sensor_frames tick with that tick's duty,
    split like two driver boards (J1-J4, J5-J7). Records frames and /clock."""

    def __init__(self, node):
        self.frames = {}        # tick -> data (first copy)
        self.copies = 0
        self.clock_ns = []
        self.truth = {}
        self.answer = True
        self.pub = node.create_publisher(Float64MultiArray, bus.TOPIC_DUTY, 50)
        self.sub_f = node.create_subscription(Float64MultiArray, bus.TOPIC_SENSOR_FRAMES, self.on_frames, 50)
        self.sub_c = node.create_subscription(Clock, "/clock", self.on_clock, 50)
        self.sub_t = node.create_subscription(GroundTruth, bus.TOPIC_GROUND_TRUTH, self.on_truth, 50)

    def on_frames(self, msg):
        tick, _, _ = bus.unpack_sensor_frames(msg.data)
        self.copies += 1
        self.frames.setdefault(tick, list(msg.data))   # the first copy (a republished one is the same)
        if self.answer:
            # a republished copy is answered again, as the DDS driver does: the sim republishes when
            # our first answer went out before its duty subscription had matched ours (discovery)
            self.send(tick)

    def send(self, tick):
        self.pub.publish(Float64MultiArray(data=bus.pack_duty(tick, [0, 1, 2, 3], [duty_of(tick, j) for j in range(4)])))
        self.pub.publish(Float64MultiArray(data=bus.pack_duty(tick, [4, 5, 6], [duty_of(tick, j) for j in range(4, 7)])))

    def on_clock(self, msg):
        self.clock_ns.append(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)

    def on_truth(self, msg):
        self.truth.setdefault(int(msg.tick), bus_messages.array_of_msg("ground_truth", msg))

    @property
    def last_tick(self):
        return max(self.frames, default=-1)


def test_dds_lockstep_node_steps_tick_by_tick_and_matches_the_in_process_plant(rig):
    proc = start_sim("wiring:=dds", "ground_truth_every_ticks:=1", "mode:=lockstep", "seed:=3", "keyframe:=P1",
                     "republish_period_s:=0.05")
    try:
        standin = DutyStandIn(rig.probe)
        n = 200
        rig.spin_until(lambda: standin.last_tick >= n and n in standin.truth, 60.0, f"frames and truth of tick {n}")
        ticks = sorted(standin.frames)
        assert ticks[:n + 1] == list(range(n + 1))          # every tick, in order, none skipped
        clocks = sorted(set(standin.clock_ns))
        assert clocks[:n + 1] == [k * 1_000_000 for k in range(n + 1)]   # /clock: +1 ms per tick
        assert all(b - a == 1_000_000 for a, b in zip(clocks, clocks[1:]))
        assert set(range(n + 1)) <= set(standin.truth)

        # the same seed and duties in-process give bit-identical frames
        plant = ArmPlant(PlantParams.load(), seed=3, keyframe="P1")
        for k in range(n + 1):
            fr = plant.sensor_frames()
            assert standin.frames[k] == bus.pack_sensor_frames(k, [f.hall_code for f in fr],
                                                               [f.current_a for f in fr]), f"tick {k}"
            t = plant.truth()
            assert standin.truth[k] == bus.pack_ground_truth(k, t.q, t.qd, t.i_motor_a, t.tau_motor_joint_nm)
            plant.step([duty_of(k, j) for j in range(7)])

        # pause: duties arrive but the sim waits, re-sending the current tick's frames
        pause = rig.probe.create_client(SetBool, "/sim_node/pause")
        assert rig.call(pause, SetBool.Request(data=True)).success
        rig.spin_for(0.1)
        held = standin.last_tick
        copies = standin.copies
        standin.send(held)
        rig.spin_for(0.4)
        assert standin.last_tick == held and standin.copies > copies
        assert rig.call(pause, SetBool.Request(data=False)).success
        rig.spin_until(lambda: standin.last_tick >= held + 20, 20.0, "ticks after resume")

        # reset: back to tick 0 of the keyframe, identical frames again
        standin.answer = False
        reset = rig.probe.create_client(Trigger, "/sim_node/reset")
        first = standin.frames[0]
        standin.frames.clear()
        assert rig.call(reset, Trigger.Request()).success
        rig.spin_until(lambda: 0 in standin.frames, 10.0, "frames of tick 0 after reset")
        assert standin.frames[0] == first
    finally:
        code, out = stop_sim(proc)
    assert code == 0, out


def test_dds_max_ticks_stops_and_exits_cleanly(rig):
    proc = start_sim("wiring:=dds", "max_ticks:=30", "ground_truth_every_ticks:=0")
    standin = DutyStandIn(rig.probe)
    try:
        rig.spin_until(lambda: proc.poll() is not None, 60.0, "sim_node to exit at max_ticks")
    except AssertionError as exc:
        code, out = stop_sim(proc)
        raise AssertionError(f"{exc}; the stand-in saw ticks up to {standin.last_tick}; sim output:\n{out[-3000:]}") from None
    else:
        code, out = proc.returncode, proc.stdout.read()
    assert code == 0, out
    assert standin.last_tick == 30 and not standin.truth


def test_dds_realtime_mode_runs_on_the_wall_clock_and_reports_late_ticks(rig):
    proc = start_sim("wiring:=dds", "mode:=realtime", "diagnostics_period_s:=0.5")
    try:
        clocks, diags = [], []
        rig.probe.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec * 10 ** 9 + m.clock.nanosec), 50)
        rig.probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
        rig.spin_until(lambda: len(diags) >= 3, 20.0, "three /diagnostics")
        values = {kv.key: kv.value for kv in diags[-1].status[0].values}
        assert values["mode"] == "realtime"
        # nobody sends duties: every tick is late, held at zero duty, yet time advances at ~1 kHz
        assert int(values["late_ticks"]) > 300
        assert 0.05 < float(values["real_time_factor"]) < 1.5   # on the wall clock (loose: a loaded CI machine)
        assert diags[-1].status[0].level == DiagnosticStatus.WARN
        assert all(b > a for a, b in zip(clocks, clocks[1:]))
    finally:
        code, out = stop_sim(proc)
    assert code == 0, out


# --- the shared-memory wiring (the default) ---------------------------------------------------------
def _diag_values(msgs, name="sdfc_sim: sim_node"):
    for arr in reversed(msgs):
        for st in arr.status:
            if st.name == name:
                return {kv.key: kv.value for kv in st.values}, st
    return None, None


def test_shm_lockstep_matches_the_in_process_plant_bit_for_bit_and_follows_pause_and_reset(rig):
    """A stand-in driver on the harness answers every tick: the frames it reads are the in-process
    plant's, bit for bit; pause holds the tick; reset starts a new epoch at tick 0."""
    name = f"t_sim_{os.getpid()}"
    proc = start_sim(f"wiring_name:={name}", "mode:=lockstep", "seed:=3", "keyframe:=P1",
                     "telemetry_batch_ticks:=10")
    batches = []
    # transient local, as the experiments' recorder reads it: a reader the publisher matches only after the
    # first ticks still gets them from its history (a volatile one lost them under load in a fresh-clone CI)
    sub = rig.probe.create_subscription(Float64MultiArray, "/sdfc/sim/telemetry", batches.append, TELEMETRY_QOS)
    drv = wiring.HarnessDriver.attach(name, joints=range(7), timeout_s=60)
    try:
        rig.spin_until(lambda: sub.get_publisher_count() >= 1, 30.0, "the telemetry publisher")
        rig.spin_for(0.3)
        got = {}
        n = 300
        while len(got) <= n:
            f = drv.wait_frame(timeout_s=10.0)
            assert f is not None, "no frame within 10 s"
            got[f.tick] = (list(f.hall_codes), list(f.currents_a), f.epoch)
            drv.answer([duty_of(f.tick, j) for j in range(7)])
        plant = ArmPlant(PlantParams.load(), seed=3, keyframe="P1")
        for k in range(n + 1):
            fr = plant.sensor_frames()
            assert got[k][:2] == ([x.hall_code for x in fr], [x.current_a for x in fr]), f"tick {k}"
            plant.step([duty_of(k, j) for j in range(7)])
        epoch = got[0][2]
        # telemetry: every tick's frames and truth, in batches of 10
        rig.spin_until(lambda: sum(len(bus.unpack_batch(b.data)) for b in batches) >= 200, 30.0, "telemetry")
        rows = [r for b in batches for r in bus.unpack_batch(b.data)]
        assert [int(r[0]) for r in rows[:200]] == list(range(200))
        assert all(len(bus.unpack_batch(b.data)) == 10 for b in batches[:-1])

        pause = rig.probe.create_client(SetBool, "/sim_node/pause")
        assert rig.call(pause, SetBool.Request(data=True)).success
        held = None
        for _ in range(200):                      # the tick in flight finishes, then nothing moves
            f = drv.wait_frame(timeout_s=0.5)
            if f is None:
                break
            held = f.tick
            drv.answer([0.0] * 7)
        assert drv.wait_frame(timeout_s=0.5) is None
        assert rig.call(pause, SetBool.Request(data=False)).success
        f = drv.wait_frame(timeout_s=10.0)
        assert f is not None and (held is None or f.tick == held + 1)
        drv.answer([0.0] * 7)

        reset = rig.probe.create_client(Trigger, "/sim_node/reset")
        result = {}
        future = reset.call_async(Trigger.Request())
        future.add_done_callback(lambda fu: result.setdefault("r", fu.result()))
        deadline = time.monotonic() + 20
        first_after = None
        while time.monotonic() < deadline and (first_after is None or "r" not in result):
            rig.executor.spin_once(timeout_sec=0.01)
            f = drv.wait_frame(timeout_s=0.01)
            if f is not None:
                if f.epoch != epoch and first_after is None:
                    first_after = (f.tick, f.new_epoch, list(f.hall_codes), list(f.currents_a))
                drv.answer([0.0] * 7)
        assert result["r"].success and "epoch" in result["r"].message
        assert first_after is not None and first_after[0] == 0 and first_after[1], first_after
        fresh = ArmPlant(PlantParams.load(), seed=3, keyframe="P1").sensor_frames()
        assert list(first_after[2:]) == [[x.hall_code for x in fresh], [x.current_a for x in fresh]]
    finally:
        drv.close()
        code, out = stop_sim(proc)
    assert code == 0, out
    assert not wiring.inspect(name), "the harness was not removed at exit"


def _realtime_sim(rig, name, start_wait_s):
    """A real-time shm sim (default scheduler, /diagnostics at 2 Hz) and the list its /diagnostics fill."""
    proc = start_sim(f"wiring_name:={name}", "mode:=realtime", "diagnostics_period_s:=0.5", "realtime_priority:=0",
                     f"realtime_start_wait_s:={start_wait_s}")
    diags = []
    rig.probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
    return proc, diags


def test_shm_realtime_without_drivers_holds_every_joint_in_the_safe_state_and_counts_timing_faults(rig):
    name = f"t_simrt_{os.getpid()}"
    proc, diags = _realtime_sim(rig, name, start_wait_s=1.0)
    try:
        rig.spin_until(lambda: len(diags) >= 3 and int(_diag_values(diags)[0]["tick"]) > 500, 30.0,
                       "/diagnostics after 500 ticks")
        values, st = _diag_values(diags)
        assert values["mode"] == "realtime" and values["wiring"] == "shm"
        assert int(values["lost_ticks"]) > 100 and int(values["late_ticks"]) == 0      # no driver: lost
        assert all("safe=True" in values[f"{j}.timing"] for j in JOINTS)
        assert "HALL" not in str(values)
        assert float(values["tick_lateness_max_us"]) >= float(values["tick_lateness_p99_us"]) >= 0
        assert float(values["tick_work_max_us"]) >= float(values["tick_work_p99_us"]) >= float(values["tick_work_p50_us"]) > 0
        assert values["scheduler"].startswith("default scheduler")
        assert re.search(r"; CPU idle (exit latency <= 0 us held|latency unchanged \()", values["scheduler"])
        last = diags[-1]                 # stamped with the plant's tick (sim time), not the wall clock
        stamp_ms = last.header.stamp.sec * 1000 + last.header.stamp.nanosec / 1e6
        assert stamp_ms == int(_diag_values([last])[0]["tick"]), stamp_ms
        info = wiring.inspect(name)
        assert info is not None and info["mode"] == 1      # sdfc.wiring: 1 = real time
    finally:
        code, out = stop_sim(proc)
    assert code == 0, out
    assert "no driver for J1, J2, J3, J4, J5, J6, J7 after 1 s (realtime_start_wait_s)" in out, out
    assert "use_sim_time is true" not in out, out


def test_shm_publishes_clock_and_truth_from_its_publisher_process_under_remapped_names(rig):
    """wiring shm: /clock, ground truth, telemetry and /diagnostics come from the node ``<name>_publisher``
    (sdfc_sim.dds_publisher), on the names sim_node resolved with its remappings; the process
    ends with sim_node."""
    name = f"t_simpub_{os.getpid()}"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(PKG_DIR), str(SRC_DIR), env.get("PYTHONPATH", "")])
    proc = subprocess.Popen([sys.executable, "-m", "sdfc_sim.sim_node", "--ros-args", "-r", "__node:=arm_sim",
                             "-r", "/clock:=/arm/clock", "-p", f"wiring_name:={name}", "-p", "mode:=realtime",
                             "-p", "realtime_priority:=0", "-p", "realtime_start_wait_s:=0.0"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    clocks, truths = [], []
    rig.probe.create_subscription(Clock, "/arm/clock", clocks.append, 10)
    rig.probe.create_subscription(GroundTruth, bus.TOPIC_GROUND_TRUTH, truths.append, 10)
    try:
        rig.spin_until(lambda: len(clocks) >= 3 and len(truths) >= 3, 60.0, "/arm/clock and ground truth")

        def clock_publishers():   # (a publisher's node name reaches the graph cache after its endpoint:
            return [(p.node_name, p.node_namespace) for p in rig.probe.get_publishers_info_by_topic("/arm/clock")]
        rig.spin_until(lambda: all(n != "_NODE_NAME_UNKNOWN_" for n, _ in clock_publishers()), 10.0,
                       "the /arm/clock publisher's node name")    # CI saw _NODE_NAME_UNKNOWN_ once, Dec 25)
        assert clock_publishers() == [("arm_sim_publisher", "/")]
        assert rig.probe.count_publishers("/clock") == 0
        def diag_publishers():
            return [(p.node_name, p.node_namespace) for p in rig.probe.get_publishers_info_by_topic("/diagnostics")]
        rig.spin_until(lambda: ("arm_sim_publisher", "/") in diag_publishers(), 10.0, "its /diagnostics publisher")
        assert ("arm_sim", "/") not in diag_publishers()
        ticks = [c.clock.sec * 1000 + c.clock.nanosec // 1_000_000 for c in clocks]
        assert ticks == sorted(ticks) and ticks[-1] > ticks[0]
        children = subprocess.run(["pgrep", "-P", str(proc.pid), "-f", "sdfc_sim.dds_publisher"],
                                  capture_output=True, text=True).stdout.split()
        assert len(children) == 1, children
    finally:
        code, out = stop_sim(proc)
    assert code == 0, out
    assert "publisher process" not in out, out      # it did not end before sim_node
    assert not os.path.exists(f"/proc/{children[0]}"), "the publisher process outlived sim_node"


def test_sim_node_on_sim_time_says_it_does_not_need_it(rig):
    """use_sim_time true on the clock's own node: one WARN line at start-up (its stamps are its ticks)."""
    proc = start_sim("wiring:=dds", "use_sim_time:=true")
    lines = []
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not any(" at keyframe " in ln for ln in lines):
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
    finally:
        code, out = stop_sim(proc)
    out = "".join(lines) + out
    assert "use_sim_time is true on the node that publishes /clock" in out, out


def test_a_stalled_real_time_tick_loop_says_so_in_one_log_line(rig):
    """The sim process stopped for 0.3 s (SIGSTOP): its next wake-up is that late, and it writes one
    WARN line naming the tick and the lateness (not one per deadline it skipped)."""
    name = f"t_simst_{os.getpid()}"
    proc, diags = _realtime_sim(rig, name, start_wait_s=0.1)
    try:
        rig.spin_until(lambda: diags and int(_diag_values(diags)[0]["tick"]) > 300, 30.0, "300 ticks")
        proc.send_signal(signal.SIGSTOP)
        time.sleep(0.3)
        proc.send_signal(signal.SIGCONT)
        n = len(diags)
        rig.spin_until(lambda: len(diags) >= n + 2, 30.0, "/diagnostics after the stall")
        assert float(_diag_values(diags)[0]["tick_lateness_max_us"]) >= 250_000
    finally:
        code, out = stop_sim(proc)
    assert code == 0, out
    stalls = re.findall(r"tick \d+: the tick loop woke ([0-9.]+) ms after its deadline", out)
    assert len(stalls) == 1 and float(stalls[0]) >= 250.0, out


def test_shm_realtime_holds_its_first_tick_until_every_joint_has_a_driver(rig):
    name = f"t_simrw_{os.getpid()}"
    proc, diags = _realtime_sim(rig, name, start_wait_s=60.0)
    drv = None
    try:
        rig.spin_until(lambda: len(diags) >= 3, 30.0, "three /diagnostics")
        assert int(_diag_values(diags)[0]["tick"]) == 0          # no driver: no physics yet
        drv = wiring.HarnessDriver.attach(name, joints=range(7), timeout_s=10)
        end = time.monotonic() + 10
        ticks = set()
        while time.monotonic() < end and len(ticks) < 200:
            f = drv.wait_frame(timeout_s=0.5)
            if f is not None:
                ticks.add(f.tick)
                drv.answer([0.0] * 7)
        assert len(ticks) >= 200 and min(ticks) == 0             # it starts once attached, from tick 0
    finally:
        if drv is not None:
            drv.close()
        code, out = stop_sim(proc)
    assert code == 0, out
    assert "every joint's driver attached after" in out, out


# --- in-process: parameters and faults ------------------------------------------------------------
@pytest.fixture
def node(rig):
    from sdfc_sim.sim_node import SimNode

    return rig.add(SimNode(context=rig.context))


def test_parameters_are_declared_with_descriptions_and_plant_values_are_read_only(rig, node):
    d = node.describe_parameter("plant.joints.J1.gear_coulomb_nm")
    assert "N*m" in d.description and d.read_only
    assert node.get_parameter("plant.joints.J1.gear_coulomb_nm").value == PlantParams.load().joints[0].friction.gear_coulomb_nm
    res = node.set_parameters([Parameter("plant.joints.J1.gear_coulomb_nm", value=1.0)])[0]
    assert not res.successful
    assert node.describe_parameter("seed").integer_range[0].to_value == 2 ** 31 - 1


def test_fault_parameters_are_validated_then_applied(rig, node):
    bad = node.set_parameters([Parameter("fault.hall_glitch_rate_hz", value=[-1.0] * 7)])[0]
    assert not bad.successful and "fault.hall_glitch_rate_hz" in bad.reason
    short = node.set_parameters([Parameter("fault.hall_stuck_line", value=[0, 1])])[0]
    assert not short.successful and "7 values" in short.reason
    assert not node.set_parameters([Parameter("keyframe", value="P9")])[0].successful
    ok = node.set_parameters([Parameter("fault.hall_stuck_line", value=[-1, 2, -1, -1, -1, -1, -1]),
                              Parameter("fault.hall_stuck_value", value=[0, 1, 0, 0, 0, 0, 0])])
    assert all(r.successful for r in ok)
    assert node.plant.halls[1].stuck_mask == 0b100 and node.plant.halls[1].stuck_value == 0b100
    assert "hall_stuck_line:J2" in node.active_faults()
    node.set_parameters([Parameter("fault.obstacle_side", value=[1, 0, 0, 0, 0, 0, 0]),
                         Parameter("fault.obstacle_position_rad", value=[0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])])
    assert node.plant._obstacles[0].position_rad == 0.2
    node.set_parameters([Parameter("fault.obstacle_side", value=[0] * 7)])
    assert node.plant._obstacles[0] is None


def _plant_file(tmp_path, joints, name="plant.yaml"):
    path = tmp_path / name
    path.write_text("sim_node:\n  ros__parameters:\n    plant:\n      joints:\n" + "".join(
        f"        {j}:\n" + "".join(f"          {k}: {v}\n" for k, v in fields.items()) for j, fields in joints.items()))
    return path


def test_plant_file_is_merged_over_the_plant_parameters_and_shown_in_them(rig, tmp_path):
    from sdfc_sim.sim_node import SimNode

    path = _plant_file(tmp_path, {"J2": {"gear_coulomb_nm": 4.5}, "J1": {"load_friction_coeff": 0.05}})
    node = rig.add(SimNode(context=rig.context, parameter_overrides=[Parameter("plant_file", value=str(path))]))
    want = PlantParams.load(overrides=path)
    assert node.plant.params == want != PlantParams.load()
    assert node.get_parameter("plant.joints.J2.gear_coulomb_nm").value == 4.5
    assert node.get_parameter("plant.joints.J1.load_friction_coeff").value == 0.05
    assert node.get_parameter("plant.joints.J3.gear_coulomb_nm").value == PlantParams.load().joints[2].friction.gear_coulomb_nm
    assert node.describe_parameter("plant_file").read_only
    assert node.plant_file["path"] == str(path) and len(node.plant_file["sha256"]) == 64


def test_a_bad_plant_file_stops_sim_node_at_start_up_with_the_reason(tmp_path):
    path = _plant_file(tmp_path, {"J1": {"load_friction_coeff": 0.9}}, "bad.yaml")
    proc = start_sim(f"plant_file:={path}", "wiring:=dds")
    try:
        out, _ = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        code, out = stop_sim(proc)
        pytest.fail(f"sim_node did not refuse the bad plant file: {out}")
    assert proc.returncode == 1, out
    assert f"sim_node: error: {path}: plant.joints.J1.load_friction_coeff: must be <= 0.5, got 0.9 " \
           f"(range [0.0, 0.5] N*m/N*m)" in out
