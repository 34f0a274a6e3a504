"""The README's `ros2 run` lines, run as written (each its own process, as in separate shells),
give a lock-step graph that runs; the bag its recorder line writes lasts as long as the sim time
it recorded (no wall-clock stamps mixed in) and the player line plays it to the end at rate 1.0
(issue 12, defects 2 and 3), and every topic the graph shows is in the README's topic table
with its type.

ros2cli is not on PyPI: ``ros2 run PKG EXE`` is ``install/PKG/lib/PKG/EXE``, what ros2 run
executes. The lines are read from the README itself, so the test follows them when they change.
"""
import os
import pathlib
import re
import shlex
import signal
import subprocess
import time

import pytest

pytest.importorskip("rclpy")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

from sdfc import bags, bringup  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _readme_lines(readme: pathlib.Path, section: str) -> list[list[str]]:
    """argv of every ``ros2 run`` line in the first bash block after heading ``section``."""
    text = readme.read_text()
    start = text.index(section)
    block = re.search(r"```bash\n(.*?)```", text[start:], re.S).group(1)
    out = []
    for line in block.splitlines():
        line = line.strip()
        if not line.startswith("ros2 run "):
            continue
        words = shlex.split(line, comments=True)
        pkg, exe = words[2], words[3]
        out.append([str(ROOT / "install" / pkg / "lib" / pkg / exe)] + words[4:])
    return out


CORE = {"/clock", "/joint_states", "/sdfc/bus/driver_state", "/sdfc/bus/dynamics", "/sdfc/trajectory/plan",
        "/tf", "/tf_static", "/sdfc/sim/ground_truth", "/sdfc/bus/driver_telemetry", "/diagnostics"}


def _graph_topics(timeout_s: float = 30.0, settle_s: float = 1.5) -> dict[str, str]:
    """Topic name -> type of the running graph, as `ros2 topic list -t` shows them: once discovery
    has found the core topics and nothing new came for ``settle_s``."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("readme_topic_probe", context=ctx)
    try:
        end = time.monotonic() + timeout_s
        seen, since = {}, time.monotonic()
        while time.monotonic() < end:
            now = {name: types[0] for name, types in node.get_topic_names_and_types()}
            if set(now) != set(seen):
                seen, since = now, time.monotonic()
            elif CORE <= set(seen) and time.monotonic() - since > settle_s:
                break
            time.sleep(0.1)
        return seen
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _readme_topic_table(readme: pathlib.Path) -> dict[str, str]:
    """Topic name -> the type column of the README's topic table."""
    rows = {}
    for first, second in re.findall(r"^\| (`/[^|]*) \| ([^|]*) \|", readme.read_text(), re.M):
        for name in re.findall(r"`(/[^`]+)`", first):
            rows[name] = second
    return rows


