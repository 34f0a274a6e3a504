"""`sdfc bringup`: the graph's command lines, the supervisor's stop order and death reports
(ROS-free, fake children), and the real graph as processes (mark ros, slow): lock-step time
and /joint_states advance; a killed child is reported and stops the rest (exit code != 0); one
SIGINT stops every process with exit code 0.
"""
import json
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from sdfc import bringup
from sdfc.description import JOINTS

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _args(spec):
    """``-p name:=value`` pairs of a spec as a dict."""
    a = spec.argv
    return dict(a[i + 1].split(":=", 1) for i in range(len(a) - 1) if a[i] == "-p")


# --- command lines (no processes) -----------------------------------------------------------------
def test_bus_layout_lockstep_command_lines():
    specs = bringup.graph_specs(bringup.GraphOptions(seed=7, gains_path="/tmp/gains.yaml"))
    names = [s.name for s in specs]
    assert sorted(names) == sorted(["joint_state_node", "robot_state_node", "kinematics_node", "trajectory_node", "driver_bus",
                                    "sim_node"])
    assert names[-1] == "trajectory_node" and specs[-1].stage == 1      # lock-step: setpoints(0) last
    assert all(s.stage == 0 for s in specs[:-1])
    pkg_of = {"sim_node": "sdfc_sim", "driver_bus": "sdfc_driver"}
    for s in specs:
        pkg = pkg_of.get(s.name, "sdfc_controller")
        assert pathlib.Path(s.argv[0]).name == ("driver_node" if s.name == "driver_bus" else s.name)
        assert s.argv[1:3] == ["--ros-args", "--params-file"]
        assert pathlib.Path(s.argv[3]).parts[-3:-1] == (pkg, "config") and pathlib.Path(s.argv[3]).is_file()
        # every node runs on the sim's /clock but the sim (the clock) and the drivers (time by the tick)
        assert _args(s).get("use_sim_time") == (None if s.name in ("sim_node", "driver_bus") else "true")
    by = {s.name: s for s in specs}
    assert _args(by["sim_node"])["mode"] == "lockstep" and _args(by["sim_node"])["seed"] == "7"
    assert by["sim_node"].rank < by["driver_bus"].rank
    d = _args(by["driver_bus"])
    assert d["joints"] == "[" + ",".join(JOINTS) + "]" and d["sdfc_gains_file"] == "/tmp/gains.yaml"
    assert "wait_for_dynamics" not in d and not any(k.endswith("sdfc_enabled") for k in d)


def test_per_joint_realtime_no_sdfc_command_lines():
    specs = bringup.graph_specs(bringup.GraphOptions(realtime=True, driver_layout="per-joint",
                                                     sdfc_enabled=False, record_dir="/tmp/x.bag"))
    by = {s.name: s for s in specs}
    assert [n for n in by if n.startswith("driver_")] == [f"driver_{j}" for j in JOINTS]
    for j in JOINTS:
        d = _args(by[f"driver_{j}"])
        assert d["joint"] == j and d[f"{j}.sdfc_enabled"] == "false" and d["wiring"] == "shm"
        assert "wait_for_dynamics" not in d      # wiring shm: the driver reads the sim's mode from each frame
        assert not any(k.endswith("sdfc_enabled") and not k.startswith(j) for k in d)
    assert _args(by["sim_node"])["mode"] == "realtime"
    # real time on shm: one stage; the sim holds its first tick for the drivers (realtime_start_wait_s)
    assert all(s.stage == 0 for s in specs)
    dds = bringup.graph_specs(bringup.GraphOptions(realtime=True, driver_layout="bus", wiring="dds"))
    assert dds[-1].name == "sim_node" and dds[-1].stage == 1 and all(s.stage == 0 for s in dds[:-1])
    assert by["bag_recorder"].rank > by["driver_J1"].rank > by["sim_node"].rank
    assert _args(by["bag_recorder"])["path"] == "/tmp/x.bag"


