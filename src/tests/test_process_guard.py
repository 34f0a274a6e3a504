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
