"""sdfc.process_guard: a teardown that hangs ends the process with its code after the grace time;
one that finishes leaves the process alone."""
import subprocess
import sys
import time

from sdfc.process_guard import pid_alive

CODE = """
import sys, time
from sdfc.process_guard import bounded_teardown
with bounded_teardown(int(sys.argv[1]), grace_s=0.5):
    time.sleep(float(sys.argv[2]))
print("after the block")
sys.exit(9)
"""


def test_a_hung_teardown_exits_with_the_code_and_says_so():
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-c", CODE, "3", "60"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 3 and "did not finish within" in out.stderr
    assert "after the block" not in out.stdout and time.monotonic() - t0 < 30


def test_a_teardown_that_finishes_is_left_alone():
    out = subprocess.run([sys.executable, "-c", CODE, "3", "0.01"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 9 and "after the block" in out.stdout and not out.stderr


def test_shutting_down_waits_briefly_for_the_context_to_go_down():
    import threading
    import time

    from sdfc.process_guard import shutting_down

    state = {"ok": True}
    threading.Timer(0.05, lambda: state.update(ok=False)).start()   # the signal handler, a moment later
    t0 = time.monotonic()
    assert shutting_down(lambda: state["ok"], wait_s=2.0)
    assert time.monotonic() - t0 < 1.5
    assert not shutting_down(lambda: True, wait_s=0.05)               # no shutdown coming: a real error


# --- deadlines that need no GIL: exit_timer, exit_after_shutdown -----------------------------------
HOLD_GIL = """
import ctypes
ctypes.PyDLL(None).sleep(60)   # a C call that keeps the GIL for a minute: no Python thread can run
"""


def test_exit_timer_exits_with_the_code_while_a_call_holds_the_gil():
    code = "import sys\nfrom sdfc.process_guard import exit_timer\nexit_timer(7, 0.3)\n" + HOLD_GIL
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 7 and time.monotonic() - t0 < 20


def test_a_cancelled_exit_timer_leaves_the_process_alone():
    code = ("import sys, time\nfrom sdfc.process_guard import exit_timer\ncancel = exit_timer(7, 0.2)\n"
            "cancel()\ncancel()\ntime.sleep(0.6)\nprint('alive')\nsys.exit(5)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 5 and "alive" in out.stdout


def test_a_teardown_hung_with_the_gil_held_still_exits_with_its_code():
    code = ("import sys\nfrom sdfc.process_guard import bounded_teardown\n"
            "with bounded_teardown(4, grace_s=0.3):\n" + "".join("    " + line + "\n" for line in HOLD_GIL.strip().splitlines()))
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 4 and time.monotonic() - t0 < 20
    assert "most recent call first" in out.stderr     # the stacks, written from C, say where it hung


SHUTDOWN = """
import sys, threading, time
from sdfc.process_guard import exit_after_shutdown
state = {"ok": True}
code = int(sys.argv[1])
exit_after_shutdown(lambda: state["ok"], lambda: code, deadline_s=1.0)
threading.Timer(0.2, lambda: state.update(ok=False)).start()   # the signal shuts the context down
time.sleep(0.3)
code = int(sys.argv[2])          # the code the node means to give by the time it hangs
time.sleep(0.2)
""" + HOLD_GIL


def test_exit_after_shutdown_ends_a_hung_process_with_its_current_code_and_its_stacks():
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-c", SHUTDOWN, "0", "3"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 3 and time.monotonic() - t0 < 20
    assert "most recent call first" in out.stderr and "HOLD_GIL" not in out.stderr


def test_exit_after_shutdown_leaves_a_running_node_alone_and_dumps_stacks_on_sigusr1():
    code = ("import os, signal, sys, time\nfrom sdfc.process_guard import exit_after_shutdown\n"
            "exit_after_shutdown(lambda: True, deadline_s=0.2)\ntime.sleep(0.5)\n"
            "os.kill(os.getpid(), signal.SIGUSR1)\ntime.sleep(0.2)\nprint('alive')\nsys.exit(6)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 6 and "alive" in out.stdout and "most recent call first" in out.stderr


# --- no orphans: die_with_supervisor, Supervisor.stop under a second Ctrl-C ------------------------
CHILD = """
import os, signal, sys, time
from sdfc.process_guard import die_with_supervisor
def on_term(signum, frame):
    open(sys.argv[1], "w").write("SIGTERM")
    sys.exit(0)
signal.signal(signal.SIGTERM, on_term)
print(die_with_supervisor(), flush=True)
time.sleep(120)
"""

SUPERVISOR = """
import pathlib, sys, time
from sdfc import bringup
spec = bringup.ProcessSpec("child", [sys.executable, "-c", sys.argv[2], sys.argv[3]])
sup = bringup.Supervisor([spec], pathlib.Path(sys.argv[1]), echo=lambda n, line: print(n, line, flush=True))
sup.start()
print("started", sup.children[0].proc.pid, flush=True)
time.sleep(120)
"""




def test_a_node_started_by_a_supervisor_gets_sigterm_when_the_supervisor_is_killed(tmp_path):
    import os
    import signal

    marker = tmp_path / "child_got"
    sup = subprocess.Popen([sys.executable, "-c", SUPERVISOR, str(tmp_path / "logs"), CHILD, str(marker)],
                           stdout=subprocess.PIPE, text=True)
    try:
        child_pid, armed, lines = None, None, []
        while child_pid is None or armed is None:       # "started PID", and the child's first line echoed
            line = sup.stdout.readline()
            assert line, f"the supervisor ended: {lines}"
            lines.append(line)
            if line.startswith("started "):
                child_pid = int(line.split()[1])
            elif line.startswith("child "):
                armed = line
        assert "SIGTERM when the supervisor dies" in armed, armed
        assert pid_alive(child_pid)
        os.kill(sup.pid, signal.SIGKILL)      # no clean-up can run: only the kernel's signal stops the child
        sup.wait(10)
        end = time.monotonic() + 20
        while pid_alive(child_pid) and time.monotonic() < end:
            time.sleep(0.05)
        assert not pid_alive(child_pid), "the child outlived its supervisor"
        assert marker.read_text() == "SIGTERM"
    finally:
        sup.kill()


def test_without_the_variable_or_with_another_parent_nothing_is_armed():
    from sdfc.process_guard import ENV_SUPERVISOR, die_with_supervisor

    assert die_with_supervisor({}) == "no supervisor"
    # a grandchild that inherited the variable: its parent is not that pid, so it neither arms
    # the signal nor kills itself
    assert "is not the supervisor" in die_with_supervisor({ENV_SUPERVISOR: "999999999"})


STOPPER = """
import pathlib, signal, sys, threading, time, os
signal.signal(signal.SIGINT, signal.default_int_handler)   # as an interactive shell starts it (a background
                                                           # job inherits SIGINT ignored: no Ctrl-C to hurry)
from sdfc import bringup
spec = bringup.ProcessSpec("child", [sys.executable, "-c",
    "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); print('ready', flush=True); time.sleep(120)"])
sup = bringup.Supervisor([spec], pathlib.Path(sys.argv[1]), echo=lambda n, line: None, sigint_timeout_s=30)
sup.start()
assert sup.children[0].ready.wait(30)      # (it ignores SIGINT from here on)
pid = sup.children[0].proc.pid
# a second Ctrl-C while the clean-up waits for a child that ignores SIGINT
threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
codes = sup.stop()
print("stopped", pid, codes["child"], flush=True)
"""


def test_a_ctrl_c_during_the_clean_up_hurries_it_instead_of_aborting_it(tmp_path):
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-c", STOPPER, str(tmp_path / "logs")], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    _, pid, code = out.stdout.split()
    assert not pid_alive(int(pid)) and int(code) == -15          # SIGTERM after the hurried SIGINT wait
    assert time.monotonic() - t0 < 25                          # not the 30 s SIGINT timeout


STUBBORN = """
import signal, sys, time
from sdfc.process_guard import exit_after_shutdown
exit_after_shutdown(lambda: True)          # a node's SIGUSR1 stack dump; its context never goes down
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("up", flush=True)
def stuck_in_teardown():
    time.sleep(120)
stuck_in_teardown()
"""


def test_a_child_that_outlives_sigint_and_sigterm_is_killed_and_its_stacks_are_shown(tmp_path):
    import pathlib
    import threading

    from sdfc import bringup

    lines = []
    spec = bringup.ProcessSpec("stubborn", [sys.executable, "-c", STUBBORN])
    sup = bringup.Supervisor([spec], pathlib.Path(tmp_path), echo=lambda n, line: lines.append(f"[{n}] {line}"),
                             sigint_timeout_s=0.5, sigterm_timeout_s=0.5)
    sup.start()
    assert sup.children[0].ready.wait(30)
    stop = threading.Event()
    stop.set()
    assert sup.run(stop_event=stop, start=False) == 1
    out = "\n".join(lines)
    assert "stubborn (-9)" in out
    assert "most recent call first" in out and "stuck_in_teardown" in out, out   # where it hung, from its log


def test_a_finished_teardown_keeps_the_shutdown_deadlines_stacks_for_a_hang_after_it():
    # exit_after_shutdown armed its stack dump; bounded_teardown (one faulthandler timer) must not
    # drop it when its own block finishes: an exit that hangs afterwards still says where
    code = ("import sys, time\nfrom sdfc.process_guard import bounded_teardown, exit_after_shutdown\n"
            "state = {'ok': True}\nexit_after_shutdown(lambda: state['ok'], lambda: 3, deadline_s=1.5)\n"
            "state['ok'] = False\ntime.sleep(0.2)\n"
            "with bounded_teardown(3, grace_s=5.0):\n    pass\n"
            "def hangs_after_the_teardown():\n    time.sleep(60)\nhangs_after_the_teardown()\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 3 and "hangs_after_the_teardown" in out.stderr


def test_sigint_raises_keyboard_interrupt_only_while_nothing_else_handles_it():
    code = ("import os, signal, time\nfrom sdfc.process_guard import sigint_without_keyboard_interrupt\n"
            "handled = [False]\nsigint_without_keyboard_interrupt(lambda: handled[0])\n"
            "try:\n    os.kill(os.getpid(), signal.SIGINT); time.sleep(1); print('not raised')\n"
            "except KeyboardInterrupt:\n    print('raised')\n"
            "handled[0] = True\nos.kill(os.getpid(), signal.SIGINT)\ntime.sleep(0.2)\nprint('quiet')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["raised", "quiet"]


def test_pid_alive_tells_a_running_process_from_a_zombie_and_a_reaped_one():
    import os
    import signal

    assert pid_alive(os.getpid()) and not pid_alive(0) and not pid_alive(-1)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        assert pid_alive(child.pid)
        os.kill(child.pid, signal.SIGKILL)
        end = time.monotonic() + 10
        while pid_alive(child.pid) and time.monotonic() < end:   # killed, not reaped: a zombie
            time.sleep(0.01)
        assert not pid_alive(child.pid) and child.returncode is None
    finally:
        child.kill()
        child.wait()
    assert not pid_alive(child.pid)