def test_model_compensator_adds_the_feedforward_node_and_switches_the_drivers_to_it():
    import argparse

    for realtime in (False, True):
        specs = bringup.graph_specs(bringup.GraphOptions(realtime=realtime, driver_layout="per-joint",
                                                         sdfc_enabled=False, model_feedforward=True))
        by = {s.name: s for s in specs}
        ff = by["model_feedforward_node"]
        assert pathlib.Path(ff.argv[0]).name == "model_feedforward_node" and ff.stage == 0
        assert pathlib.Path(ff.argv[3]).parts[-3:-1] == ("sdfc_controller", "config")
        assert _args(ff)["initial_posture"] == "home" and _args(ff).get("lockstep") == ("false" if realtime else None)
        for j in JOINTS:
            d = _args(by[f"driver_{j}"])
            assert d["current_feedforward"] == "true" and d[f"{j}.sdfc_enabled"] == "false"
            assert d.get("wait_for_feedforward") == ("false" if realtime else None)
    plain = bringup.graph_specs(bringup.GraphOptions())
    assert "model_feedforward_node" not in {s.name for s in plain}
    assert "current_feedforward" not in _args(next(s for s in plain if s.name == "driver_bus"))
    p = argparse.ArgumentParser()
    bringup.add_arguments(p)
    opts = bringup.options_from_args(p.parse_args(["--compensator", "model"]))
    assert opts.model_feedforward and not opts.sdfc_enabled
    opts = bringup.options_from_args(p.parse_args(["--no-sdfc"]))
    assert not opts.model_feedforward and not opts.sdfc_enabled
    with pytest.raises(bringup.BringupError, match="--no-sdfc contradicts --compensator model"):
        bringup.options_from_args(p.parse_args(["--no-sdfc", "--compensator", "model"]))
    assert "model_feedforward_node" in p.format_help()


