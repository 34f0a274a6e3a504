"""sdfc.process_guard: a teardown that hangs ends the process with its code after the grace time;
one that finishes leaves the process alone."""
import subprocess
import sys
import time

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