def _start(argv, log):
    env = bringup.child_environment(int(os.environ["ROS_DOMAIN_ID"]))
    return subprocess.Popen(argv, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def _stop(proc, timeout=15):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def test_readme_ros2_run_lines_give_a_running_graph_and_a_bag_that_plays_to_the_end(tmp_path):
    lines = _readme_lines(ROOT / "README.md", "## Nodes and topics")
    names = [pathlib.Path(a[0]).name for a in lines]
    assert names == ["sim_node", "driver_node", "kinematics_node", "trajectory_node", "joint_state_node",
                     "robot_state_node", "bag_recorder"], names
    bag = tmp_path / "my_bag"
    rec_argv = [a.replace("path:=my_bag", f"path:={bag}") for a in lines[-1]]
    assert rec_argv != lines[-1], "the recorder line no longer writes path:=my_bag"
    logs = {n: open(tmp_path / f"{n}.log", "w") for n in names}
    procs = {}
    try:
        procs["bag_recorder"] = _start(rec_argv, logs["bag_recorder"])
        for name, argv in zip(names[:-1], lines[:-1]):
            procs[name] = _start(argv, logs[name])
        deadline = time.monotonic() + 120
        log = ""
        while "holding posture" not in log:      # trajectory_node holds once /joint_states come
            time.sleep(0.5)
            dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            assert not dead, (dead, {n: (tmp_path / f"{n}.log").read_text()[-1500:] for n in dead})
            log = (tmp_path / "trajectory_node.log").read_text()
            assert time.monotonic() < deadline, log
        shown = _graph_topics()                  # what `ros2 topic list -t` shows of the running graph
        time.sleep(2.0)                          # lock-step runs on: a few seconds of sim time
        code_rec = _stop(procs.pop("bag_recorder"))
    finally:
        codes = {n: _stop(p) for n, p in procs.items()}
        for f in logs.values():
            f.close()
    assert code_rec == 0, (tmp_path / "bag_recorder.log").read_text()
    assert all(c == 0 for c in codes.values()), codes

    # the README's topic table names every topic the graph shows, with its type
    table = _readme_topic_table(ROOT / "README.md")
    own = {n: t for n, t in shown.items() if n not in ("/rosout", "/parameter_events") and "/_action/" not in n}
    assert CORE <= set(own), sorted(CORE - set(own))
    for name, msgtype in own.items():
        assert name in table, f"{name} ({msgtype}) is on the graph but not in the README's topic table"
        assert msgtype.split("/")[-1] in table[name], (name, msgtype, table[name])
    actions = {n.split("/_action/")[0] for n in shown if "/_action/" in n}
    assert actions == {"/sdfc_arm_controller/follow_joint_trajectory"} and all(a in table for a in actions), actions

    info = bags.bag_info(bag)
    ticks = list(bags.read_runlog(bag).ticks("driver_state"))    # the drivers' ticks: the sim time recorded
    sim_span = (ticks[-1] - ticks[0]) * 1e-3
    duration = (info["end_ns"] - info["start_ns"]) * 1e-9
    assert sim_span > 0.5, ticks[-5:]
    assert abs(duration - sim_span) < 1.0, (duration, sim_span, info)    # one time base: sim time
    assert info["end_ns"] < (ticks[-1] + 1000) * 10**6, info              # no wall-clock stamps mixed in

    player = re.search(r"^ros2 run sdfc_controller bag_player (.*)$",
                       (ROOT / "sdfc_controller" / "README.md").read_text(), re.M).group(1)
    play = [str(ROOT / "install/sdfc_controller/lib/sdfc_controller/bag_player")] + \
        [a.replace("path:=my_bag", f"path:={bag}") for a in shlex.split(player, comments=True)]
    assert "rate:=1.0" in play
    out = subprocess.run(play, cwd=ROOT, env=bringup.child_environment(int(os.environ["ROS_DOMAIN_ID"])),
                         capture_output=True, text=True, timeout=duration + 60)
    assert out.returncode == 0, out.stderr[-2000:]
    total = sum(t["count"] for t in info["topics"].values())
    assert re.search(rf"played {total} messages", out.stdout + out.stderr), (total, out.stderr[-2000:])
    print(f"\n[figures] README graph: bag {duration:.2f} s for {sim_span:.2f} s of sim time, {total} messages, "
          f"played to the end at rate 1.0")


def _truth_q(seconds: float, discovery_s: float = 60.0) -> list[list[float]]:
    """The joints' true angles [rad] from /sdfc/sim/ground_truth for ``seconds`` of wall time from
    the first sample (this new probe's discovery of the sim may take seconds on a loaded machine:
    up to ``discovery_s``)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from sdfc_msgs.msg import GroundTruth

    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("readme_truth_probe", context=ctx)
    got = []
    node.create_subscription(GroundTruth, "/sdfc/sim/ground_truth", lambda m: got.append(list(m.q)), 100)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        first = time.monotonic() + discovery_s
        while not got and time.monotonic() < first:
            ex.spin_once(timeout_sec=0.1)
        end = time.monotonic() + seconds
        while got and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
        return got
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_readme_ros2_run_lines_hold_the_arm_in_real_time_with_one_driver_per_joint(tmp_path):
    """The same lines as the README gives them, the sim with its ``-p mode:=realtime`` and one driver
    per joint as the driver line's comment says (``-p joint:=Jk -r __node:=driver_jk``): the arm
    holds its start posture on the wall clock and no driver latches a fault."""
    import math

    from sdfc.description import JOINTS, load_postures

    lines = _readme_lines(ROOT / "README.md", "## Nodes and topics")
    by = {pathlib.Path(a[0]).name: a for a in lines}
    readme = (ROOT / "README.md").read_text()
    assert "# -p mode:=realtime" in readme and "-p joint:=J2 -r __node:=driver_j2" in readme
    argvs = {"sim_node": by["sim_node"] + ["-p", "mode:=realtime"]}
    drv = by["driver_node"]
    i = drv.index("joints:=[J1,J2,J3,J4,J5,J6,J7]")
    for j in JOINTS:
        argvs[f"driver_{j.lower()}"] = drv[:i] + [f"joint:={j}", "-r", f"__node:=driver_{j.lower()}"] + drv[i + 1:]
    for n in ("kinematics_node", "trajectory_node", "joint_state_node"):
        argvs[n] = by[n]
    logs = {n: open(tmp_path / f"{n}.log", "w") for n in argvs}
    procs = {}
    try:
        for n in [n for n in argvs if n != "sim_node"] + ["sim_node"]:   # the sim last, as bringup --realtime
            procs[n] = _start(argvs[n], logs[n])
        deadline = time.monotonic() + 120
        while "holding posture" not in (tmp_path / "trajectory_node.log").read_text():
            time.sleep(0.5)
            dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            assert not dead, (dead, {n: (tmp_path / f"{n}.log").read_text()[-1500:] for n in dead})
            assert time.monotonic() < deadline
        time.sleep(3.0)
        q = _truth_q(3.0)
    finally:
        codes = {n: _stop(p) for n, p in procs.items()}
        for f in logs.values():
            f.close()
    assert all(c == 0 for c in codes.values()), codes
    assert len(q) > 50, len(q)                               # ~100 Hz of ground truth for 3 s
    home = load_postures()["home"]
    worst = max(abs(math.degrees(a - b)) for row in q for a, b in zip(row, home))
    assert worst < 1.0, worst                                 # the arm holds (it fell before issue 11)
    for n in argvs:
        if n.startswith("driver_"):
            text = (tmp_path / f"{n}.log").read_text()
            assert "tick loop" in text and not re.search(r"fault [A-Z_]+ latched", text), text[-1500:]
    print(f"\n[figures] README lines in real time, one driver per joint: worst true deviation from home "
          f"{worst:.3f} deg over {len(q)} ground-truth samples")