def test_plant_file_goes_to_the_sim_only_as_an_absolute_path_and_a_bad_one_is_refused(tmp_path, monkeypatch,
                                                                                          capsys):
    import argparse

    good = tmp_path / "plant.yaml"
    good.write_text("sim_node:\n  ros__parameters:\n    plant:\n      joints:\n        J1:\n"
                    "          load_friction_coeff: 0.05\n")
    monkeypatch.chdir(tmp_path)
    specs = bringup.graph_specs(bringup.GraphOptions(plant_file="plant.yaml"))
    by = {s.name: s for s in specs}
    assert _args(by["sim_node"])["plant_file"] == str(good.resolve())
    assert not any("plant_file" in _args(s) for s in specs if s.name != "sim_node")   # the controller never sees it
    assert "plant_file" not in _args(next(s for s in bringup.graph_specs(bringup.GraphOptions()) if s.name == "sim_node"))
    p = argparse.ArgumentParser()
    bringup.add_arguments(p)
    assert bringup.options_from_args(p.parse_args(["--plant", str(good)])).plant_file == str(good)
    bad = tmp_path / "bad.yaml"
    bad.write_text("sim_node:\n  ros__parameters:\n    plant:\n      joints:\n        J1:\n"
                   "          load_friction_coef: 0.05\n")
    assert bringup.main(["--plant", str(bad), "--log-dir", str(tmp_path / "logs")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: plant.joints.J1.load_friction_coef: unknown field" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "logs").exists()


def test_compose_puts_the_drivers_and_the_controller_nodes_in_one_container_each():
    from sdfc_controller import node_container

    for realtime in (True, False):
        specs = bringup.graph_specs(bringup.GraphOptions(realtime=realtime, driver_layout="per-joint", compose=True))
        by = {s.name: s for s in specs}
        # lock-step: trajectory_node stays alone and last (its setpoints(0) find every subscriber)
        assert set(by) == {"sim_node", "drivers", "controllers"} | (set() if realtime else {"trajectory_node"})
        glob, nodes = node_container.split_argv(by["drivers"].argv[1:])
        assert [k for k, _ in nodes] == ["driver"] * len(JOINTS)
        for (kind, args), j in zip(nodes, JOINTS):
            assert args[:2] == ["-r", f"__node:=sdfc_driver_{j.lower()}"] and f"joint:={j}" in args
        assert "--params-file" in glob and "use_sim_time:=true" not in glob     # drivers keep time by the tick
        _, ctl = node_container.split_argv(by["controllers"].argv[1:])
        assert [k for k, _ in ctl] == ["joint_state", "robot_state", "kinematics"] + (["trajectory"] if realtime else [])
        assert specs[-1].stage == (0 if realtime else 1)


def test_node_container_refuses_a_malformed_command_line(capsys):
    from sdfc_controller import node_container

    assert node_container.main(["node_container", "--ros-args", "-p", "a:=1"]) == 2
    assert "no --node KIND given" in capsys.readouterr().err
    assert node_container.main(["node_container", "--node", "simulator"]) == 2
    assert "--node simulator: not a node kind" in capsys.readouterr().err
    assert node_container.main(["node_container", "--node", "-p", "x:=1"]) == 2
    assert "--node needs a kind" in capsys.readouterr().err


def test_unknown_layout_is_refused():
    with pytest.raises(bringup.BringupError, match="driver layout"):
        bringup.graph_specs(bringup.GraphOptions(driver_layout="star"))


# --- the supervisor with fake children ---------------------------------------------------------------
FAKE = textwrap.dedent("""
    import signal, sys, time
    name, stamp_file, mode = sys.argv[1], sys.argv[2], sys.argv[3]
    def on_int(signum, frame):
        if mode == "stubborn":
            return
        with open(stamp_file, "a") as f:
            f.write(f"{name} {time.monotonic()}\\n")
        sys.exit(0)
    signal.signal(signal.SIGINT, on_int)
    print(f"{name} up", flush=True)
    if mode == "die":
        time.sleep(0.5)
        print("[ERROR] lost the bus", flush=True)
        sys.exit(3)
    while True:
        time.sleep(0.05)
""")


def _fake_specs(tmp_path, modes):
    script = tmp_path / "fake.py"
    script.write_text(FAKE)
    stamps = tmp_path / "stamps.txt"
    ranks = {"sim_node": bringup.RANK_SIM, "bag_recorder": bringup.RANK_RECORDER}
    return [bringup.ProcessSpec(n, [sys.executable, str(script), n, str(stamps), m], ranks.get(n, bringup.RANK_NODES))
            for n, m in modes.items()], stamps


def test_stop_signals_the_sim_first_and_the_recorder_last(tmp_path):
    specs, stamps = _fake_specs(tmp_path, {"driver_bus": "ok", "sim_node": "ok", "bag_recorder": "ok",
                                           "trajectory_node": "ok"})
    sup = bringup.Supervisor(specs, tmp_path / "logs", echo=lambda n, line: None)
    sup.start()
    deadline = time.monotonic() + 20
    while not all(c.ready.is_set() for c in sup.children):
        assert time.monotonic() < deadline
        time.sleep(0.02)
    codes = sup.stop()
    assert codes == {n: 0 for n in ("driver_bus", "sim_node", "bag_recorder", "trajectory_node")}
    order = [line.split()[0] for line in stamps.read_text().splitlines()]
    assert order[0] == "sim_node" and order[-1] == "bag_recorder"
    assert sorted(order[1:3]) == ["driver_bus", "trajectory_node"]
    assert "driver_bus up" in (tmp_path / "logs" / "driver_bus.log").read_text()
    info = json.loads((tmp_path / "logs" / "graph.json").read_text())
    assert {i["name"]: i["exit_code"] for i in info} == codes


def test_a_child_ignoring_sigint_gets_sigterm(tmp_path):
    specs, _ = _fake_specs(tmp_path, {"sim_node": "stubborn", "driver_bus": "ok"})
    sup = bringup.Supervisor(specs, tmp_path / "logs", echo=lambda n, line: None, sigint_timeout_s=0.5)
    sup.start()
    time.sleep(0.5)
    codes = sup.stop()
    assert codes["sim_node"] == -signal.SIGTERM and codes["driver_bus"] == 0


def test_a_dying_child_is_reported_and_stops_the_rest_with_exit_code_1(tmp_path):
    specs, stamps = _fake_specs(tmp_path, {"sim_node": "ok", "driver_bus": "die", "kinematics_node": "ok"})
    lines = []
    sup = bringup.Supervisor(specs, tmp_path / "logs", echo=lambda n, line: lines.append((n, line)))
    t0 = time.monotonic()
    assert sup.run() == 1
    assert time.monotonic() - t0 < 15
    report = "\n".join(line for n, line in lines if n == "bringup")
    assert "driver_bus ended (exit code 3)" in report and "[ERROR] lost the bus" in report
    assert ("driver_bus", "[ERROR] lost the bus") in lines          # the important line was echoed
    assert [line.split()[0] for line in stamps.read_text().splitlines()] == ["sim_node", "kinematics_node"]
    assert sup.alive() == []


# --- the real graph -------------------------------------------------------------------------------------
_STARTED: list = []


@pytest.fixture(autouse=True)
def _no_graph_outlives_its_test():
    """A failed test must not leave its graph running (it would talk on the next test's domain)."""
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()


def _bringup(tmp_path, *extra):
    log_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "sdfc.bringup", "--log-dir", str(log_dir), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    _STARTED.append(proc)
    return proc, log_dir


def _wait_for_line(proc, log, text, what, timeout_s=90.0):
    """Until ``text`` is in the child log ``log`` (bringup still running; at most ``timeout_s``)."""
    deadline = time.monotonic() + timeout_s
    while not (log.exists() and text in log.read_text()):
        assert proc.poll() is None, proc.communicate()[0]
        assert time.monotonic() < deadline, what
        time.sleep(0.2)


def _pids(log_dir):
    return {i["name"]: i["pid"] for i in json.loads((log_dir / "graph.json").read_text())}


def _gone(pid, wait_s=5.0):
    """The process has ended (a zombie counts: killed, only waiting for a parent to reap it)."""
    from sdfc.process_guard import pid_alive

    end = time.monotonic() + wait_s
    while pid_alive(pid):
        if time.monotonic() > end:
            return False
        time.sleep(0.05)
    return True


@pytest.mark.ros
@pytest.mark.slow
def test_lockstep_graph_runs_and_a_killed_child_stops_it(tmp_path):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    proc, log_dir = _bringup(tmp_path)
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bringup_probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    clock, stamps = [], []
    node.create_subscription(Clock, "/clock", lambda m: clock.append(m.clock.sec + m.clock.nanosec * 1e-9), 100)
    node.create_subscription(JointState, "/joint_states",
                             lambda m: stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9), 100)
    try:
        deadline = time.monotonic() + 60
        traj_log = log_dir / "trajectory_node.log"   # started last: up when it holds its posture
        while not (clock and clock[-1] >= 1.0 and len(stamps) >= 5 and traj_log.exists()
                   and "holding posture" in traj_log.read_text()):
            assert proc.poll() is None, proc.communicate()[0]
            assert time.monotonic() < deadline, f"no progress: clock {clock[-1:]}, {len(stamps)} joint states"
            ex.spin_once(timeout_sec=0.05)
        # sim time never goes back in /joint_states (a state repeated while the lock-step graph waits
        # for the dynamics chain has the same stamp) and advances
        assert all(b >= a for a, b in zip(stamps, stamps[1:])), stamps
        assert stamps[-1] - stamps[0] >= 0.04
        print(f"lock-step graph reached {clock[-1]:.2f} s of sim time")
    finally:
        ex.remove_node(node)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    pids = _pids(log_dir)
    assert set(pids) == {"sim_node", "driver_bus", "kinematics_node", "trajectory_node", "joint_state_node",
                         "robot_state_node"}
    os.kill(pids["kinematics_node"], signal.SIGKILL)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode != 0, out
    assert "kinematics_node ended (killed by signal 9)" in out
    assert out.index("a process died") < out.index("stopping: sim first")
    assert all(_gone(p) for p in pids.values())
    codes = {i["name"]: i["exit_code"] for i in json.loads((log_dir / "graph.json").read_text())}
    assert codes.pop("kinematics_node") == -9 and codes == {n: 0 for n in codes}, codes


@pytest.mark.ros
@pytest.mark.slow
def test_one_sigint_stops_every_process_with_exit_code_0(tmp_path):
    proc, log_dir = _bringup(tmp_path, "--driver-layout", "per-joint")
    # every node up: the trajectory node (started last) has logged its first line
    _wait_for_line(proc, log_dir / "trajectory_node.log", "holding posture", "the graph did not come up")
    time.sleep(1.0)
    pids = _pids(log_dir)
    assert len(pids) == 5 + len(JOINTS)   # sim, 4 controller nodes incl. robot_state_node, 7 drivers
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    assert f"all {len(pids)} processes stopped (exit code 0)" in out
    assert all(_gone(p) for p in pids.values())
    for name in pids:
        assert "Traceback" not in (log_dir / f"{name}.log").read_text(), name


@pytest.mark.ros
@pytest.mark.slow
def test_a_composed_realtime_graph_ticks_and_stops_on_one_sigint_with_exit_code_0(tmp_path):
    """--compose: seven driver nodes in one process, the controller nodes in another; every node
    still its own (its log line, its name), the arm ticking in real time."""
    proc, log_dir = _bringup(tmp_path, "--realtime", "--driver-layout", "per-joint", "--compose")
    _wait_for_line(proc, log_dir / "sim_node.log", "every joint's driver attached",
                   "the composed graph did not start ticking")
    time.sleep(2.0)
    pids = _pids(log_dir)
    assert set(pids) == {"sim_node", "drivers", "controllers"}
    drivers = (log_dir / "drivers.log").read_text()
    for j in JOINTS:
        assert f"[sdfc_driver_{j.lower()}]: driving {j}" in drivers
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    assert "all 3 processes stopped (exit code 0)" in out
    for name in pids:
        text = (log_dir / f"{name}.log").read_text()
        assert "Traceback" not in text and "fault HALL" not in text, name


@pytest.mark.ros
@pytest.mark.slow
def test_a_forked_realtime_graph_ticks_reports_a_killed_driver_and_stops_the_rest(tmp_path):
    """The fork server (default): the twelve processes of the per-joint real-time graph are forked from one
    pre-imported process (each its own pid, log and exit code, as without it); the arm ticks
    without a Hall fault; a driver killed with SIGKILL is reported by name and signal and the
    rest are stopped, each with exit code 0."""
    proc, log_dir = _bringup(tmp_path, "--realtime", "--driver-layout", "per-joint")
    _wait_for_line(proc, log_dir / "sim_node.log", "every joint's driver attached",
                   "the forked graph did not start ticking")
    time.sleep(2.0)
    pids = _pids(log_dir)
    assert len(pids) == 5 + len(JOINTS) and len(set(pids.values())) == len(pids)
    server = (log_dir / "fork_server.log").read_text()
    server_pid = int(server.split("fork server: pid ", 1)[1].split(",", 1)[0])
    for name, pid in pids.items():   # each a child of the fork server, in a session of its own
        with open(f"/proc/{pid}/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        assert int(fields[1]) == server_pid and int(fields[3]) == pid, name
    # the sim's publisher process was forked by the sim at its start (dds_publisher.prefork), not a new interpreter
    children = [int(t) for t in open(f"/proc/{pids['sim_node']}/task/{pids['sim_node']}/children").read().split()]
    titles = [open(f"/proc/{c}/cmdline").read() for c in children]
    assert len(children) == 1 and "-m sdfc_sim.dds_publisher --clock /clock" in titles[0], titles
    with open(f"/proc/{children[0]}/stat") as fh:     # forked: the sim's start-up interpreter, no exec
        assert fh.read().rsplit(")", 1)[1].split()[1] == str(pids["sim_node"])
    argv = {i["name"]: i["argv"] for i in json.loads((log_dir / "graph.json").read_text())}
    with open(f"/proc/{pids['driver_J3']}/cmdline") as fh:   # what ps and pgrep -f show: its own command line
        assert fh.read().rstrip("\0") == " ".join(argv["driver_J3"])
    os.kill(pids["driver_J3"], signal.SIGKILL)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out
    assert "driver_J3 ended (killed by signal 9)" in out
    assert all(_gone(p) for p in pids.values()) and _gone(server_pid)
    codes = {i["name"]: i["exit_code"] for i in json.loads((log_dir / "graph.json").read_text())}
    assert codes.pop("driver_J3") == -9 and codes == {n: 0 for n in codes}, codes
    for name in pids:
        text = (log_dir / f"{name}.log").read_text()
        assert "Traceback" not in text and "fault HALL" not in text, name
