"""sim_node and driver_node processes on the shared-memory wiring, in real time: a killed driver's
joints go to the safe state within the documented time; a deliberately slow driver gives counted
timing faults, never sensor (Hall) faults.

The documented rule (sdfc.wiring, sim_node's ``hold_ticks`` N and ``driver_timeout_ms`` T): a
duty not stamped with the previous tick is held at most N ticks (counted ``late``), then the joint
gets duty 0, windings shorted, the power stage's safe state (``missing``); a driver whose
heartbeat is older than T gets duty 0 at once (``lost``). So a dead driver's joints are at 0 at
most N + 1 ticks after its last answer. The tests read the harness itself (``wiring.inspect``)
and assert counts, not wall-clock times.
"""
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("rclpy")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

from sdfc import wiring  # noqa: E402
from sdfc.description import JOINTS  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
HOLD_TICKS = 10


def _start(pkg, module, *params):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / pkg), str(ROOT / "src"), env.get("PYTHONPATH", "")])
    args = [sys.executable, "-m", f"{pkg}.{module}", "--ros-args"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(proc, sig=signal.SIGINT):
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return proc.returncode, out


def _wait(cond, timeout_s, what):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def _graph(name, *driver_params):
    sim = _start("sdfc_sim", "sim_node", "mode:=realtime", f"wiring_name:={name}", f"hold_ticks:={HOLD_TICKS}",
                 "driver_timeout_ms:=20.0")
    drv = _start("sdfc_driver", "driver_node", "joints:=[J1,J2,J3,J4,J5,J6,J7]", f"wiring_name:={name}",
                 *driver_params)
    return sim, drv


def _answering(name):
    info = wiring.inspect(name)
    return info if info and all(j["driver_pid"] and j["answers"] > 500 for j in info["joints"]) else None


def test_a_killed_driver_brings_its_joints_to_the_safe_state_within_hold_ticks():
    name = f"t_kill_{os.getpid()}"
    sim, drv = _graph(name)
    try:
        _wait(lambda: _answering(name), 90.0, "the driver to answer 500 ticks")
        before = wiring.inspect(name)["joints"]
        drv.kill()                                   # SIGKILL: no goodbye, the heartbeat just stops
        drv.wait(10)
        after = _wait(lambda: (lambda i: i if all(j["safe"] for j in i["joints"]) else None)(wiring.inspect(name)),
                      10.0, "every joint in the safe state")["joints"]
        time.sleep(0.2)
        after = wiring.inspect(name)["joints"]
        for b, a in zip(before, after):
            assert a["safe"] and a["applied_duty"] == 0.0, a
            assert a["late_ticks"] - b["late_ticks"] <= HOLD_TICKS + 1, (a["joint"], b, a)   # held <= N ticks
            assert a["lost_ticks"] + a["missing_ticks"] > b["lost_ticks"] + b["missing_ticks"], a
            assert a["driver_losses"] >= 1 or a["missing_ticks"] > b["missing_ticks"], a
    finally:
        _stop(drv)
        code, out = _stop(sim)
    assert code == 0, out
    # the sim said so in its log at exit, not only in /diagnostics (whose 1 s report may come after the stop)
    m = re.search(r"timing faults over the run \((\d+) ticks\): late (\d+), missing (\d+), lost (\d+); (.*)", out)
    assert m, out
    assert int(m.group(3)) + int(m.group(4)) > 0, m.group(0)
    assert all(name in m.group(5) for name in JOINTS), m.group(0)     # every joint's driver was killed


@pytest.mark.parametrize("tick_loop", ["compiled", "python"])
def test_a_slow_driver_gives_counted_timing_faults_not_hall_faults(tick_loop):
    """Both tick loops: the compiled one (the default) and the Python reference."""
    name = f"t_slow_{tick_loop}_{os.getpid()}"
    sim, drv = _graph(name, "debug_tick_delay_us:=1500.0", "realtime_priority:=0", f"tick_loop:={tick_loop}")
    try:
        _wait(lambda: (lambda i: i if i and all(j["answers"] > 300 for j in i["joints"]) else None)(
            wiring.inspect(name)), 90.0, "the slow driver to answer 300 ticks")
        time.sleep(2.0)
        info = wiring.inspect(name)["joints"]
        late = sum(j["late_ticks"] for j in info)
        assert late > 100, info                       # it answers every second tick or so: held duties
        assert all(j["bad_duties"] == 0 for j in info)
    finally:
        code_d, out_d = _stop(drv)
        code, out = _stop(sim)
    assert code == 0 and code_d == 0, (out, out_d)
    assert not re.search(r"fault [A-Z_]+ latched", out_d), out_d      # no firmware fault latched, Hall or other
    assert f"tick loop {tick_loop}" in out_d, out_d
